<?xml version="1.0" encoding="utf-8"?>
<!-- covtrace's default scene: a Cornell box built from Mitsuba primitives (rectangle, cube,
     sphere), diffuse walls, one square area light, path traced. Renders in Mitsuba 3 too. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="6"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="39.3"/>
        <transform name="to_world">
            <lookat origin="0, 1, 3.9" target="0, 1, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="0.73, 0.71, 0.68"/>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="0.63, 0.065, 0.05"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <rgb name="reflectance" value="0.14, 0.45, 0.091"/>
    </bsdf>

    <!-- Floor (y = 0), ceiling (y = 2), back wall (z = -1), left (x = -1) and right (x = 1). -->
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="90"/><translate y="2"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><translate y="1" z="-1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="90"/><translate x="-1" y="1"/></transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="-90"/><translate x="1" y="1"/></transform>
        <ref id="green"/>
    </shape>

    <!-- Light: a 0.5 x 0.5 square just below the ceiling, facing down. -->
    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.25"/><rotate x="1" angle="90"/><translate y="1.98"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
        <emitter type="area">
            <rgb name="radiance" value="17, 12, 4"/>
        </emitter>
    </shape>

    <!-- Tall box, short box and a sphere. -->
    <shape type="cube">
        <transform name="to_world">
            <scale x="0.3" y="0.6" z="0.3"/><rotate y="1" angle="18"/><translate x="-0.38" y="0.6" z="-0.35"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <scale value="0.28"/><rotate y="1" angle="-17"/><translate x="0.4" y="0.28" z="0.3"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.4" y="0.81" z="0.3"/>
        <float name="radius" value="0.25"/>
        <ref id="white"/>
    </shape>
</scene>
