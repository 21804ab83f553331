<?xml version="1.0" encoding="utf-8"?>
<!-- Probe case (issue 5): an out-of-focus textured plane. Thin-lens camera at height 2 looking down, focused at
     distance $focus (default 1: the plane at 2 is out of focus), aperture radius $aperture; 64x64 pixels,
     fov 2 atan(0.2) (one pixel = 0.0125 on the plane). The plane y = 0 (side 0.58) is diffuse with the
     Gaussian-blob bitmap textures/gaussian_spot.png as reflectance (standard deviation 0.0866 in uv, 0.05
     = 4 pixels on the plane), lit by a directional light straight down (deterministic estimate). Probe at
     pixel 36,32 (on the blob's flank). The probe's light field is taken at the lens centre, before the lens. -->
<scene version="3.0.0">
    <default name="aperture" value="0.05"/>
    <default name="focus" value="1"/>
    <integrator type="direct"/>
    <sensor type="thinlens">
        <float name="fov" value="22.619864948040426"/>
        <string name="fov_axis" value="x"/>
        <float name="aperture_radius" value="$aperture"/>
        <float name="focus_distance" value="$focus"/>
        <transform name="to_world"><lookat origin="0, 2, 0" target="0, 0, 0" up="0, 0, -1"/></transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.29"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><texture type="bitmap" name="reflectance"><string name="filename" value="../textures/gaussian_spot.png"/><boolean name="raw" value="true"/></texture></bsdf>
    </shape>
    <emitter type="directional"><vector name="direction" x="0" y="-1" z="0"/><rgb name="irradiance" value="3"/></emitter>
</scene>
