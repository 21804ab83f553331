<?xml version="1.0" encoding="utf-8"?>
<!-- Probe case (issue 5): a glossy Phong sphere. Sphere of radius 0.5 at the origin, Phong exponent $exponent
     (default 30), no diffuse part; directional light along the view direction (from behind the camera), so
     the highlight is centred on the image; pinhole camera at (0, 0, 3) looking at the origin, 64x64 pixels,
     fov 2 atan(0.2). Probe at pixel 34,32 (on the highlight's flank). Deterministic estimate. -->
<scene version="3.0.0">
    <default name="exponent" value="30"/>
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
        <bsdf type="phong">
            <float name="exponent" value="$exponent"/>
            <rgb name="specular_reflectance" value="0.8"/>
            <rgb name="diffuse_reflectance" value="0"/>
        </bsdf>
    </shape>
    <emitter type="directional"><vector name="direction" x="0" y="0" z="-1"/><rgb name="irradiance" value="3"/></emitter>
</scene>
