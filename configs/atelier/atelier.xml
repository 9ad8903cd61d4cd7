<?xml version="1.0" encoding="utf-8"?>
<!-- Atelier: a textured still life made for nlnrc-style, dedicated to the public domain (CC0 1.0,
     see LICENSE). Written by scripts/make_atelier.py. -D spp=..., -D res=... -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="320"/>

    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0.3, 1.5, 4.0" target="0, 0.68, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="240"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <texture type="bitmap" id="wood_grain">
        <string name="filename" value="wood.png"/>
    </texture>
    <bsdf type="diffuse" id="wood">
        <ref name="reflectance" id="wood_grain"/>
    </bsdf>

    <emitter type="envmap">
        <string name="filename" value="../maps/sky.exr"/>
        <float name="scale" value="0.7"/>
    </emitter>
    <emitter type="directional">
        <vector name="direction" value="-0.5, -1, -0.6"/>
        <rgb name="irradiance" value="2.2, 2.05, 1.85"/>
    </emitter>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="3"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="../textures/tiles.png"/>
                <transform name="to_uv"><scale value="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="3" y="1.6"/>
            <translate x="0" y="1.6" z="-1.2"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.62, 0.6, 0.55"/></bsdf>
    </shape>

    <shape type="cube" id="tabletop">
        <transform name="to_world">
            <scale x="0.9" y="0.035" z="0.5"/>
            <translate x="0" y="0.6" z="-0.1"/>
        </transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube" id="leg0">
        <transform name="to_world">
            <scale x="0.035" y="0.3" z="0.035"/>
            <translate x="-0.82" y="0.3" z="-0.52"/>
        </transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube" id="leg1">
        <transform name="to_world">
            <scale x="0.035" y="0.3" z="0.035"/>
            <translate x="0.82" y="0.3" z="-0.52"/>
        </transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube" id="leg2">
        <transform name="to_world">
            <scale x="0.035" y="0.3" z="0.035"/>
            <translate x="-0.82" y="0.3" z="0.32"/>
        </transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube" id="leg3">
        <transform name="to_world">
            <scale x="0.035" y="0.3" z="0.035"/>
            <translate x="0.82" y="0.3" z="0.32"/>
        </transform>
        <ref id="wood"/>
    </shape>

    <shape type="ply" id="vase">
        <string name="filename" value="vase.ply"/>
        <transform name="to_world">
            <scale value="0.55"/>
            <translate x="-0.35" y="0.635" z="-0.2"/>
        </transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.12"/>
            <texture type="bitmap" name="diffuse_reflectance">
                <string name="filename" value="../textures/marble.png"/>
            </texture>
        </bsdf>
    </shape>
    <shape type="ply" id="knot">
        <string name="filename" value="knot.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="0.35" y="0.82" z="-0.05"/>
        </transform>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.1"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="glass">
        <point name="center" x="-0.75" y="0.22" z="0.65"/>
        <float name="radius" value="0.22"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.15"/>
            <rotate y="1" angle="30"/>
            <translate x="0.75" y="0.15" z="0.6"/>
        </transform>
        <bsdf type="plastic">
            <texture type="checkerboard" name="diffuse_reflectance">
                <rgb name="color0" value="0.75, 0.12, 0.08"/>
                <rgb name="color1" value="0.85, 0.8, 0.7"/>
                <transform name="to_uv"><scale value="4"/></transform>
            </texture>
        </bsdf>
    </shape>
</scene>
