<?xml version="1.0" encoding="utf-8"?>
<!-- Probe case (issue 5): a textured plane moving during the shutter. Pinhole camera at height 2 looking down,
     shutter [0, 1]; the plane y = 0 of defocus_textured_plane.xml (Gaussian blob of 0.05 = 4 pixels) moves
     along +x by 2 $half_travel (default 0.05: 8 pixels) over the shutter; directional light straight down.
     Probe at pixel 36,32. -->
<scene version="3.0.0">
    <default name="half_travel" value="0.05"/>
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
            <transform time="0"><scale value="0.29"/><rotate x="1" angle="-90"/><translate x="-$half_travel"/></transform>
            <transform time="1"><scale value="0.29"/><rotate x="1" angle="-90"/><translate x="$half_travel"/></transform>
        </animation>
        <bsdf type="diffuse"><texture type="bitmap" name="reflectance"><string name="filename" value="../textures/gaussian_spot.png"/><boolean name="raw" value="true"/></texture></bsdf>
    </shape>
    <emitter type="directional"><vector name="direction" x="0" y="-1" z="0"/><rgb name="irradiance" value="3"/></emitter>
</scene>
