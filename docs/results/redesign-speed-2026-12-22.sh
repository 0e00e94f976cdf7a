#!/bin/bash
# interleaved old/new, order alternating: CPU f32, CPU f64 (B=4096, check on), GPU llvmpipe f32 (B=1024)
OLD=/work/pdesync_r31base; NEW=/work/pdesync_r31new
rate() { "$1" bench "${@:2}" --json --repeat 1 2>/dev/null | python3 -c "import json,sys; print('%.4g' % json.load(sys.stdin)['node_updates_per_s'])"; }
for r in 3 4 5 6; do
  if [ $((r % 2)) = 1 ]; then order="OLD NEW"; else order="NEW OLD"; fi
  for cfg in "--backend cpu --precision f32" "--backend cpu --precision f64" "--backend gpu --precision f32 --batch 512 --gpu-kernel global" "--backend gpu --precision f32 --batch 128 --gpu-kernel onchip"; do
    for w in $order; do b=${!w}; echo "round $r | $cfg | $w | $(rate $b $cfg)"; done
  done
done
