#!/usr/bin/env bash
# The GPU check, run on a lent device machine from the repository root with .device/ carried
# (see prepare.sh): the adapter, the GPU test suite against the CPU backend (both kernel
# variants), `pdesync bench` of both variants beside the CPU backend on the same machine, and
# the GPU peer: the JAX peer (jit + vmap, f32) on the same card at SMALL, BATCH and MID
# instances, with the ratio pdesync / JAX per size. Everything lands in $OUT: gpu.txt,
# adapters.json, gpu-tests.log, bench-*.json, jax-*.json, ratios.txt, check.log. The JAX part
# is skipped with a notice where $PYTHON has no JAX, or JAX no CUDA plugin (JAX_ON_CPU=1
# times it on the CPU anyway: a rehearsal, not a GPU peer). Sizes can be lowered for a trial on
# a software adapter:
# SMALL=256 BATCH=512 MID=1024 BIG=2048 T_END=0.02 OUT=/tmp/out bash scripts/device/check.sh
set -uo pipefail
OUT=${OUT:?set OUT}
BATCH=${BATCH:-65536}
BIG=${BIG:-1048576}
SMALL=${SMALL:-16384}
MID=${MID:-262144}
T_END=${T_END:-0.2}
PYTHON=${PYTHON:-python3}
TESTS_TIMEOUT=${TESTS_TIMEOUT:-240}
# the peers' scenario (peers/bench.py: paper_scenario(A=2, A0=3, A1=3), M = 100, dt = 1e-3)
PEER_ARGS="--A 2 --A0 3 --A1 3 --grid 100 --dt 0.001"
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
PDESYNC_REQUIRE_GPU=1 timeout "$TESTS_TIMEOUT" .device/gpu-tests --test-threads 1 --nocapture > "$OUT/gpu-tests.log" 2>&1
echo "gpu tests: $? ($(grep -c ' ok$' "$OUT/gpu-tests.log") ok)"
grep -E 'gpu vs cpu|test result' "$OUT/gpu-tests.log"
bench() {
  local name=$1; shift
  timeout 100 "$B" bench "$@" $PEER_ARGS --t-end "${T:-$T_END}" --json > "$OUT/bench-$name.json"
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

# The GPU peer on the same card: jax_peer (jit + vmap) through peers/bench.py --only jax, f32,
# at the sizes pdesync's two kernels ran above; its timer runs the step without the per-step
# metrics, so its figure is an upper bound on what JAX would do with them. Kept within the
# check's 8 minutes: skipped once 6 have gone.
jax_peer() {
  local backend
  if [ ! -f .device/peers/bench.py ]; then
    echo "jax peer: skipped (.device/peers/ missing: run prepare.sh beside ../shared/peers)"
    return
  fi
  backend=$(timeout 120 "$PYTHON" -c "import jax; print(jax.default_backend())" 2>/dev/null)
  if [ -z "$backend" ]; then
    echo "jax peer: skipped ($PYTHON has no JAX; PYTHON=... names another interpreter)"
    return
  fi
  if [ "$backend" != gpu ] && [ "${JAX_ON_CPU:-0}" != 1 ]; then
    echo "jax peer: skipped (JAX runs on $backend here: no CUDA plugin)"
    return
  fi
  local steps
  steps=$(python3 -c "print(round($T_END / 1e-3))")
  echo "jax peer on $backend, $steps steps, f32:" | tee "$OUT/ratios.txt"
  for n in "$SMALL" "$BATCH" "$MID"; do
    if [ "$SECONDS" -gt 360 ]; then
      echo "  B = $n: skipped (6 minutes gone)" | tee -a "$OUT/ratios.txt"
      continue
    fi
    timeout 150 "$PYTHON" .device/peers/bench.py --only jax --skip jax_f64 --B "$n" \
      --steps "$steps" --M 100 --reps 2 --meta > "$OUT/jax-$n.json"
    echo "  B = $n: jax exit $?"
    python3 - "$OUT" "$n" <<'PY' | tee -a "$OUT/ratios.txt"
import json, sys
out, n = sys.argv[1], sys.argv[2]
def rate(path, key):
    try:
        return json.load(open(path)).get(key)
    except (OSError, ValueError):
        return None
jax = rate(f"{out}/jax-{n}.json", "jax_f32")
line = [f"  B = {n}: jax {jax:.3g}" if jax else f"  B = {n}: jax none"]
for k in ("onchip", "global"):
    p = rate(f"{out}/bench-{k}-{n}.json", "node_updates_per_s")
    if p and jax:
        line.append(f"pdesync {k} {p:.3g} ({p / jax:.2f}x jax)")
    elif p:
        line.append(f"pdesync {k} {p:.3g}")
print(", ".join(line) + " node-updates/s")
PY
  done
}
jax_peer
echo "check done in $SECONDS s"
