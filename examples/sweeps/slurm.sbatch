#!/bin/bash
# A sharded sweep on Slurm: a job array of shards, then the merge once all of them succeeded.
#
#   bash examples/sweeps/slurm.sbatch      # submits the array, then the merge (afterok)
#   ARRAY=0-3 bash examples/sweeps/slurm.sbatch   # 4 shards instead of 8
#
# SPEC, OUT and BIN (environment) choose the spec, the run directory and the binary.
# tests/slurm.rs runs this file unchanged on a real single-node Slurm (tests/slurm/cluster.sh).
#
# Every shard writes its chunks into the same run directory (a shared filesystem), picks its
# shard from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT; after a failure, RESUME=1 bash ...
# resubmits and every shard continues where it stopped.
#SBATCH --job-name=pdesync-shards
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --output=pdesync-shard-%a.log
set -euo pipefail
SPEC=${SPEC:-examples/sweeps/noise_study.toml}
OUT=${OUT:-out/noise_study}
BIN=${BIN:-target/release/pdesync}

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  # submitted without an array (e.g. `bash slurm.sbatch`): submit the array and the merge
  array=$(sbatch --parsable --export=ALL ${ARRAY:+--array="$ARRAY"} "$0")
  array=${array%%;*}
  merge=$(sbatch --parsable --dependency=afterok:"$array" --job-name=pdesync-merge \
    --output=pdesync-merge.log --wrap="$BIN merge $OUT")
  echo "array ${array}"
  echo "merge ${merge%%;*}"
  exit 0
fi
# inside the array: one shard (from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT)
"$BIN" sweep "$SPEC" --out "$OUT" --quiet ${RESUME:+--resume}
