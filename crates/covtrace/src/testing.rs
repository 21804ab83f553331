//! Helpers for tests and benchmarks that read the shared scene data.
use std::path::PathBuf;

/// The shared data folder: `$COVTRACE_SHARED`, else `../shared` beside the repository.
/// None (and a message on stderr naming `why`) when it is absent, so tests can skip.
pub fn shared_dir(why: &str) -> Option<PathBuf> {
    let dir = match std::env::var_os("COVTRACE_SHARED") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    };
    if dir.join("scenes").is_dir() {
        Some(dir)
    } else {
        eprintln!("SKIPPED ({}): shared data folder {} not found; set COVTRACE_SHARED", why, dir.display());
        None
    }
}
