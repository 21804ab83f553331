<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 4.9 (§4.2.5): a Gaussian-profile light above a translating diffuse checkerboard, seen
     from straight above. Probe it with
       covtrace probe scenes/fig4_9_moving_checkerboard.xml (pixel 32,32; grid 16,8,16,8,16; spp 1)
     Geometry (scene units, y up): receiver = the plane y = 0 (rectangle of half-size 1), moving along +x
     by 2·$half_travel over the shutter [0, 1]; checks of width 1/$checks along x (to_uv scales v by
     1e-4, so the texture is stripes across the motion); spot light at height 1 pointing down whose
     projected texture textures/gaussian_spot.png is exp(−tan²/(2·0.1²)) (so the irradiance is a Gaussian
     of standard deviation 0.1 on the receiver); camera at height 2 looking down, 64x64 pixels,
     fov 2·atan(0.2) (one pixel = 0.0125 at the receiver). The defaults put the check edges two pixels
     apart and move the receiver one pixel per 1/16 of the shutter (see crates/covtrace/tests/probe.rs).
     Mitsuba 3 renders it without the motion (it has no <animation>). -->
<scene version="3.0.0">
    <default name="checks" value="40"/>
    <default name="half_travel" value="0.1"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="22.619864948040426"/>
        <string name="fov_axis" value="x"/>
        <float name="shutter_open" value="0"/>
        <float name="shutter_close" value="1"/>
        <transform name="to_world"><lookat origin="0, 2, 0" target="0, 0, 0" up="0, 0, -1"/></transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
    </sensor>
    <shape type="rectangle">
        <animation name="to_world">
            <transform time="0"><rotate x="1" angle="-90"/><translate x="-$half_travel"/></transform>
            <transform time="1"><rotate x="1" angle="-90"/><translate x="$half_travel"/></transform>
        </animation>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.8"/>
                <rgb name="color1" value="0.2"/>
                <transform name="to_uv"><scale x="$checks" y="0.0001"/></transform>
            </texture>
        </bsdf>
    </shape>
    <emitter type="spot">
        <transform name="to_world"><lookat origin="0, 1, 0" target="0, 0, 0" up="0, 0, -1"/></transform>
        <rgb name="intensity" value="10"/>
        <float name="cutoff_angle" value="30"/>
        <float name="beam_width" value="30"/>
        <texture type="bitmap" name="texture">
            <string name="filename" value="textures/gaussian_spot.png"/>
            <boolean name="raw" value="true"/>
        </texture>
    </emitter>
</scene>
