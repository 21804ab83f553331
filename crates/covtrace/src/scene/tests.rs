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
