//! Every scene of the shared collections either loads, or fails with an "unsupported: X"
//! error naming a plugin covtrace does not implement yet. Prints the table.
use std::path::{Path, PathBuf};

fn xml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            // Fragments are included by the scenes beside them, not scenes of their own.
            if !matches!(p.file_name().and_then(|n| n.to_str()), Some("fragments" | "include")) {
                xml_files(&p, out);
            }
        } else if p.extension().is_some_and(|e| e == "xml") {
            out.push(p);
        }
    }
}

/// A "file not found" error for a file that exists nowhere in the shared collection (Mitsuba's
/// data repository was copied without some meshes): the scene's data is missing, not covtrace.
fn missing_from_collection(msg: &str, shared: &Path) -> Option<String> {
    let start = msg.find("file '")? + 6;
    let end = start + msg[start..].find("' not found")?;
    let name = Path::new(&msg[start..end]).file_name()?.to_str()?.to_string();
    let mut stack = vec![shared.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).ok()?.filter_map(|e| e.ok()) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().and_then(|n| n.to_str()) == Some(name.as_str()) {
                return None;
            }
        }
    }
    Some(name)
}

#[test]
fn shared_scenes_load_or_report_unsupported() {
    let Some(shared) = covtrace::testing::shared_dir("shared scene collections") else { return };
    let mut files = Vec::new();
    for sub in ["scenes/mitsuba-data/tests/scenes", "scenes/mitsuba-data/scenes", "scenes/lajolla"] {
        xml_files(&shared.join(sub), &mut files);
    }
    assert!(files.len() > 40, "expected the shared collections, found {} files", files.len());
    let mut loaded = 0;
    let mut unsupported = std::collections::BTreeMap::<String, Vec<String>>::new();
    let mut failures = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&shared).unwrap().display().to_string();
        match covtrace::scene::load_file(f, &[]) {
            Ok(_) => {
                loaded += 1;
                println!("loads        {}", rel);
            }
            Err(e) => {
                let msg = e.to_string();
                if let Some(name) = missing_from_collection(&msg, &shared) {
                    println!("data missing {}  [{} is not in the shared collection]", rel, name);
                    continue;
                }
                match msg.find("unsupported: ") {
                    Some(i) => {
                        let what = msg[i + 13..].split(" (").next().unwrap_or("").to_string();
                        println!("unsupported  {}  [{}]", rel, what);
                        unsupported.entry(what).or_default().push(rel);
                    }
                    None => failures.push(format!("{}: {}", rel, msg)),
                }
            }
        }
    }
    println!("\n{} of {} scenes load; unsupported plugins:", loaded, files.len());
    for (what, scenes) in &unsupported {
        println!("  {:40} {} scene(s)", what, scenes.len());
    }
    assert!(failures.is_empty(), "scenes failing for reasons other than an unsupported plugin:\n{}", failures.join("\n"));
}
