#!/bin/sh
# Callgrind profile of `covtrace covariance` (issue 5's measure): release binary, 1 thread, defaults, the
# benchmark films (helicopter 160x120, snooker 160x90). Usage: [SCENES=heli|snook] prof.sh BIN OUTDIR [extra covariance
# flags...]. Writes OUTDIR/{heli,snook}.cg (callgrind), .exr and .log; then run keys.py on the .cg files.
set -e
bin=$1; out=$2; shift 2
mkdir -p "$out"
root=$(cd "$(dirname "$0")/../.." && pwd)
[ "${SCENES:-heli}" = snook ] || valgrind --tool=callgrind --callgrind-out-file="$out/heli.cg" "$bin" covariance "$root/scenes/fig5_11_helicopter.xml" \
    -o "$out/heli.exr" -D width=160 -D height=120 --threads 1 --quiet "$@" >"$out/heli.log" 2>&1
[ "${SCENES:-snook}" = heli ] || valgrind --tool=callgrind --callgrind-out-file="$out/snook.cg" "$bin" covariance "$root/scenes/fig5_9_snooker.xml" \
    -o "$out/snook.exr" -D width=160 -D height=90 --threads 1 --quiet "$@" >"$out/snook.log" 2>&1
