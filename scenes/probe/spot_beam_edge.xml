<?xml version="1.0" encoding="utf-8"?>
<!-- Probe case (issue 5, extra): a spot light's beam edge on a diffuse floor. Spot at (0, 2, 0) pointing
     down, cutoff $cutoff degrees (default 20), beam width $beam (default 10): its intensity falls linearly in
     angle from the beam width to the cutoff, on the floor between radii 0.353 and 0.728 from the axis. The
     camera (65x65, fov 37) looks at the ramp's middle (15 degrees, x = 0.536 = 2 tan 15°) from (0.536, 1, 1.5);
     image x is world x, the ramp's direction. Probe at pixel 32,32. Deterministic estimate (a delta light
     reached by next-event estimation). -->
<scene version="3.0.0">
    <default name="cutoff" value="20"/>
    <default name="beam" value="10"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="37"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world"><lookat origin="0.5358983848622454, 1, 1.5" target="0.5358983848622454, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm"><integer name="width" value="65"/><integer name="height" value="65"/></film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><scale value="5"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <emitter type="spot">
        <transform name="to_world"><lookat origin="0, 2, 0" target="0, 0, 0" up="0, 0, 1"/></transform>
        <float name="cutoff_angle" value="$cutoff"/>
        <float name="beam_width" value="$beam"/>
        <rgb name="intensity" value="10"/>
    </emitter>
</scene>
