<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 4.10 (section 4.2.5): the soft shadow of a tilted square blocker on a diffuse receiver under a
     square area light, seen from straight above (probe pixel 32,32; grid 16,16,16,16,1). Geometry (scene
     units, y up; regenerate the matrices from these numbers, see crates/covtrace/tests/probe.rs):
     receiver = the plane y = 0; probed point p0 = origin; w = (sin 60, cos 60, 0) the direction from p0 to
     the light; square light of half-size 0.25 centred at 1.5 w facing p0, its sides along z and z x w;
     blocker = square of half-size 0.12 whose edge through B = 0.25 w (on the segment p0 to the light centre,
     so p0 is in the middle of the penumbra) runs along e1 = cos 30 z + sin 30 (z x w) (rotated by 30
     degrees against the light's sides), its body along e2 = cos 30 (w x e1) + sin 30 w (the plane is tilted by
     30 degrees out of the plane orthogonal to w) and away from the camera's view; camera at height 2 looking
     down, 64x64 pixels, fov 2 atan(0.2) (one pixel = 0.0125 on the receiver). -->
<scene version="3.0.0">
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="22.619864948040426"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world"><lookat origin="0, 2, 0" target="0, 0, 0" up="0, 0, -1"/></transform>
        <sampler type="stratified"><integer name="sample_count" value="64"/></sampler>
        <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><scale value="2"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="0 -0.125 -0.866025403784 1.29903810568 0 0.216506350946 -0.5 0.75 0.25 0 0 0 0 0 0 1"/></transform>
        <emitter type="area"><rgb name="radiance" value="10"/></emitter>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="-0.03 0.0969615242271 0.533493649054 0.313467875173 0.0519615242271 -0.0479422863406 0.808012701892 0.0770577136594 0.103923048454 0.0519615242271 -0.25 0.0519615242271 0 0 0 1"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
</scene>
