#!/bin/bash
# Interleaved rounds (docs/benchmarks-log.md, 2026-12-21): the pdesync binaries in $BINS and the C
# peer (CPEER_LIB from c_peer/build.sh, peers venv at /work/peervenv), order reversed every round.
# BINS="old/pdesync new/pdesync" ROUNDS=6 bash rounds_c-2026-12-21.sh
ROUNDS=${ROUNDS:-4}; B=4096; T=2
read -a bins <<< "$BINS"
cpeer() { # $1 = f32|f64
  local keep="c_$1_metrics"; local skip=$(echo numba_f32 numba_f64 numba_f32_metrics numba_f64_metrics c_f32_metrics c_f64_metrics | tr ' ' '\n' | grep -v "^$keep$" | paste -sd,)
  (cd /work/shared/peers && CPEER_LIB=/work/cpeer/libcpeer.so OMP_NUM_THREADS=$T /work/peervenv/bin/python bench.py --only numba --B $B --steps 200 --M 100 --reps 3 --c --skip $skip 2>/dev/null | python3 -c "import json,sys; print('%.3f' % (json.load(sys.stdin)['$keep']/1e9))")
}
for r in $(seq 1 $ROUNDS); do
  for p in f32 f64; do
    slots=("${bins[@]}" C)
    if [ $((r % 2)) = 0 ]; then rev=(); for ((i=${#slots[@]}-1;i>=0;i--)); do rev+=("${slots[i]}"); done; slots=("${rev[@]}"); fi
    for b in "${slots[@]}"; do
      if [ "$b" = C ]; then v=$(cpeer $p); name=C; else
      v=$($b bench --backend cpu --precision $p --batch $B --t-end 0.2 --repeat 3 --A 2 --A0 3 --A1 3 --threads $T --json 2>/dev/null | python3 -c "import json,sys; print('%.3f' % (json.load(sys.stdin)['node_updates_per_s']/1e9))"); name=$(basename $b); fi
      echo "round $r $p $name $v load $(cut -d' ' -f1 /proc/loadavg)"
    done
  done
done
