<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 5.7 (§5.1.2): a diffuse checkerboard moving along the image's y axis during the shutter,
     in front of a static checkerboard wall. Camera: pinhole at z = 4 looking down -z, image y = world y.
     The moving board (2 × 2 units, at z = 0, checks of 0.125) travels from y = -$travel to +$travel over
     the shutter [0, 1]; the wall (z = -1, checks of 0.25) stays still, as does the lighting (uniform white
     sky). The motion uses covtrace's <animation name="to_world"> extension; Mitsuba 3 renders the scene
     without it (scripts/mitsuba_thesis_scenes.py replaces each animation by its first keyframe). -->
<scene version="3.0.0">
    <default name="travel" value="0.05"/>
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="256"/>
    <integrator type="path">
        <integer name="max_depth" value="3"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <float name="shutter_open" value="0"/>
        <float name="shutter_close" value="1"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="rectangle">
        <animation name="to_world">
            <transform time="0"><translate y="-$travel"/></transform>
            <transform time="1"><translate y="$travel"/></transform>
        </animation>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.85, 0.75, 0.2"/>
                <rgb name="color1" value="0.1, 0.1, 0.3"/>
                <transform name="to_uv"><scale x="8" y="8"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="4"/><translate z="-1"/></transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.6"/>
                <rgb name="color1" value="0.2"/>
                <transform name="to_uv"><scale x="16" y="16"/></transform>
            </texture>
        </bsdf>
    </shape>
    <emitter type="constant">
        <rgb name="radiance" value="1"/>
    </emitter>
</scene>
