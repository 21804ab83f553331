#!/usr/bin/env bash
# Runs the whole test suite on a fresh machine: builds everything and runs every test.
# Tests that need ../shared/scenes (or $COVTRACE_SHARED) skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo (Rust >= 1.80) is required: https://rustup.rs" >&2; exit 1; }
cargo test --workspace --locked "$@"
