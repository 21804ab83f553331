//! Tests of the XML reader against the scenes of other projects (Mitsuba 3's test suite and
//! example scenes, lajolla's Mitsuba 0.x scenes).
use super::props::Node;
use super::xml::parse_file;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `$COVTRACE_SHARED`, else the first `shared` folder beside an ancestor of the crate
/// (`/work/main/crates/covtrace` and worktrees one level deeper both find `/work/shared`).
fn shared_dir() -> PathBuf {
    if let Ok(p) = std::env::var("COVTRACE_SHARED") {
        return PathBuf::from(p);
    }
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    crate_dir
        .ancestors()
        .map(|a| a.join("shared"))
        .find(|c| c.join("scenes").is_dir())
        .unwrap_or_else(|| crate_dir.join("../../../shared"))
}

fn xml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            xml_files(&p, out);
        } else if p.extension().map(|e| e == "xml").unwrap_or(false) {
            out.push(p);
        }
    }
}

/// Files named by some `<include filename>` of another file (resolved next to the including
/// file or in any folder above it, which covers Mitsuba's resolution against the main file).
fn included_files(files: &[PathBuf]) -> BTreeSet<PathBuf> {
    let mut set = BTreeSet::new();
    for f in files {
        let Ok(text) = std::fs::read_to_string(f) else { continue };
        let Ok(doc) = roxmltree::Document::parse(&text) else { continue };
        for n in doc.descendants().filter(|n| n.has_tag_name("include")) {
            let Some(name) = n.attribute("filename") else { continue };
            let mut dir = f.parent();
            while let Some(d) = dir {
                let c = d.join(name);
                if c.is_file() {
                    set.insert(std::fs::canonicalize(&c).unwrap_or(c));
                }
                dir = d.parent();
            }
        }
    }
    set
}

/// Count plugin nodes by (tag, type), each shared (referenced) node once.
fn collect_plugins(n: &Arc<Node>, seen: &mut BTreeMap<(String, String), usize>, visited: &mut BTreeSet<usize>) {
    if !visited.insert(Arc::as_ptr(n) as usize) {
        return;
    }
    if n.tag != "scene" {
        *seen.entry((n.tag.clone(), n.plugin.clone())).or_default() += 1;
    }
    for c in &n.children {
        collect_plugins(&c.node, seen, visited);
    }
}

#[test]
fn every_shared_scene_parses() {
    let shared = shared_dir().join("scenes");
    let roots = [shared.join("mitsuba-data/tests/scenes"), shared.join("mitsuba-data/scenes"), shared.join("lajolla")];
    if !roots.iter().any(|r| r.is_dir()) {
        println!("SKIPPED: shared scenes not found under {}", shared.display());
        return;
    }
    let mut files = Vec::new();
    for r in &roots {
        xml_files(r, &mut files);
    }
    let included = included_files(&files);
    let mut seen = BTreeMap::new();
    let (mut ok, mut skipped, mut failures) = (0, Vec::new(), Vec::new());
    for f in &files {
        let canon = std::fs::canonicalize(f).unwrap_or(f.clone());
        match parse_file(f, &[]) {
            Ok(root) => {
                assert_eq!(root.tag, "scene");
                collect_plugins(&root, &mut seen, &mut BTreeSet::new());
                ok += 1;
            }
            Err(e) if included.contains(&canon) => skipped.push(format!("{} (included elsewhere: {})", f.display(), e)),
            Err(e) => failures.push(format!("{}", e)),
        }
    }
    println!("parsed {} scene files; {} fragments only meaningful when included:", ok, skipped.len());
    for s in &skipped {
        println!("  {}", s);
    }
    println!("plugin (tag, type) pairs used, with counts:");
    for ((tag, ty), n) in &seen {
        println!("  {:<11} {:<22} {}", tag, ty, n);
    }
    assert!(failures.is_empty(), "{} scene(s) failed:\n{}", failures.len(), failures.join("\n"));
    assert!(ok > 50, "only {} scenes parsed", ok);
}

// ---------------------------------------------------------------------------------------------
// Unit tests of each feature, on small inline scenes.

use super::props::Value;
use super::xml::parse_str;
use crate::error::Error;
use crate::math::transform::Mat4;

const V: &str = "/virtual/dir/test.xml";

fn parse(xml: &str) -> Arc<Node> {
    match parse_str(xml, Path::new(V), &[]) {
        Ok(n) => n,
        Err(e) => panic!("unexpected error: {}", e),
    }
}

fn parse_err(xml: &str) -> String {
    match parse_str(xml, Path::new(V), &[]) {
        Ok(_) => panic!("expected an error for:\n{}", xml),
        Err(e) => e.to_string(),
    }
}

fn first<'a>(n: &'a Node, tag: &str) -> &'a Arc<Node> {
    &n.children.iter().find(|c| c.node.tag == tag).unwrap_or_else(|| panic!("no <{}>", tag)).node
}

fn value<'a>(n: &'a Node, name: &str) -> &'a Value {
    &n.props.iter().find(|p| p.name == name).unwrap_or_else(|| panic!("no property {}", name)).value
}

fn assert_mat(m: &Mat4, expect: [[f64; 4]; 4]) {
    for i in 0..4 {
        for j in 0..4 {
            assert!((m[i][j] - expect[i][j]).abs() < 1e-12, "entry ({},{}): {:?} vs {:?}", i, j, m, expect);
        }
    }
}

fn transform_of(n: &Node, name: &str) -> Mat4 {
    match value(n, name) {
        Value::Transform(t) => t.m,
        v => panic!("{} is {:?}", name, v),
    }
}

/// A fresh temporary folder for file-based tests.
fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("covtrace-xml-{}-{}", tag, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

#[test]
fn typed_properties() {
    let root = parse(
        r#"<scene version="3.0.0">
            <shape type="sphere" id="s">
                <integer name="n" value=" -3 "/>
                <float name="radius" value="2.5e-1"/>
                <boolean name="flip_normals" value="TRUE"/>
                <string name="filename" value="a b.obj"/>
                <point name="center" x="1" y="2" z="3"/>
                <point name="p2" value="4, 5, 6"/>
                <vector name="v" value="7"/>
                <rgb name="c3" value="0.1, 0.2 0.3"/>
                <rgb name="c1" value="0.5"/>
            </shape>
        </scene>"#,
    );
    assert_eq!(root.tag, "scene");
    assert_eq!(root.plugin, "");
    let s = first(&root, "shape");
    assert_eq!((s.plugin.as_str(), s.id.as_deref()), ("sphere", Some("s")));
    assert!(matches!(value(s, "n"), Value::Integer(-3)));
    assert!(matches!(value(s, "radius"), Value::Float(v) if *v == 0.25));
    assert!(matches!(value(s, "flip_normals"), Value::Boolean(true)));
    assert!(matches!(value(s, "filename"), Value::String(v) if v == "a b.obj"));
    assert!(matches!(value(s, "center"), Value::Point(v) if *v == [1.0, 2.0, 3.0]));
    assert!(matches!(value(s, "p2"), Value::Point(v) if *v == [4.0, 5.0, 6.0]));
    assert!(matches!(value(s, "v"), Value::Vector(v) if *v == [7.0, 7.0, 7.0]));
    assert!(matches!(value(s, "c3"), Value::Color(v) if *v == [0.1, 0.2, 0.3]));
    assert!(matches!(value(s, "c1"), Value::Color(v) if *v == [0.5, 0.5, 0.5]));
    // Locations: the <float> is on line 4 of the virtual file.
    let p = s.props.iter().find(|p| p.name == "radius").unwrap();
    assert_eq!((p.loc.line, p.loc.file.as_path()), (4, Path::new(V)));
    assert_eq!(s.search_paths.as_slice(), &[PathBuf::from("/virtual/dir")]);
}

#[test]
fn transform_composition_order() {
    // translate(1,2,3), then rotate 90° about z, then scale (2,3,4): M = S·R·T. By hand:
    // R·T = [[0,-1,0,-2],[1,0,0,1],[0,0,1,3]], S·(R·T) = [[0,-2,0,-4],[3,0,0,3],[0,0,4,12]].
    let root = parse(
        r#"<scene version="3.0.0"><shape type="cube">
            <transform name="to_world">
                <translate x="1" y="2" z="3"/>
                <rotate z="1" angle="90"/>
                <scale x="2" y="3" z="4"/>
            </transform>
        </shape></scene>"#,
    );
    let m = transform_of(first(&root, "shape"), "to_world");
    assert_mat(&m, [[0.0, -2.0, 0.0, -4.0], [3.0, 0.0, 0.0, 3.0], [0.0, 0.0, 4.0, 12.0], [0.0, 0.0, 0.0, 1.0]]);
}

#[test]
fn transform_operation_forms() {
    let root = parse(
        r#"<scene version="3.0.0"><shape type="cube">
            <transform name="a"><matrix value="1 0 0 5  0 1 0 6  0 0 1 7  0 0 0 1"/></transform>
            <transform name="b"><scale value="2"/><translate value="1, 0, 0"/></transform>
            <transform name="c"><rotate value="0, 0, 1" angle="90"/></transform>
            <transform name="d"><lookat origin="1, 2, 3" target="1, 2, 4" up="0, 1, 0"/></transform>
            <transform name="e"><lookat origin="0, 0, 0" target="0, 0, 1"/></transform>
            <transform name="f"><scale z="-1"/><translate y="2"/></transform>
            <transform name="g"><matrix value="2 0 0  0 3 0  0 0 4"/></transform>
        </shape></scene>"#,
    );
    let s = first(&root, "shape");
    let id = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    let with = |mut m: [[f64; 4]; 4], f: &dyn Fn(&mut [[f64; 4]; 4])| {
        f(&mut m);
        m
    };
    // Row-major as written.
    assert_mat(&transform_of(s, "a"), with(id, &|m| (m[0][3], m[1][3], m[2][3]) = (5.0, 6.0, 7.0)));
    // Uniform scale 2, then translate by x=1 (applied after the scale).
    assert_mat(&transform_of(s, "b"), with(id, &|m| (m[0][0], m[1][1], m[2][2], m[0][3]) = (2.0, 2.0, 2.0, 1.0)));
    assert_mat(&transform_of(s, "c"), with(id, &|m| (m[0][0], m[0][1], m[1][0], m[1][1]) = (0.0, -1.0, 1.0, 0.0)));
    // Looking down +z with y up: no rotation, translated to the origin.
    assert_mat(&transform_of(s, "d"), with(id, &|m| (m[0][3], m[1][3], m[2][3]) = (1.0, 2.0, 3.0)));
    // No up: Mitsuba picks the first vector of coordinate_system(dir) = (1,0,0) for dir = +z,
    // so left = up × dir = (0,-1,0) and the new up = dir × left = (1,0,0).
    assert_mat(
        &transform_of(s, "e"),
        [[0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
    );
    // Missing components: scale defaults to 1, translate to 0.
    assert_mat(&transform_of(s, "f"), with(id, &|m| (m[2][2], m[1][3]) = (-1.0, 2.0)));
    // 3x3 matrices fill the linear part.
    assert_mat(&transform_of(s, "g"), with(id, &|m| (m[0][0], m[1][1], m[2][2]) = (2.0, 3.0, 4.0)));
}

#[test]
fn animation_keyframes() {
    let root = parse(
        r#"<scene version="3.0.0"><sensor type="perspective">
            <animation name="to_world">
                <transform time="0"><translate x="1"/></transform>
                <transform time="0.5"><translate x="2"/></transform>
                <transform time="1"><translate x="3"/><scale value="2"/></transform>
            </animation>
        </sensor></scene>"#,
    );
    match value(first(&root, "sensor"), "to_world") {
        Value::Animation(k) => {
            assert_eq!(k.iter().map(|(t, _)| *t).collect::<Vec<_>>(), vec![0.0, 0.5, 1.0]);
            assert_eq!(k[1].1.m[0][3], 2.0);
            assert_eq!((k[2].1.m[0][3], k[2].1.m[0][0]), (6.0, 2.0));
        }
        v => panic!("{:?}", v),
    }
    let e = parse_err(
        r#"<scene version="3.0.0"><sensor type="perspective"><animation name="to_world">
            <transform time="1"><translate x="1"/></transform>
            <transform time="0.5"><translate x="2"/></transform>
        </animation></sensor></scene>"#,
    );
    assert!(e.contains("test.xml:3:") && e.contains("must increase"), "{}", e);
    let e = parse_err(
        r#"<scene version="3.0.0"><sensor type="perspective"><animation name="to_world">
            <transform time="1"><translate x="1"/></transform>
        </animation></sensor></scene>"#,
    );
    assert!(e.contains("at least two"), "{}", e);
}

#[test]
fn upgrade_of_a_version_0_4_scene() {
    let root = parse(
        r#"<scene version="0.4.0">
            <default name="maxDepth" value="5"/>
            <integrator type="path"><integer name="maxDepth" value="$maxDepth"/></integrator>
            <bsdf type="diffuse" id="_mat"><rgb name="diffuseReflectance" value="0.25"/></bsdf>
            <bsdf type="plastic" id="p"><rgb name="diffuseReflectance" value="0.5"/><float name="intIOR" value="1.5"/></bsdf>
            <texture type="bitmap" id="t"><float name="uscale" value="8"/><float name="voffset" value="0.5"/></texture>
            <sensor type="perspective"><transform name="toWorld">
                <lookAt origin="1, 2, 3" target="1, 2, 4" up="0, 1, 0"/>
            </transform></sensor>
            <shape type="sphere"><ref id="_mat"/></shape>
        </scene>"#,
    );
    // camelCase names → snake_case; <default> names are kept as written.
    assert!(matches!(value(first(&root, "integrator"), "max_depth"), Value::Integer(5)));
    let bsdfs: Vec<&Arc<Node>> = root.children.iter().map(|c| &c.node).filter(|n| n.tag == "bsdf").collect();
    // diffuse_reflectance → reflectance only for the diffuse BSDF; reserved ids renamed.
    assert_eq!(bsdfs[0].id.as_deref(), Some("ID_mat__UPGR"));
    assert!(matches!(value(bsdfs[0], "reflectance"), Value::Color(_)));
    assert!(matches!(value(bsdfs[1], "diffuse_reflectance"), Value::Color(_)));
    assert!(matches!(value(bsdfs[1], "int_ior"), Value::Float(v) if *v == 1.5));
    // uscale/voffset → to_uv = scale(8, 1) · translate(0, 0.5).
    let t = first(&root, "texture");
    assert!(!t.has("uscale") && !t.has("voffset"));
    assert_mat(
        &transform_of(t, "to_uv"),
        [[8.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.5], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
    );
    // lookAt → lookat, toWorld → to_world.
    let m = transform_of(first(&root, "sensor"), "to_world");
    assert_eq!((m[0][3], m[1][3], m[2][3]), (1.0, 2.0, 3.0));
    // The renamed reference still resolves to the renamed definition.
    let shape = first(&root, "shape");
    assert!(Arc::ptr_eq(&shape.children[0].node, bsdfs[0]));

    // A 3.0 file is not upgraded.
    let root = parse(r#"<scene version="3.0.0"><shape type="cube"><float name="maxDepth" value="1"/></shape></scene>"#);
    assert!(first(&root, "shape").has("maxDepth"));
}

#[test]
fn defaults_and_defines() {
    let xml = r#"<scene version="3.0.0">
        <default name="spp" value="16"/>
        <default name="s" value="x"/>
        <default name="integrator" value="path"/>
        <integrator type="$integrator"/>
        <sampler type="independent"><integer name="sample_count" value="$spp"/><string name="t" value="$s-$spp-$"/></sampler>
    </scene>"#;
    let root = parse(xml);
    assert_eq!(first(&root, "integrator").plugin, "path");
    let s = first(&root, "sampler");
    assert!(matches!(value(s, "sample_count"), Value::Integer(16)));
    // Longest name wins ($spp, not $s + "pp"); a lone '$' stays.
    assert!(matches!(value(s, "t"), Value::String(v) if v == "x-16-$"));
    // -D overrides beat <default>.
    let defs = vec![("spp".to_string(), "4".to_string()), ("integrator".to_string(), "direct".to_string())];
    let root = parse_str(xml, Path::new(V), &defs).unwrap();
    assert_eq!(first(&root, "integrator").plugin, "direct");
    assert!(matches!(value(first(&root, "sampler"), "sample_count"), Value::Integer(4)));
    // A parameter used before its default is unknown at that point (Mitsuba reads in order).
    let e = parse_err(
        r#"<scene version="3.0.0">
            <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
            <default name="spp" value="16"/>
        </scene>"#,
    );
    assert!(e.contains("test.xml:2:") && e.contains("unknown parameter '$spp'"), "{}", e);
}

#[test]
fn references_share_nodes() {
    let root = parse(
        r#"<scene version="3.0.0">
            <shape type="sphere"><ref id="m"/><ref name="interior" id="med"/></shape>
            <bsdf type="diffuse" id="m"/>
            <medium type="homogeneous" id="med"/>
            <shape type="cube"><ref id="m"/></shape>
            <alias id="m" as="m2"/>
            <shape type="disk"><ref id="m2"/></shape>
        </scene>"#,
    );
    let shapes: Vec<&Arc<Node>> = root.children.iter().map(|c| &c.node).filter(|n| n.tag == "shape").collect();
    let bsdf = first(&root, "bsdf");
    // Forward reference, shared Arc, alias.
    assert!(Arc::ptr_eq(&shapes[0].children[0].node, bsdf));
    assert!(Arc::ptr_eq(&shapes[1].children[0].node, bsdf));
    assert!(Arc::ptr_eq(&shapes[2].children[0].node, bsdf));
    assert_eq!(shapes[0].children[0].name, None);
    let interior = shapes[0].child_named("interior").expect("named ref");
    assert!(Arc::ptr_eq(&interior.node, first(&root, "medium")));
    // Named nested plugins.
    let root = parse(
        r#"<scene version="3.0.0"><bsdf type="diffuse">
            <texture type="bitmap" name="reflectance"><string name="filename" value="a.png"/></texture>
        </bsdf></scene>"#,
    );
    let t = first(&root, "bsdf").child_named("reflectance").expect("nested texture");
    assert_eq!((t.node.tag.as_str(), t.node.plugin.as_str()), ("texture", "bitmap"));
}

#[test]
fn spectra() {
    let root = parse(
        r#"<scene version="3.0.0">
            <bsdf type="diffuse"><spectrum name="reflectance" value="0.5"/></bsdf>
            <bsdf type="diffuse"><spectrum name="reflectance" value="360:2, 830:2"/></bsdf>
            <bsdf type="conductor"><spectrum name="eta" value="360:2, 830:2"/></bsdf>
            <emitter type="area"><spectrum name="radiance" value="360:2, 830:2"/></emitter>
            <emitter type="area"><spectrum name="radiance" value="7"/></emitter>
            <emitter type="area"><spectrum type="d65" name="radiance"><float name="scale" value="2"/></spectrum></emitter>
            <texture type="blackbody" id="bb"><spectrum name="x" value="400:0.1 700:0.1"/></texture>
        </scene>"#,
    );
    let ns: Vec<&Arc<Node>> = root.children.iter().map(|c| &c.node).collect();
    // Constant outside an emitter: uniform, as given.
    assert!(matches!(value(ns[0], "reflectance"), Value::Float(v) if *v == 0.5));
    assert_eq!(ns[0].color_opt("reflectance").unwrap(), Some([0.5; 3]));
    let c = |n: &Node, name: &str| match value(n, name) {
        Value::Color(c) => *c,
        v => panic!("{:?}", v),
    };
    // Flat 2 over the whole table. Reflectance and eta are seen under D65, whose white is
    // (1, 1, 1) in linear sRGB: ≈ grey 2 (0.9989·2 with the quadrature); the reflectance clamps
    // to 1, eta does not. The emitter takes the list as the radiance itself: equal-energy white
    // ×2 = 2·(1.2048, 0.9483, 0.9089) (row sums of the XYZ→sRGB matrix).
    assert_eq!(c(ns[1], "reflectance"), [1.0, 1.0, 1.0]);
    for k in 0..3 {
        assert!((c(ns[2], "eta")[k] - 2.0).abs() < 4e-3, "{:?}", c(ns[2], "eta"));
    }
    let row_sums = [1.204794, 0.948291, 0.908916];
    for (k, e) in row_sums.iter().enumerate() {
        assert!((c(ns[3], "radiance")[k] - 2.0 * e).abs() < 4e-3, "{:?}", c(ns[3], "radiance"));
        // A uniform emitter spectrum is the same equal-energy white.
        assert!((c(ns[4], "radiance")[k] - 7.0 * e).abs() < 1e-5, "{:?}", c(ns[4], "radiance"));
    }
    // A spectrum plugin is a texture node.
    let d = ns[5].child_named("radiance").expect("spectrum plugin");
    assert_eq!((d.node.tag.as_str(), d.node.plugin.as_str()), ("texture", "d65"));
    // Not an emitter's own parameter: under D65, 400–700 nm misses only the tails: ≈ grey 0.1.
    let v = c(ns[6], "x");
    for k in 0..3 {
        assert!((v[k] / 0.1 - 1.0).abs() < 0.02, "{:?}", v);
    }
}

/// Mitsuba 3.9.1 converts spectra the same way whatever the file's declared version (its loaded
/// values for 0.6.0, 2.0.0 and 3.0.0 files are equal); so does covtrace, after upgrading 0.x names.
#[test]
fn spectrum_rule_does_not_depend_on_the_scene_version() {
    let xml = |v: &str, radiance: &str| {
        format!(
            r#"<scene version="{v}"><shape type="sphere"><bsdf type="diffuse"><spectrum name="reflectance" value="400:0.3, 500:0.9, 700:0.2"/></bsdf>
               <emitter type="area"><spectrum name="{radiance}" value="15"/></emitter></shape></scene>"#
        )
    };
    let get = |root: &Node| {
        let shape = first(root, "shape");
        (first(shape, "bsdf").color_opt("reflectance").unwrap(), first(shape, "emitter").color_opt("radiance").unwrap())
    };
    let new = get(&parse(&xml("3.0.0", "radiance")));
    assert_eq!(get(&parse(&xml("2.0.0", "radiance"))), new);
    assert_eq!(get(&parse(&xml("0.6.0", "radiance"))), new);
    // Mitsuba 3.9.1's values (bench/mitsuba/spectrum_oracle.json, cases refl_three and emit_uniform_big).
    let (r, e) = (new.0.unwrap(), new.1.unwrap());
    for (g, m) in r.iter().zip([0.37280988693237305, 0.7860312461853027, 0.6112354397773743]) {
        assert!((g - m).abs() < 1e-5, "{:?}", r);
    }
    for (g, m) in e.iter().zip([18.071908950805664, 14.224365234375, 13.633740425109863]) {
        assert!((g - m).abs() < 1e-4, "{:?}", e);
    }
}

/// The oracle for every case of the spectrum rule: `bench/mitsuba/spectra.xml` loaded by
/// Mitsuba 3.9.1 (scalar_rgb), its parameters read back with `mi.traverse` and committed in
/// `bench/mitsuba/spectrum_oracle.json` by `bench/mitsuba/spectrum_oracle.py`. Uniform and list
/// spectra on BSDFs, emitters, textures nested in either, unbounded parameters (eta, k), clamping,
/// and the Cornell box's measured lists. Mitsuba converts in single precision, covtrace in double:
/// agreement to 1e-5 relative (f32 rounding of a 1000-term sum is ~1e-6).
#[test]
fn spectra_match_mitsuba_loaded_values() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/mitsuba");
    let root = parse_file(&dir.join("spectra.xml"), &[]).unwrap_or_else(|e| panic!("{}", e));
    let text = std::fs::read_to_string(dir.join("spectrum_oracle.json")).expect("spectrum_oracle.json");
    let oracle: serde_json::Value = serde_json::from_str(&text).expect("oracle json");
    assert_eq!(oracle["mitsuba"], "3.9.1");
    let cases = oracle["cases"].as_object().expect("cases");
    assert!(cases.len() >= 25, "{} cases", cases.len());
    for (id, case) in cases {
        let shape = root
            .children
            .iter()
            .map(|c| &c.node)
            .find(|n| n.id.as_deref() == Some(id.as_str()))
            .unwrap_or_else(|| panic!("no shape {} in spectra.xml", id));
        // "bsdf" / "emitter" / "emitter/radiance": nested plugin tags, then parameter names.
        let path: Vec<&str> = case["element"].as_str().unwrap().split('/').collect();
        let mut node: &Node = first(shape, path[0]);
        for name in &path[1..] {
            node = &node.child_named(name).unwrap_or_else(|| panic!("{}: no nested {}", id, name)).node;
        }
        let param = case["param"].as_str().unwrap();
        let expect: Vec<f64> = match &case["value"] {
            serde_json::Value::Array(a) => a.iter().map(|v| v.as_f64().unwrap()).collect(),
            v => vec![v.as_f64().unwrap()],
        };
        let got: Vec<f64> = match value(node, param) {
            Value::Float(v) => vec![*v],
            Value::Color(c) => c.to_vec(),
            v => panic!("{}: {:?}", id, v),
        };
        // A plain number is grey (Mitsuba reports a float radiance as a grey colour).
        let rgb = |v: &[f64]| if v.len() == 1 { vec![v[0]; 3] } else { v.to_vec() };
        for (g, e) in rgb(&got).iter().zip(&rgb(&expect)) {
            assert!((g - e).abs() <= 1e-5 * e.abs().max(1.0), "{}.{}: covtrace {:?} vs Mitsuba {:?}", id, param, got, expect);
        }
    }
}

#[test]
fn spectrum_file_and_path_and_include() {
    let d = temp_dir("files");
    std::fs::create_dir_all(d.join("sub/data")).unwrap();
    std::fs::write(d.join("sub/data/flat.spd"), "# flat\n360 2\n830 2\n").unwrap();
    std::fs::write(
        d.join("sub/inc.xml"),
        r#"<scene version="3.0.0">
            <default name="r" value="0.25"/>
            <bsdf type="diffuse" id="shared"><rgb name="reflectance" value="$r"/></bsdf>
        </scene>"#,
    )
    .unwrap();
    std::fs::write(
        d.join("main.xml"),
        r#"<scene version="3.0.0">
            <shape type="sphere" id="before"/>
            <path value="sub/data"/>
            <include filename="sub/inc.xml"/>
            <emitter type="area" id="e"><spectrum name="radiance" filename="flat.spd"/></emitter>
            <shape type="cube"><ref id="shared"/></shape>
        </scene>"#,
    )
    .unwrap();
    let root = parse_file(&d.join("main.xml"), &[]).unwrap_or_else(|e| panic!("{}", e));
    let before = first(&root, "shape");
    assert_eq!(before.search_paths.as_slice(), &[d.clone()]);
    // The included file's children are spliced into the scene, located in that file.
    let b = first(&root, "bsdf");
    assert_eq!(b.loc.file.as_path(), d.join("sub/inc.xml"));
    assert!(matches!(value(b, "reflectance"), Value::Color(v) if *v == [0.25; 3]));
    assert_eq!(b.search_paths.as_slice(), &[d.join("sub"), d.join("sub/data"), d.clone()]);
    let e = first(&root, "emitter");
    assert_eq!(e.search_paths.as_slice(), &[d.clone(), d.join("sub/data")]);
    match value(e, "radiance") {
        Value::Color(v) => assert!((v[0] - 2.0 * 1.204794).abs() < 4e-3, "{:?}", v),
        v => panic!("{:?}", v),
    }
    let cube = root.children.iter().map(|c| &c.node).find(|n| n.plugin == "cube").unwrap();
    assert!(Arc::ptr_eq(&cube.children[0].node, b));

    // Include errors: missing file, cycle.
    std::fs::write(d.join("missing.xml"), "<scene version=\"3.0.0\">\n  <include filename=\"nope.xml\"/>\n</scene>")
        .unwrap();
    let e = parse_file(&d.join("missing.xml"), &[]).unwrap_err().to_string();
    assert!(e.contains("missing.xml:2:3") && e.contains("'nope.xml' not found"), "{}", e);
    std::fs::write(d.join("a.xml"), "<scene version=\"3.0.0\"><include filename=\"b.xml\"/></scene>").unwrap();
    std::fs::write(d.join("b.xml"), "<scene version=\"3.0.0\">\n<include filename=\"a.xml\"/></scene>").unwrap();
    let e = parse_file(&d.join("a.xml"), &[]).unwrap_err().to_string();
    assert!(e.contains("include cycle") && e.contains("b.xml:2:1"), "{}", e);
    // An error inside an included file names that file and where it was included.
    std::fs::write(d.join("bad.xml"), "<scene version=\"3.0.0\">\n\n<float name=\"x\" value=\"abc\"/></scene>")
        .unwrap();
    std::fs::write(
        d.join("top.xml"),
        "<scene version=\"3.0.0\"><shape type=\"cube\"><include filename=\"bad.xml\"/></shape></scene>",
    )
    .unwrap();
    let e = parse_file(&d.join("top.xml"), &[]).unwrap_err().to_string();
    assert!(e.contains("bad.xml:3:") && e.contains("is not a number") && e.contains("top.xml:1:"), "{}", e);
    // Missing <path> folder.
    let e = parse_err(r#"<scene version="3.0.0"><path value="no/such/folder"/></scene>"#);
    assert!(e.contains("folder 'no/such/folder' not found"), "{}", e);
    let _ = std::fs::remove_dir_all(&d);
}

fn assert_error(xml: &str, line: u32, expect: &str) -> Error {
    let err = parse_str(xml, Path::new(V), &[]).err().unwrap_or_else(|| panic!("expected an error for {}", xml));
    let loc = err.loc.clone().unwrap_or_else(|| panic!("no location in {}", err));
    assert_eq!(loc.file.as_path(), Path::new(V));
    assert_eq!(loc.line, line, "{}", err);
    assert!(err.msg.contains(expect), "'{}' does not contain '{}'", err, expect);
    err
}

#[test]
fn malformed_and_invalid_input() {
    // Truncated / malformed XML: the parser's own position.
    let e = assert_error("<scene version=\"3.0.0\">\n  <shape type=\"cube\">\n", 3, "malformed XML");
    assert!(e.to_string().starts_with("/virtual/dir/test.xml:3:"), "{}", e);
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"cube\"></bsdf></scene>", 2, "malformed XML");
    // Wrong value types.
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"cube\">\n<float name=\"x\" value=\"abc\"/></shape></scene>",
        3,
        "value 'abc' of <float name='x'> is not a number",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><integer name=\"n\" value=\"1.5\"/></shape></scene>",
        2,
        "is not an integer",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><boolean name=\"b\" value=\"yes\"/></shape></scene>",
        2,
        "must be true or false",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><rgb name=\"c\" value=\"1 2\"/></shape></scene>",
        2,
        "1 or 3 numbers",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><point name=\"p\" x=\"1\"/></shape></scene>",
        2,
        "'y' is missing",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><spectrum name=\"s\" value=\"500:1, 400:2\"/></shape></scene>",
        2,
        "strictly increasing",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><spectrum name=\"s\" value=\"500-1, 600:2\"/></shape></scene>",
        2,
        "wavelength:value",
    );
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\"><transform name=\"t\"><scale x=\"0\"/></transform></shape></scene>", 2, "singular");
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\"><transform name=\"t\"><matrix value=\"1 2 3\"/></transform></shape></scene>", 2, "16 (or 9) numbers");
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\"><transform name=\"t\"><lookat origin=\"0 0 0\" target=\"0 0 0\"/></transform></shape></scene>", 2, "invalid <lookat>");
    // Unknown element, unknown attribute, misplaced operations, missing type.
    assert_error("<scene version=\"3.0.0\">\n\n<shap type=\"cube\"/></scene>", 3, "unknown element <shap>");
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"cube\" typo=\"1\"/></scene>",
        2,
        "unexpected attribute 'typo'",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"cube\"><translate x=\"1\"/></shape></scene>",
        2,
        "only occur inside <transform>",
    );
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"cube\"><transform name=\"t\"><float name=\"x\" value=\"1\"/></transform></shape></scene>", 2, "cannot occur inside <transform>");
    assert_error("<scene version=\"3.0.0\">\n<bsdf id=\"x\"/></scene>", 2, "<bsdf> needs a type=\"...\" attribute");
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\"><float name=\"x\" value=\"1\"><rgb name=\"c\" value=\"1\"/></float></shape></scene>", 2, "cannot occur inside the property");
    // References and ids.
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\">\n<ref id=\"nothing\"/></shape><bsdf type=\"diffuse\" id=\"x\"/></scene>", 3, "<ref id='nothing'>: no object has this id (ids defined: x)");
    assert_error(
        "<scene version=\"3.0.0\">\n<bsdf type=\"diffuse\" id=\"x\"/>\n<bsdf type=\"diffuse\" id=\"x\"/></scene>",
        3,
        "duplicate id 'x' (first defined at /virtual/dir/test.xml:2:1)",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<bsdf type=\"diffuse\" id=\"_x\"/></scene>",
        2,
        "leading underscores are reserved",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<shape type=\"a\"><string name=\"f\" value=\"$nope\"/></shape></scene>",
        2,
        "unknown parameter '$nope'",
    );
    // Root and version.
    assert_error("<shape type=\"cube\"/>", 1, "root element must be <scene>");
    assert_error("<scene>\n</scene>", 1, "missing its 'version' attribute");
    assert_error("<scene version=\"3\">\n</scene>", 1, "could not parse version '3'");
    assert_error("<scene version=\"3.0.0\">\n<shape type=\"a\">text</shape></scene>", 2, "unexpected text 'text'");
    // A self-containing reference cycle cannot become a tree.
    assert_error(
        "<scene version=\"3.0.0\">\n<bsdf type=\"twosided\" id=\"a\">\n<ref id=\"a\"/></bsdf></scene>",
        3,
        "reference cycle",
    );
}

/// Independent oracle for the spectrum rule: Mitsuba 3's own rgb-variant rendering of
/// `bsdf_spheres/test_arealight_path.xml`, whose only light is the spectral list
/// `400:0, 500:8, 600:15.6, 700:18.4`. Its brightest pixels see that light reflected by a grey
/// BSDF, so their colour ratios g/r and b/r are those of the emitter's RGB. Across the six
/// brightest pixels these ratios vary by < 3e-4 relative (Monte Carlo noise), hence the 2e-3
/// tolerance. (The hand-made `cbox-rgb.xml` equivalent (18.387, 10.9873, 2.75357) would be off
/// by 14 % in g/r: those numbers come from an older conversion.)
#[test]
fn spectral_emitter_matches_mitsuba_rgb_reference() {
    let dir = shared_dir().join("scenes/mitsuba-data/tests/scenes/bsdf_spheres");
    let (scene, reference) = (dir.join("test_arealight_path.xml"), dir.join("refs/test_arealight_ref_rgb.exr"));
    if !scene.is_file() || !reference.is_file() {
        println!("SKIPPED: {} or its reference not found", scene.display());
        return;
    }
    let root = parse_file(&scene, &[]).unwrap_or_else(|e| panic!("{}", e));
    let light = root.children.iter().find(|c| c.node.children.iter().any(|e| e.node.tag == "emitter")).expect("light");
    let emitter = &light.node.children.iter().find(|c| c.node.tag == "emitter").unwrap().node;
    let rgb = emitter.color_opt("radiance").unwrap().expect("radiance");
    let img = exr::prelude::read_first_rgba_layer_from_file(
        &reference,
        |res, _| (res.width(), vec![[0f32; 3]; res.width() * res.height()]),
        |(w, px): &mut (usize, Vec<[f32; 3]>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = [r, g, b]
        },
    )
    .expect("reference image");
    let pixels = &img.layer_data.channel_data.pixels.1;
    let best = pixels.iter().max_by(|a, b| (a[0] + a[1] + a[2]).total_cmp(&(b[0] + b[1] + b[2]))).unwrap();
    let (ref_g, ref_b) = (best[1] as f64 / best[0] as f64, best[2] as f64 / best[0] as f64);
    let (our_g, our_b) = (rgb[1] / rgb[0], rgb[2] / rgb[0]);
    assert!((our_g / ref_g - 1.0).abs() < 2e-3, "g/r: ours {} ({:?}) vs Mitsuba {} ({:?})", our_g, rgb, ref_g, best);
    assert!((our_b / ref_b - 1.0).abs() < 2e-3, "b/r: ours {} ({:?}) vs Mitsuba {} ({:?})", our_b, rgb, ref_b, best);
}

#[test]
fn duplicate_parameters_are_errors() {
    assert_error(
        "<scene version=\"3.0.0\">\n<bsdf type=\"diffuse\">\n<rgb name=\"reflectance\" value=\"1\"/>\n<rgb name=\"reflectance\" value=\"0.5\"/></bsdf></scene>",
        4,
        "parameter 'reflectance' of bsdf 'diffuse' is given twice (first at /virtual/dir/test.xml:3:1)",
    );
    assert_error(
        "<scene version=\"3.0.0\">\n<bsdf type=\"diffuse\">\n<rgb name=\"reflectance\" value=\"1\"/>\n<texture type=\"bitmap\" name=\"reflectance\"/></bsdf></scene>",
        4,
        "given twice",
    );
    // Unnamed nested plugins never clash.
    parse(
        "<scene version=\"3.0.0\"><shape type=\"obj\"><bsdf type=\"diffuse\"/><emitter type=\"area\"/></shape></scene>",
    );
}

#[test]
fn included_plugin_roots_and_old_includes() {
    let d = temp_dir("incroot");
    std::fs::write(d.join("mat.xml"), r#"<bsdf version="3.0.0" type="diffuse" id="m"><rgb name="reflectance" value="0.3"/></bsdf>"#)
        .unwrap();
    std::fs::write(
        d.join("old.xml"),
        r#"<scene version="0.5.0"><bsdf type="plastic" id="o"><float name="intIOR" value="1.4"/></bsdf></scene>"#,
    )
    .unwrap();
    std::fs::write(
        d.join("main.xml"),
        r#"<scene version="3.0.0">
            <shape type="sphere"><include filename="mat.xml"/></shape>
            <include filename="old.xml"/>
            <shape type="cube"><ref id="m"/><ref id="o" name="second"/></shape>
        </scene>"#,
    )
    .unwrap();
    let root = parse_file(&d.join("main.xml"), &[]).unwrap_or_else(|e| panic!("{}", e));
    let sphere = first(&root, "shape");
    // A file whose root is a plugin becomes a nested plugin of the including element.
    let m = &sphere.children[0].node;
    assert_eq!((m.tag.as_str(), m.plugin.as_str(), m.id.as_deref()), ("bsdf", "diffuse", Some("m")));
    // An included 0.5 file is upgraded on its own version (the main file is 3.0).
    let o = root.children.iter().map(|c| &c.node).find(|n| n.id.as_deref() == Some("o")).unwrap();
    assert!(matches!(value(o, "int_ior"), Value::Float(v) if *v == 1.4));
    let cube = root.children.iter().map(|c| &c.node).find(|n| n.plugin == "cube").unwrap();
    assert!(Arc::ptr_eq(&cube.children[0].node, m));
    assert!(Arc::ptr_eq(&cube.child_named("second").unwrap().node, o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn rgb_inside_a_spectrum_plugin_is_its_color() {
    // Mitsuba passes an <rgb> nested in <spectrum type=...> as the plugin's 'color'.
    let root = parse(
        r#"<scene version="3.0.0"><emitter type="point">
            <spectrum type="srgb" name="intensity"><rgb name="value" value="1, 2, 3"/></spectrum>
        </emitter></scene>"#,
    );
    let s = &first(&root, "emitter").child_named("intensity").unwrap().node;
    assert_eq!(s.tag, "texture");
    assert!(matches!(value(s, "color"), Value::Color(v) if *v == [1.0, 2.0, 3.0]));
}

#[test]
fn dump_shows_structure_once_per_shared_node() {
    let root = parse(
        r#"<scene version="3.0.0"><bsdf type="diffuse" id="m"><float name="x" value="0.5"/></bsdf>
            <shape type="sphere"><ref id="m" name="bsdf"/></shape></scene>"#,
    );
    let d = super::xml::dump_tree(&root);
    let lines: Vec<&str> = d.lines().collect();
    assert_eq!(lines.len(), 5, "{}", d);
    assert!(lines[1].starts_with("  bsdf 'diffuse' id=m  [/virtual/dir/test.xml:1:"), "{}", d);
    assert_eq!(lines[2], "    float x = 0.5");
    assert_eq!(lines[4], "    bsdf 'diffuse' id=m name=bsdf (shared, shown above)");
}

/// Not a check: prints the tree of one 0.5 scene for eyeballing (`--nocapture`).
#[test]
fn dump_lajolla_matpreview() {
    let f = shared_dir().join("scenes/lajolla/matpreview/matpreview.xml");
    if !f.is_file() {
        println!("SKIPPED: {} not found", f.display());
        return;
    }
    let root = parse_file(&f, &[]).unwrap_or_else(|e| panic!("{}", e));
    assert!(root.children.len() > 3);
    println!("{}", super::xml::dump_tree(&root));
}

/// Every truncation and many single-byte corruptions of a feature-rich scene give an error or a
/// tree, never a panic; truncations before the closing tag are always errors.
#[test]
fn damaged_input_never_panics() {
    let xml = r#"<scene version="0.5.0">
    <default name="spp" value="4"/>
    <integrator type="path"><integer name="maxDepth" value="$spp"/></integrator>
    <bsdf type="diffuse" id="_m"><spectrum name="diffuseReflectance" value="400:0.5, 700:0.25"/></bsdf>
    <shape type="obj"><string name="filename" value="x.obj"/><ref id="_m"/>
        <transform name="toWorld"><lookAt origin="0,0,0" target="0,0,1"/><rotate x="1" angle="3"/>
        <matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/><scale value="2"/></transform>
        <emitter type="area"><rgb name="radiance" value="1, 2, 3"/></emitter>
    </shape>
    <sensor type="perspective"><animation name="toWorld">
        <transform time="0"><translate x="1"/></transform><transform time="1"><translate y="1"/></transform>
    </animation><float name="uscale" value="2"/></sensor>
</scene>"#;
    parse(xml);
    let end = xml.rfind("</scene>").unwrap();
    for cut in 0..xml.len() {
        if !xml.is_char_boundary(cut) {
            continue;
        }
        let r = parse_str(&xml[..cut], Path::new(V), &[]);
        if cut <= end {
            assert!(r.is_err(), "truncation at {} parsed", cut);
        }
    }
    let bytes = xml.as_bytes();
    for i in (0..bytes.len()).step_by(3) {
        for rep in [b'<', b'"', b'$', b'x', b':', b' ', b'_', b'A', b'/', b'9'] {
            let mut b = bytes.to_vec();
            b[i] = rep;
            if let Ok(s) = std::str::from_utf8(&b) {
                let _ = parse_str(s, Path::new(V), &[]);
            }
        }
    }
}
