<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 5.8 (§5.1.2): spheres whose material is "the combination of a diffuse term and of a
     glossy lobe", with rising shininess from left to right (Phong exponents $e1 < $e2 < $e3 < $e4), on a
     diffuse floor, lit by a square area light above and in front and a dim uniform sky. Spheres of radius
     0.5 at x = -1.8, -0.6, 0.6, 1.8 (left to right in the image), camera at (0, 1.6, 6.5).
     Uses `phong` (Mitsuba 0.5's modified Phong, the thesis's glossy lobe), which Mitsuba 3 does not have:
     covtrace only. -D motion=0.1 moves the third sphere along the image's y during the shutter (fig. 5.7's
     effect on a glossy object). -->
<scene version="3.0.0">
    <default name="e1" value="10"/>
    <default name="e2" value="50"/>
    <default name="e3" value="250"/>
    <default name="e4" value="2000"/>
    <default name="motion" value="0"/>
    <default name="spp" value="64"/>
    <default name="width" value="384"/>
    <default name="height" value="192"/>
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="42"/>
        <float name="shutter_open" value="0"/>
        <float name="shutter_close" value="1"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world"><lookat origin="0, 1.6, 6.5" target="0, 0.5, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="sphere">
        <point name="center" x="-1.8" y="0.5" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="phong">
            <float name="exponent" value="$e1"/>
            <rgb name="diffuse_reflectance" value="0.5, 0.12, 0.1"/>
            <rgb name="specular_reflectance" value="0.45"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.6" y="0.5" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="phong">
            <float name="exponent" value="$e2"/>
            <rgb name="diffuse_reflectance" value="0.45, 0.35, 0.08"/>
            <rgb name="specular_reflectance" value="0.45"/>
        </bsdf>
    </shape>
    <!-- The third sphere moves along the image's y by 2·$motion over the shutter (0: static). -->
    <shape type="sphere">
        <animation name="to_world">
            <transform time="0"><scale value="0.5"/><translate x="0.6" y="0.5"/><translate y="-$motion"/></transform>
            <transform time="1"><scale value="0.5"/><translate x="0.6" y="0.5"/><translate y="$motion"/></transform>
        </animation>
        <bsdf type="phong">
            <float name="exponent" value="$e3"/>
            <rgb name="diffuse_reflectance" value="0.1, 0.4, 0.15"/>
            <rgb name="specular_reflectance" value="0.45"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="1.8" y="0.5" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="phong">
            <float name="exponent" value="$e4"/>
            <rgb name="diffuse_reflectance" value="0.1, 0.2, 0.5"/>
            <rgb name="specular_reflectance" value="0.45"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="8"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <!-- Square light, 1 × 1, at height 3 in front of the spheres, facing down. -->
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.5"/><rotate x="1" angle="90"/><translate y="3" z="1.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="20"/></emitter>
    </shape>
    <emitter type="constant">
        <rgb name="radiance" value="0.1"/>
    </emitter>
</scene>
