<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis fig. 5.11 (§5.1.3): "a toy lit by a square light source. The rotor of the helicopter is rotating
     around its axis creating motion-blur, while the textured background of the scene exhibits
     depth-of-field". The toy (meshes/helicopter_*.obj, procedural, from
     crates/covtrace/examples/thesis_scenes.rs) stands on a diffuse floor, nose toward +x; its rotor turns
     by $spin degrees about the mast (the y axis) during the shutter [0, 1]. The thin-lens camera is
     focused on the toy (3.5 from the lens, aperture $aperture); the textured wall behind it
     (textures/helicopter_background.png, z = -3) is out of focus. One square area light (0.8 × 0.8,
     height 3). The spin uses covtrace's <animation name="to_world"> extension; Mitsuba 3 renders the scene
     without it (scripts/mitsuba_thesis_scenes.py replaces each animation by its first keyframe). -->
<scene version="3.0.0">
    <default name="aperture" value="0.05"/>
    <default name="spp" value="64"/>
    <default name="width" value="320"/>
    <default name="height" value="240"/>
    <default name="spin" value="120"/>
    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>
    <sensor type="thinlens">
        <float name="fov" value="45"/>
        <string name="fov_axis" value="x"/>
        <float name="aperture_radius" value="$aperture"/>
        <float name="focus_distance" value="3.5"/>
        <float name="shutter_open" value="0"/>
        <float name="shutter_close" value="1"/>
        <transform name="to_world"><lookat origin="1.3, 1.5, 3.0" target="-0.2, 0.5, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <shape type="obj">
        <string name="filename" value="meshes/helicopter_body.obj"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.7, 0.08, 0.05"/>
            <float name="alpha" value="0.12"/>
        </bsdf>
    </shape>
    <shape type="obj">
        <string name="filename" value="meshes/helicopter_skids.obj"/>
        <bsdf type="roughconductor">
            <string name="material" value="Al"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>
    <!-- Rotor hub at the mast's top (y = 0.79), turning by $spin degrees over the shutter (keyframes
         slerp, so at constant speed; keep $spin below 180). -->
    <shape type="obj">
        <string name="filename" value="meshes/helicopter_rotor.obj"/>
        <animation name="to_world">
            <transform time="0"><rotate y="1" angle="0"/><translate y="0.79"/></transform>
            <transform time="1"><rotate y="1" angle="$spin"/><translate y="0.79"/></transform>
        </animation>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.3"/></bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="6"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.48, 0.45"/></bsdf>
    </shape>
    <!-- Textured background wall, 12 × 6 at z = -3. -->
    <shape type="rectangle">
        <transform name="to_world"><scale x="6" y="3"/><translate y="2.5" z="-3"/></transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="textures/helicopter_background.png"/>
            </texture>
        </bsdf>
    </shape>
    <!-- Square area light facing down. -->
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.4"/><rotate x="1" angle="90"/><translate x="0.6" y="3" z="1.2"/></transform>
        <emitter type="area"><rgb name="radiance" value="50"/></emitter>
    </shape>
</scene>
