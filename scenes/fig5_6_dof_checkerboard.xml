<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 5.6 (§5.1.2): a diffuse checkerboard floor receding from a thin-lens camera focused on
     its middle, "with different lens size": the small lens is the default ($aperture = 0.02), the large
     one is -D aperture=0.15. Near and far checks are out of focus, the row at the focus distance
     (world z = 0, 4.18 from the lens) is sharp. Lit by a uniform white sky (constant), path traced.
     Mitsuba 3 plugins only (renders in Mitsuba 3: scripts/mitsuba_thesis_scenes.py). -->
<scene version="3.0.0">
    <default name="aperture" value="0.02"/>
    <default name="spp" value="64"/>
    <default name="width" value="320"/>
    <default name="height" value="240"/>
    <default name="checks" value="24"/>
    <integrator type="path">
        <integer name="max_depth" value="3"/>
    </integrator>
    <sensor type="thinlens">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <float name="aperture_radius" value="$aperture"/>
        <float name="focus_distance" value="4.1761"/>
        <transform name="to_world"><lookat origin="0, 1.2, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <!-- Floor y = 0, 12 × 12 units; checkerboard uv periods hold two checks, so checks of 6/$checks = 0.25. -->
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="6"/></transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.8"/>
                <rgb name="color1" value="0.1"/>
                <transform name="to_uv"><scale x="$checks" y="$checks"/></transform>
            </texture>
        </bsdf>
    </shape>
    <emitter type="constant">
        <rgb name="radiance" value="1"/>
    </emitter>
</scene>
