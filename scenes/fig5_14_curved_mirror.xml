<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 5.14 (§5.2.1): "a curved mirror on a diffuse surface. The light creates a caustic and a soft
     shadow". The mirror (meshes/fig5_14_mirror.obj, procedural, from crates/covtrace/examples/thesis_scenes.rs)
     is half of an open cylinder of radius 1 about the y axis, 0.5 high, standing on a diffuse floor with its
     concave side towards +x. A small square light (0.3 × 0.3, centre (3, 2, 0)) faces the mirror: the
     reflected rays focus along the catacaustic of the circle (a cusp 0.57 in front of the mirror's middle,
     the envelope's two arms running back to the mirror), and the wall's top rim casts the shadow's soft edge
     about 1.3 behind the mirror. The camera looks down at both from above the light's side. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="integrator" value="path"/>
    <default name="max_depth" value="6"/>
    <default name="width" value="160"/>
    <default name="height" value="120"/>
    <default name="radiance" value="800"/>
    <integrator type="$integrator">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="46"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world"><lookat origin="1.4, 5.2, 0" target="-1.1, 0, 0" up="-1, 0, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <shape type="obj">
        <string name="filename" value="meshes/fig5_14_mirror.obj"/>
        <bsdf type="conductor"><string name="material" value="Ag"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="5"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.15"/><lookat origin="3, 2, 0" target="-1, 0.25, 0" up="0, 1, 0"/></transform>
        <emitter type="area"><rgb name="radiance" value="$radiance"/></emitter>
    </shape>
</scene>
