<?xml version="1.0" encoding="utf-8"?>
<!-- Thesis figs. 5.9-5.10 (§5.1.3): "a traditional snooker table under a sky environment map", with
     "both low and high frequency materials (diffuse, glossy and specular)" and depth of field. Metres:
     cloth (diffuse) top at y = 0 over 3.6 × 1.8, cushions, a wooden rim and body, a floor; balls of
     radius 0.02625 - diffuse reds and yellow, glossy (roughplastic) pink and blue, specular (smooth
     plastic) black and cue ball, and a mirror (conductor) ball. Thin-lens camera focused on the red
     apex (1.52 m), aperture $aperture. Sky: textures/sky.exr (procedural, from
     crates/covtrace/examples/thesis_scenes.rs; sun at 50° elevation). Mitsuba 3 plugins only. -->
<scene version="3.0.0">
    <default name="aperture" value="0.008"/>
    <default name="spp" value="64"/>
    <default name="width" value="400"/>
    <default name="height" value="225"/>
    <default name="max_depth" value="8"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="thinlens">
        <float name="fov" value="32"/>
        <string name="fov_axis" value="x"/>
        <float name="aperture_radius" value="$aperture"/>
        <float name="focus_distance" value="1.52"/>
        <transform name="to_world"><lookat origin="-1.0, 0.28, 0.65" target="0.2, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="diffuse" id="cloth"><rgb name="reflectance" value="0.04, 0.28, 0.07"/></bsdf>
    <bsdf type="diffuse" id="cushion"><rgb name="reflectance" value="0.03, 0.2, 0.05"/></bsdf>
    <bsdf type="roughplastic" id="wood">
        <rgb name="diffuse_reflectance" value="0.25, 0.1, 0.04"/>
        <float name="alpha" value="0.15"/>
    </bsdf>
    <bsdf type="diffuse" id="floor"><rgb name="reflectance" value="0.35, 0.33, 0.3"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.6, 0.03, 0.03"/></bsdf>
    <bsdf type="diffuse" id="yellow"><rgb name="reflectance" value="0.7, 0.55, 0.05"/></bsdf>
    <bsdf type="roughplastic" id="pink">
        <rgb name="diffuse_reflectance" value="0.8, 0.3, 0.4"/>
        <float name="alpha" value="0.08"/>
    </bsdf>
    <bsdf type="roughplastic" id="blue">
        <rgb name="diffuse_reflectance" value="0.05, 0.1, 0.5"/>
        <float name="alpha" value="0.04"/>
    </bsdf>
    <bsdf type="plastic" id="black"><rgb name="diffuse_reflectance" value="0.01"/></bsdf>
    <bsdf type="plastic" id="cue"><rgb name="diffuse_reflectance" value="0.8, 0.78, 0.7"/></bsdf>
    <bsdf type="conductor" id="chrome"><string name="material" value="Cr"/></bsdf>

    <!-- Cloth slab, y in [-0.05, 0]. -->
    <shape type="cube">
        <transform name="to_world"><scale x="1.8" y="0.025" z="0.9"/><translate y="-0.025"/></transform>
        <ref id="cloth"/>
    </shape>
    <!-- Cushions along the long (z = ±0.95) and short (x = ±1.85) sides, top at 0.035. -->
    <shape type="cube">
        <transform name="to_world"><scale x="1.9" y="0.03" z="0.05"/><translate y="0.005" z="0.95"/></transform>
        <ref id="cushion"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="1.9" y="0.03" z="0.05"/><translate y="0.005" z="-0.95"/></transform>
        <ref id="cushion"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.05" y="0.03" z="0.9"/><translate x="1.85" y="0.005"/></transform>
        <ref id="cushion"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.05" y="0.03" z="0.9"/><translate x="-1.85" y="0.005"/></transform>
        <ref id="cushion"/>
    </shape>
    <!-- Wooden rim (top at 0.045) and body. -->
    <shape type="cube">
        <transform name="to_world"><scale x="2.02" y="0.045" z="0.06"/><translate z="1.06"/></transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="2.02" y="0.045" z="0.06"/><translate z="-1.06"/></transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.06" y="0.045" z="1.0"/><translate x="1.96"/></transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.06" y="0.045" z="1.0"/><translate x="-1.96"/></transform>
        <ref id="wood"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="1.95" y="0.33" z="0.98"/><translate y="-0.38"/></transform>
        <ref id="wood"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="10"/><translate y="-0.75"/></transform>
        <ref id="floor"/>
    </shape>

    <shape type="sphere"><!-- red 1 -->
        <point name="center" x="0.35000" y="0.02625" z="0.00000"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- red 2 -->
        <point name="center" x="0.39550" y="0.02625" z="-0.02625"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- red 3 -->
        <point name="center" x="0.39550" y="0.02625" z="0.02625"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- red 4 -->
        <point name="center" x="0.44100" y="0.02625" z="-0.05250"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- red 5 -->
        <point name="center" x="0.44100" y="0.02625" z="0.00000"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- red 6 -->
        <point name="center" x="0.44100" y="0.02625" z="0.05250"/><float name="radius" value="0.02625"/>
        <ref id="red"/>
    </shape>
    <shape type="sphere"><!-- pink -->
        <point name="center" x="0.29000" y="0.02625" z="0.00000"/><float name="radius" value="0.02625"/>
        <ref id="pink"/>
    </shape>
    <shape type="sphere"><!-- black -->
        <point name="center" x="0.80000" y="0.02625" z="0.02000"/><float name="radius" value="0.02625"/>
        <ref id="black"/>
    </shape>
    <shape type="sphere"><!-- blue -->
        <point name="center" x="0.00000" y="0.02625" z="-0.04000"/><float name="radius" value="0.02625"/>
        <ref id="blue"/>
    </shape>
    <shape type="sphere"><!-- cue ball -->
        <point name="center" x="-0.42000" y="0.02625" z="0.12000"/><float name="radius" value="0.02625"/>
        <ref id="cue"/>
    </shape>
    <shape type="sphere"><!-- yellow -->
        <point name="center" x="-0.20000" y="0.02625" z="0.30000"/><float name="radius" value="0.02625"/>
        <ref id="yellow"/>
    </shape>
    <shape type="sphere"><!-- chrome -->
        <point name="center" x="0.12000" y="0.02625" z="0.22000"/><float name="radius" value="0.02625"/>
        <ref id="chrome"/>
    </shape>

    <emitter type="envmap">
        <string name="filename" value="textures/sky.exr"/>
    </emitter>
</scene>
