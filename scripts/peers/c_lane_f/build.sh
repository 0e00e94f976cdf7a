#!/bin/sh
# Builds libclanef.so (the C peer with per-instance f) with the C peer's flags, into $OUT (default:
# this folder; git-ignored).
set -e
cd "$(dirname "$0")"
OUT=${OUT:-.}
CC=${CC:-gcc}
$CC -O3 -march=native -fopenmp -ffast-math -shared -fPIC -std=c11 -Wall -Wextra \
    $EXTRA -o "$OUT/libclanef.so" peer_lane_f.c -lm
echo "built $OUT/libclanef.so with $($CC --version | head -1)"
