#!/bin/bash
# Record the numerical outputs of one pdesync binary, for "same bits" checks of refactors
# (issue 31): runs with waves, noise, tabulated f, f32 and f64, traces with bounds, both GPU
# kernels on whatever adapter wgpu finds (llvmpipe in CI), sweeps, exact gains and certificates.
# Timings, dates and the adapter live in manifest.json / the sweep's run files, which are not
# kept; everything kept must be byte-identical between two binaries that compute the same thing.
#
#   scripts/same_bits.sh BIN OUTDIR        # then: diff -r OUTDIR_A OUTDIR_B
set -u
BIN=$(realpath "$1"); OUT=$2
rm -rf "$OUT"; mkdir -p "$OUT"; work=$(mktemp -d)
cd "$(dirname "$0")/.."
n=0
keep() { # keep NAME DIR FILES...: copy the listed files of DIR as NAME.FILE
  local name=$1 dir=$2; shift 2
  for f in "$@"; do
    if [ -f "$dir/$f" ]; then cp "$dir/$f" "$OUT/$name.$f"; n=$((n + 1)); else echo "missing $name/$f"; fi
  done
}
run() { # run NAME ARGS...: `pdesync run` into a fresh directory, keep trace and summary
  local name=$1; shift
  "$BIN" run "$@" --out "$work/$name" -q --no-plot --force >/dev/null 2>"$work/$name.err" \
    || { echo "FAIL run $name: $(tail -1 "$work/$name.err")"; return; }
  keep "$name" "$work/$name" trace.csv summary.json
}
common=(--t-end 1 --sample-every 0.01)
for p in f32 f64; do
  run paper-$p "${common[@]}" --precision $p --backend cpu
  run waves-$p "${common[@]}" --A 2 --A0 3 --A1 3 --precision $p --backend cpu
  run noise-$p "${common[@]}" --A 1 --noise-d0 0.5 --noise-d1 0.5 --noise-f 0.3 --noise-hold 0.01 --seed 7 --precision $p --backend cpu
  run tabulated-$p "${common[@]}" --grid 40 --inputs examples/sweeps/recorded_inputs.csv --precision $p --backend cpu
  run nosource-$p "${common[@]}" --grid 37 --A 0 --agents 7 --precision $p --backend cpu
done
for k in global onchip; do
  run gpu-$k "${common[@]}" --A 2 --A0 3 --A1 3 --precision f32 --backend gpu --gpu-kernel $k
  run gpu-$k-noise "${common[@]}" --A 1 --noise-d0 0.5 --noise-f 0.3 --seed 3 --precision f32 --backend gpu --gpu-kernel $k
done
sweep() { # sweep NAME SPEC SETS...: keep the instance table
  local name=$1 spec=$2; shift 2
  "$BIN" sweep "examples/sweeps/$spec.toml" "$@" --out "$work/$name" -q --no-plot >/dev/null 2>"$work/$name.err" \
    || { echo "FAIL sweep $name: $(tail -1 "$work/$name.err")"; return; }
  keep "$name" "$work/$name" instances.csv
}
for p in f32 f64; do
  sweep structure-$p structure_study --set t_end=1 --set precision=\"$p\" --set backend=\"cpu\"
  sweep recorded-$p recorded_inputs --set precision=\"$p\" --set backend=\"cpu\"
done
sweep gain-curve gain_curve --set instances=64
sweep noise-study noise_study --set instances=64 --set t_end=1
sweep structure-gpu structure_study --set t_end=1 --set instances=128 --set precision=\"f32\" --set backend=\"gpu\"
gains() { # gains NAME ARGS...: keep the JSON report (its timing fields removed)
  local name=$1; shift
  "$BIN" gains "$@" --json >"$work/$name.json" 2>"$work/$name.err" \
    || { echo "FAIL gains $name: $(tail -1 "$work/$name.err")"; return; }
  grep -v -E '"(seconds|elapsed|wall|time)[a-z_]*"' "$work/$name.json" >"$OUT/$name.gains.json"; n=$((n + 1))
}
gains gains-paper --grid 40
gains gains-certified --grid 30 --certify --backend cpu
gains gains-certified-gpu --grid 30 --certify --backend gpu --precision f32
"$BIN" constants --gains 0.1,0.3,0.5,0.7,0.9 --json >"$OUT/constants.json" && n=$((n + 1))
rm -rf "$work"
echo "$n outputs in $OUT"
