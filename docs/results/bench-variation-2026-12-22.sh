#!/bin/bash
# Lanes that differ against uniform lanes (issue 32 item 2; docs/benchmarks-log.md, 2026-12-22):
# uniform, --random-phases and --random-amplitudes in turn, order rotated every round.
# BIN=target/release/pdesync ROUNDS=4 bash bench-variation-2026-12-22.sh
BIN=${BIN:-target/release/pdesync}; ROUNDS=${ROUNDS:-4}
kinds=(uniform --random-phases --random-amplitudes)
for r in $(seq 1 $ROUNDS); do
  for p in f32 f64; do
    for k in 0 1 2; do
      kind=${kinds[$(( (k + r) % 3 ))]}; flag=$kind; [ $kind = uniform ] && flag=""
      v=$($BIN bench --backend cpu --precision $p --batch 4096 --t-end 0.2 --repeat 2 --A 2 --A0 3 --A1 3 --threads 2 $flag --json 2>/dev/null | python3 -c "import json,sys; print('%.3f' % (json.load(sys.stdin)['node_updates_per_s']/1e9))")
      echo "$r|$p|$kind|$v"
    done
  done
done
