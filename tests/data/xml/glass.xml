<?xml version="1.0"?>
<!-- Thin-lens camera, a glass ball and a mirror disk under a sky and a point light. -->
<scene version="3.0.0">
    <default name="focus" value="4"/>
    <sensor type="thinlens">
        <float name="fov" value="35"/>
        <string name="fov_axis" value="y"/>
        <float name="aperture_radius" value="0.05"/>
        <float name="focus_distance" value="$focus"/>
        <transform name="to_world">
            <lookat origin="1, 2, 5" target="0, 0.3, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="40"/>
            <integer name="height" value="30"/>
        </film>
    </sensor>
    <emitter type="constant">
        <rgb name="radiance" value="0.3, 0.35, 0.4"/>
    </emitter>
    <emitter type="point">
        <point name="position" value="2, 4, 2"/>
        <rgb name="intensity" value="30"/>
    </emitter>
    <shape type="sphere">
        <point name="center" value="0, 0.5, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="dielectric">
            <float name="int_ior" value="1.33"/>
        </bsdf>
    </shape>
    <shape type="disk" id="mirror">
        <transform name="to_world">
            <scale value="1.5"/>
            <rotate x="1" angle="-90"/>
            <translate y="-0.01"/>
        </transform>
        <bsdf type="conductor"/>
    </shape>
    <shape type="sphere" id="moved">
        <transform name="to_world">
            <scale value="0.25"/>
            <translate value="1.2 0.25 0.3"/>
        </transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.7, 0.2, 0.2"/>
            <float name="alpha" value="0.15"/>
        </bsdf>
    </shape>
</scene>
