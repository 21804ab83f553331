//! Bad input never panics: every scene in scenes/ (and a sample of the shared Mitsuba scenes when
//! they are present) is broken in many ways — truncated, each attribute value replaced by garbage,
//! each element removed, duplicated, renamed or moved, each file reference pointed at a missing,
//! wrong or corrupt file — and each variant must either load or fail with an error that names the
//! scene file and a line in it. A panic is a failure whatever its message.
use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// One broken copy of a scene file.
struct Variant {
    what: String,
    xml: String,
    /// A file (besides the one located) that an error must name.
    also_names: Option<String>,
}

/// Attribute values tried in place of each written one.
const GARBAGE: [&str; 12] = [
    "",
    "garbage",
    "-1",
    "0",
    "NaN",
    "inf",
    "-1e30",
    "1e30",
    "1e400",
    "99999999999999999999",
    "4294967296",
    "1, 2",
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn splice(text: &str, range: std::ops::Range<usize>, with: &str) -> String {
    format!("{}{}{}", &text[..range.start], with, &text[range.end..])
}

/// Files that a `filename` may be pointed at instead: missing, a folder, empty, of the wrong kind,
/// truncated copies of the repository's meshes and textures.
fn wrong_files(tmp: &Path) -> Vec<String> {
    let scenes = repo().join("scenes");
    let mut out = vec![
        "no/such/file.obj".to_string(),
        scenes.join("meshes").display().to_string(),
        scenes.join("cornell-box.xml").display().to_string(),
    ];
    let empty = tmp.join("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    out.push(empty.display().to_string());
    for f in [
        "meshes/fig5_14_mirror.obj",
        "textures/gaussian_spot.png",
        "textures/sky.exr",
    ] {
        let src = scenes.join(f);
        let bytes = std::fs::read(&src).unwrap();
        let name = src.file_name().unwrap().to_string_lossy().to_string();
        // The whole file under another kind's extension is found by its content or its name.
        out.push(src.display().to_string());
        for (tag, len) in [("half", bytes.len() / 2), ("head", bytes.len().min(40))] {
            let p = tmp.join(format!("{}_{}", tag, name));
            std::fs::write(&p, &bytes[..len]).unwrap();
            out.push(p.display().to_string());
        }
    }
    out
}

/// The broken variants of `xml`; `budget` caps the attribute and element variants (spread evenly).
fn variants(xml: &str, files: &[String], truncations: usize, budget: usize) -> Vec<Variant> {
    let doc = roxmltree::Document::parse(xml).expect("the original scene parses");
    let mut out = Vec::new();
    // Truncated at evenly spread byte offsets.
    for k in 1..=truncations {
        let mut at = xml.len() * k / (truncations + 1);
        while !xml.is_char_boundary(at) {
            at += 1;
        }
        out.push(Variant {
            what: format!("truncated at byte {}", at),
            xml: xml[..at].to_string(),
            also_names: None,
        });
    }
    let mut rest = Vec::new();
    let root = doc.root_element();
    let scene_end = root.range().end - "</scene>".len();
    for n in root.descendants().filter(|n| n.is_element()) {
        let label = n
            .attribute("name")
            .map(|v| format!(" name=\"{}\"", v))
            .unwrap_or_default();
        for a in n.attributes() {
            let r = a.range_value();
            let tries: Vec<&str> = if a.name() == "filename" {
                files.iter().map(|s| s.as_str()).collect()
            } else {
                GARBAGE.to_vec()
            };
            for g in tries {
                rest.push(Variant {
                    what: format!(
                        "<{}{}> {}=\"{}\" -> \"{}\"",
                        n.tag_name().name(),
                        label,
                        a.name(),
                        a.value(),
                        g
                    ),
                    xml: splice(xml, r.clone(), g),
                    also_names: None,
                });
            }
        }
        if n == root {
            continue;
        }
        let r = n.range();
        let elem = &xml[r.clone()];
        let name = n.tag_name().name();
        rest.push(Variant {
            what: format!("<{}> line {} removed", name, pos(&doc, r.start)),
            xml: splice(xml, r.clone(), ""),
            also_names: None,
        });
        rest.push(Variant {
            what: format!("<{}> line {} duplicated", name, pos(&doc, r.start)),
            xml: splice(xml, r.clone(), &format!("{}{}", elem, elem)),
            also_names: None,
        });
        // An unknown element name (the closing tag too).
        let renamed = if elem.ends_with("/>") {
            format!("<frobnicate{}", &elem[1 + name.len()..])
        } else {
            format!(
                "<frobnicate{}</frobnicate>",
                &elem[1 + name.len()..elem.len() - name.len() - 3]
            )
        };
        rest.push(Variant {
            what: format!("<{}> line {} renamed", name, pos(&doc, r.start)),
            xml: splice(xml, r.clone(), &renamed),
            also_names: None,
        });
        // Wrong nesting: inside a property, and moved to the top level.
        rest.push(Variant {
            what: format!("<{}> line {} inside a <float>", name, pos(&doc, r.start)),
            xml: splice(
                xml,
                r.clone(),
                &format!("<float name=\"x\" value=\"1\">{}</float>", elem),
            ),
            also_names: None,
        });
        if n.parent() != Some(root) {
            let moved = format!(
                "{}{}{}{}",
                &xml[..r.start],
                &xml[r.end..scene_end],
                elem,
                &xml[scene_end..]
            );
            rest.push(Variant {
                what: format!(
                    "<{}> line {} moved to the top level",
                    name,
                    pos(&doc, r.start)
                ),
                xml: moved,
                also_names: None,
            });
        }
    }
    // An even spread of at most `budget` of them (always including the first and last).
    let step = (rest.len() as f64 / budget.max(1) as f64).max(1.0);
    let mut i = 0.0;
    while (i as usize) < rest.len() {
        out.push(std::mem::replace(
            &mut rest[i as usize],
            Variant {
                what: String::new(),
                xml: String::new(),
                also_names: None,
            },
        ));
        i += step;
    }
    out
}

fn pos(doc: &roxmltree::Document, at: usize) -> u32 {
    doc.text_pos_at(at).row
}

thread_local! {
    /// Set while this thread loads a variant: its panics are recorded instead of printed.
    static SWEEPING: Cell<bool> = const { Cell::new(false) };
}
/// Set while a render runs (on worker threads too).
static RENDERING: AtomicBool = AtomicBool::new(false);
static PANICS: Mutex<Vec<String>> = Mutex::new(Vec::new());

fn install_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let sweeping = SWEEPING.with(|s| s.get());
            if sweeping || RENDERING.load(Ordering::SeqCst) {
                let loc = info
                    .location()
                    .map(|l| format!("{}:{}", l.file(), l.line()))
                    .unwrap_or_default();
                let msg = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                PANICS.lock().unwrap().push(format!("{} at {}", msg, loc));
            }
            // A render's worker threads are not marked: print what may be another test's assertion.
            if !sweeping {
                default(info);
            }
        }));
    });
}

#[derive(Default)]
struct Tally {
    loaded: usize,
    errors: usize,
    failures: Vec<String>,
}

/// Loads each variant as if it were the file `path`; records panics and errors without a location.
fn sweep(path: &Path, variants: &[Variant], tally: &mut Tally) {
    install_hook();
    let name = path.display().to_string();
    for v in variants {
        SWEEPING.with(|s| s.set(true));
        let r = catch_unwind(AssertUnwindSafe(|| {
            covtrace::scene::load_str(&v.xml, path, &[])
        }));
        SWEEPING.with(|s| s.set(false));
        let fail = |why: String| format!("{} [{}]: {}", name, v.what, why);
        match r {
            Ok(Ok(scene)) => {
                tally.loaded += 1;
                if let Some(why) = render_fails(scene) {
                    tally.failures.push(fail(why));
                }
            }
            Ok(Err(e)) => {
                tally.errors += 1;
                let msg = e.to_string();
                // The scene itself, or a file it includes.
                let lines = |f: &Path| {
                    let text = if f == path {
                        Some(v.xml.clone())
                    } else {
                        std::fs::read_to_string(f).ok()
                    };
                    text.map(|t| t.lines().count() as u32 + 1)
                };
                match &e.loc {
                    Some(l) if lines(&l.file).is_some_and(|n| (1..=n).contains(&l.line)) => {
                        if !msg.contains(&l.file.display().to_string()) {
                            tally
                                .failures
                                .push(fail(format!("message does not name the file: {}", msg)));
                        }
                    }
                    Some(l) => tally.failures.push(fail(format!(
                        "error located at {}, not a line of a scene file: {}",
                        l, msg
                    ))),
                    None => tally
                        .failures
                        .push(fail(format!("error without a file and line: {}", msg))),
                }
                if let Some(f) = v.also_names.as_ref().filter(|f| !msg.contains(f.as_str())) {
                    tally
                        .failures
                        .push(fail(format!("message does not name {}: {}", f, msg)));
                }
            }
            Err(_) => {
                let p = PANICS.lock().unwrap().pop().unwrap_or_default();
                tally.failures.push(fail(format!("PANIC {}", p)));
            }
        }
    }
}

/// Renders a central window of at most 8×8 pixels of a scene that loaded, at 1 spp: an error is
/// fine, a panic or a non-finite pixel is not.
fn render_fails(mut scene: covtrace::scene::Scene) -> Option<String> {
    let f = &scene.film;
    let size = [f.crop_size[0].min(8), f.crop_size[1].min(8)];
    let offset = [0, 1].map(|a| f.crop_offset[a] + (f.crop_size[a] - size[a]) / 2);
    scene.film.set_crop_window(offset, size).unwrap();
    let opts = covtrace::integrators::RenderOptions {
        spp: Some(1),
        time_budget: None,
        threads: 1,
        seed: 0,
    };
    RENDERING.store(true, Ordering::SeqCst);
    let r = catch_unwind(AssertUnwindSafe(|| {
        scene
            .integrator
            .render(&scene, &opts, &covtrace::integrators::NoProgress)
    }));
    RENDERING.store(false, Ordering::SeqCst);
    match r {
        Ok(Ok(res)) => {
            let bad = res.image.data.iter().filter(|v| !v.is_finite()).count();
            (bad > 0).then(|| format!("renders {} non-finite values", bad))
        }
        Ok(Err(_)) => None,
        Err(_) => Some(format!(
            "PANIC while rendering: {}",
            PANICS.lock().unwrap().pop().unwrap_or_default()
        )),
    }
}

fn report(t: &Tally, count: usize) {
    println!(
        "{} variants: {} load, {} fail with a located error, {} defects",
        count,
        t.loaded,
        t.errors,
        t.failures.len()
    );
    assert!(
        t.failures.is_empty(),
        "{} defects:\n{}",
        t.failures.len(),
        t.failures.join("\n")
    );
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "covtrace-malformed-{}-{}",
        name,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn broken_repository_scenes_fail_with_a_located_error() {
    let tmp = tmpdir("repo");
    let files = wrong_files(&tmp);
    let mut scenes: Vec<PathBuf> = Vec::new();
    for dir in ["scenes", "scenes/probe"] {
        for e in std::fs::read_dir(repo().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|e| e == "xml") {
                scenes.push(p);
            }
        }
    }
    scenes.sort();
    assert!(scenes.len() >= 14, "found {} scenes", scenes.len());
    let (mut t, mut count) = (Tally::default(), 0);
    for s in &scenes {
        let s = s.canonicalize().unwrap();
        assert!(
            sweep_scene(&s, &files, (48, 260), &mut t, &mut count),
            "the original {} loads",
            s.display()
        );
    }
    report(&t, count);
}

/// Sweeps `truncations` and at most `budget` other variants of the scene file `path`; false if the
/// original does not load.
fn sweep_scene(
    path: &Path,
    files: &[String],
    (truncations, budget): (usize, usize),
    t: &mut Tally,
    count: &mut usize,
) -> bool {
    let xml = std::fs::read_to_string(path).unwrap();
    if let Err(e) = covtrace::scene::load_str(&xml, path, &[]) {
        println!("{}: the original does not load: {}", path.display(), e);
        return false;
    }
    let v = variants(&xml, files, truncations, budget);
    *count += v.len();
    sweep(path, &v, t);
    true
}

#[test]
fn broken_shared_scenes_fail_with_a_located_error() {
    let Some(shared) = covtrace::testing::shared_dir("malformed shared scenes") else {
        return;
    };
    let tmp = tmpdir("shared");
    let files = wrong_files(&tmp);
    // A fixed sample of Mitsuba's test scenes that load (of several plugin kinds).
    let sample = [
        "scenes/mitsuba-data/scenes/cbox/cbox.xml",
        "scenes/mitsuba-data/tests/scenes/bsdf_spheres/test_envmap_path.xml",
        "scenes/mitsuba-data/tests/scenes/projector/test_projector_textured_direct.xml",
        "scenes/mitsuba-data/tests/scenes/instancing/test_instancing_path.xml",
        "scenes/mitsuba-data/tests/scenes/texture_interp/test_texture_interp_direct.xml",
    ];
    let (mut t, mut count) = (Tally::default(), 0);
    for rel in sample {
        let s = shared.join(rel);
        if !s.is_file() {
            println!("SKIPPED {}: not in the shared folder", rel);
        } else if !sweep_scene(&s, &files, (24, 120), &mut t, &mut count) {
            println!("SKIPPED {}", rel);
        }
    }
    report(&t, count);
}

/// Mesh files truncated at many offsets and with single bytes flipped: each scene using one loads (and
/// renders) or fails with an error at the `filename` line that names the mesh.
#[test]
fn truncated_and_corrupt_meshes_fail_with_a_located_error() {
    let tmp = tmpdir("meshes");
    let mut meshes = vec![
        ("obj", repo().join("scenes/meshes/fig5_14_mirror.obj")),
        ("obj", repo().join("scenes/meshes/helicopter_rotor.obj")),
    ];
    if let Some(shared) = covtrace::testing::shared_dir("corrupt shared meshes") {
        let common = shared.join("scenes/mitsuba-data/common/meshes");
        meshes.extend([
            ("ply", common.join("teapot.ply")),
            ("ply", common.join("sphere.ply")),
            ("serialized", common.join("matpreview.serialized")),
        ]);
    }
    let (mut t, mut count) = (Tally::default(), 0);
    for (kind, src) in meshes {
        let Ok(bytes) = std::fs::read(&src) else {
            println!("SKIPPED {}: absent", src.display());
            continue;
        };
        let name = src.file_name().unwrap().to_string_lossy().to_string();
        let mut broken: Vec<(String, Vec<u8>)> = Vec::new();
        for k in 0..24 {
            // Offsets denser near the start, where the headers are.
            let at = (bytes.len() as f64 * (k as f64 / 24.0).powi(2)) as usize;
            broken.push((
                format!("{} truncated at byte {}", name, at),
                bytes[..at].to_vec(),
            ));
            let mut flipped = bytes.clone();
            let i = (at + 7).min(bytes.len() - 1);
            flipped[i] ^= 0xff;
            broken.push((format!("{} byte {} flipped", name, i), flipped));
        }
        let scene = tmp.join(format!("{}.xml", name));
        for (i, (what, data)) in broken.into_iter().enumerate() {
            let mesh = tmp.join(format!("{}_{}", i, name));
            std::fs::write(&mesh, data).unwrap();
            let xml = format!(
                "<scene version=\"3.0.0\">\n    <shape type=\"{}\">\n        <string name=\"filename\" value=\"{}\"/>\n    </shape>\n    <emitter type=\"constant\"/>\n</scene>\n",
                kind,
                mesh.display()
            );
            count += 1;
            sweep(
                &scene,
                &[Variant {
                    what,
                    xml,
                    also_names: Some(mesh.display().to_string()),
                }],
                &mut t,
            );
        }
    }
    report(&t, count);
}
