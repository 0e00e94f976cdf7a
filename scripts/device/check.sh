#!/usr/bin/env bash
# The GPU check, run on a lent device machine from the repository root with .device/ carried
# (see prepare.sh): the adapter, the GPU test suite against the CPU backend (both kernel
# variants), and `pdesync bench` of both variants beside the CPU backend on the same machine. Everything lands in $OUT:
# gpu.txt, adapters.json, gpu-tests.log, bench-*.json, check.log. Sizes can be lowered for a
# trial on a software adapter:
# SMALL=256 BATCH=512 MID=1024 BIG=2048 T_END=0.02 OUT=/tmp/out bash scripts/device/check.sh
set -uo pipefail
OUT=${OUT:?set OUT}
BATCH=${BATCH:-65536}
BIG=${BIG:-1048576}
SMALL=${SMALL:-16384}
MID=${MID:-262144}
T_END=${T_END:-0.2}
exec > >(tee "$OUT/check.log") 2>&1
echo "commit $(cat .device/commit 2>/dev/null)"
if ! ldconfig -p | grep -q libvulkan.so.1; then
  for f in .device/deb/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f "$icd" ] && export VK_DRIVER_FILES=$icd
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
B=.device/pdesync
(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>&1 || true) > "$OUT/gpu.txt"
cat "$OUT/gpu.txt"
timeout 60 "$B" adapters --json > "$OUT/adapters.json"; echo "adapters: $?"
PDESYNC_REQUIRE_GPU=1 timeout 240 .device/gpu-tests --test-threads 1 --nocapture > "$OUT/gpu-tests.log" 2>&1
echo "gpu tests: $? ($(grep -c ' ok$' "$OUT/gpu-tests.log") ok)"
grep -E 'gpu vs cpu|test result' "$OUT/gpu-tests.log"
bench() {
  local name=$1; shift
  timeout 100 "$B" bench "$@" --t-end "${T:-$T_END}" --json > "$OUT/bench-$name.json"
  echo "bench $name: $? $(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print('%s: %.3g node-updates/s end to end, %.3g kernel only (two horizons), host %.3g s, compile %.3g s, %.3g B/node-update, %s steps/dispatch, %s instances/workgroup, wall %.2f s' % (d.get('gpu_kernel', 'cpu'), d['node_updates_per_s'], d.get('kernel_node_updates_per_s', float('nan')), d.get('host_s', float('nan')), d.get('compile_s', float('nan')), d.get('bytes_per_node_update', float('nan')), d.get('steps_per_dispatch'), d.get('instances_per_workgroup'), d['wall_s']))" "$OUT/bench-$name.json" 2>/dev/null)"
}
# both kernel variants at four batch sizes (each bench runs the horizons T and 2T for the
# kernel-only rate); the two largest once each, the largest over a quarter of the horizon, to
# stay in the time box
for K in onchip global; do
  bench "$K-$SMALL" --backend gpu --gpu-kernel $K --batch "$SMALL" --repeat 2
  bench "$K-$BATCH" --backend gpu --gpu-kernel $K --batch "$BATCH" --repeat 2
  bench "$K-$MID" --backend gpu --gpu-kernel $K --batch "$MID" --repeat 1
  T=$(python3 -c "print($T_END / 4)") bench "$K-$BIG" --backend gpu --gpu-kernel $K --batch "$BIG" --repeat 1
done
bench onchip-noise --backend gpu --gpu-kernel onchip --batch "$BATCH" --noise-d0 1 --noise-d1 1 --noise-f 1
bench cpu --backend cpu --batch "$BATCH"
