#!/usr/bin/env bash
# Creates the Python environment for bench/mitsuba/compare.py in .venv (git-ignored) and installs
# Mitsuba 3 and numpy into it. Mitsuba's llvm_ad_rgb variant needs LLVM's shared library
# (Debian: libllvm19); pass --apt to install it with apt-get (as root).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--apt" ]]; then
    apt-get update -qq
    apt-get install -y -qq libllvm19
fi
python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -r bench/mitsuba/requirements.txt
.venv/bin/python -c "import mitsuba, numpy; print('mitsuba', mitsuba.__version__, 'numpy', numpy.__version__)"
