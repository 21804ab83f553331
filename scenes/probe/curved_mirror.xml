<?xml version="1.0" encoding="utf-8"?>
<!-- Probe case (issue 5): a curved mirror. Mirror sphere (conductor, perfect reflection) of radius 0.5 at the
     origin seen by a pinhole camera at (0, 0, 3) (64x64, fov 2 atan(0.2)); it reflects an emitting plane at
     z = 4 behind the camera, facing -z, of side 10 whose radiance is the Gaussian blob
     textures/gaussian_spot.png (standard deviation 0.866 on the plane; its image on the convex mirror is about
     4 pixels: 2 dn = 2 dx / r). Probe at pixel 34,32: the reflected
     ray hits the emitter (deterministic estimate through the delta reflection). -->
<scene version="3.0.0">
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="22.619864948040426"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
    </sensor>
    <shape type="sphere">
        <float name="radius" value="0.5"/>
        <bsdf type="conductor"><string name="material" value="none"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="5"/><rotate y="1" angle="180"/><translate z="4"/></transform>
        <emitter type="area">
            <texture type="bitmap" name="radiance"><string name="filename" value="../textures/gaussian_spot.png"/><boolean name="raw" value="true"/></texture>
        </emitter>
    </shape>
</scene>
