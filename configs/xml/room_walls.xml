<?xml version="1.0" encoding="utf-8"?>
<scene version="3.0.0">
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="2"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="back">
        <transform name="to_world">
            <matrix value="2 0 0 0  0 1 0 1  0 0 1 -1  0 0 0 1"/>
        </transform>
        <bsdf type="twosided">
            <bsdf type="diffuse">
                <rgb name="reflectance" value="0.2 0.3 0.7"/>
            </bsdf>
        </bsdf>
    </shape>
</scene>
