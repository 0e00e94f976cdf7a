#!/bin/bash
# point-by-point interleaved: for each point of the scaling axes, base and new alternately
read -a bins <<< "$BINS"
points=("--batch 256" "--batch 1024" "--batch 16384" "--grid 50" "--grid 200" "--agents 2" "--agents 10" "--t-end 1.0")
for r in 1 2 3; do
  for p in f32 f64; do
    for pt in "${points[@]}"; do
      order=("${bins[@]}"); [ $((r % 2)) = 0 ] && order=("${bins[1]}" "${bins[0]}")
      for b in "${order[@]}"; do
        base="--batch 4096 --t-end 0.2"
        v=$($b bench --backend cpu --precision $p $base $pt --repeat 2 --A 2 --A0 3 --A1 3 --threads 2 --json 2>/dev/null | python3 -c "import json,sys; print('%.3f' % (json.load(sys.stdin)['node_updates_per_s']/1e9))")
        echo "$r|$p|$pt|$(basename $b)|$v"
      done
    done
  done
done
