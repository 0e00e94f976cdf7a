#!/bin/bash
# Two binaries interleaved (issue 32 item 2; docs/benchmarks-log.md, 2026-12-22, "the lane
# check's loops vectorised"): uniform and --random-phases, f32 and f64, the binaries' order
# alternating every round. 10^9 node-updates/s per run.
# ROUNDS=6 bash check-vectorised-2026-12-22.sh BIN_A BIN_B
ROUNDS=${ROUNDS:-6}; A=$1; B=$2
for r in $(seq 1 $ROUNDS); do
  if (( r % 2 )); then bins=("$A" "$B"); else bins=("$B" "$A"); fi
  for p in f32 f64; do
    for kind in uniform --random-phases; do
      flag=$kind; [ $kind = uniform ] && flag=""
      for b in "${bins[@]}"; do
        v=$($b bench --backend cpu --precision $p --batch 4096 --t-end 0.2 --repeat 2 --A 2 --A0 3 --A1 3 --threads 2 $flag --json 2>/dev/null | python3 -c "import json,sys; print('%.3f' % (json.load(sys.stdin)['node_updates_per_s']/1e9))")
        echo "$r|$p|$kind|$(basename $b)|$v"
      done
    done
  done
done
