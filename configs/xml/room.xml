<?xml version="1.0" encoding="utf-8"?>
<!-- A small room in Mitsuba 3 XML: defaults with $ substitution, an include, references,
     transforms of every kind, rgb and spectrum properties. -->
<scene version="3.0.0">
    <default name="spp" value="4"/>
    <default name="res" value="48"/>
    <default name="wall" value="0.6"/>

    <integrator type="path">
        <integer name="max_depth" value="5"/>
    </integrator>

    <sensor type="perspective" id="cam">
        <float name="fov" value="42"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 1, 4.5" target="0, 0.9, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="$wall, $wall, $wall"/>
    </bsdf>
    <bsdf type="roughconductor" id="metal">
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="0.2"/>
        <string name="material" value="Cu"/>
    </bsdf>

    <include filename="room_walls.xml"/>

    <shape type="sphere" id="ball">
        <point name="center" x="-0.5" y="0.45" z="0.2"/>
        <float name="radius" value="0.45"/>
        <ref id="metal"/>
    </shape>
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.3"/>
            <rotate y="1" angle="25"/>
            <translate x="0.6" y="0.3" z="-0.2"/>
        </transform>
        <bsdf type="plastic">
            <rgb name="diffuse_reflectance" value="0.8, 0.4, 0.1"/>
            <spectrum name="specular_reflectance" value="0.9"/>
            <float name="int_ior" value="1.5"/>
        </bsdf>
    </shape>
    <shape type="rectangle" id="lamp">
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <scale x="0.5" y="1" z="0.5"/>
            <translate value="0, 1.98, 0"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="12, 11, 9"/>
        </emitter>
    </shape>
</scene>
