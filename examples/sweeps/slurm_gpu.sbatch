#!/bin/bash
# A sharded sweep on Slurm GPU nodes: one card per array task, then the merge.
#
#   bash examples/sweeps/slurm_gpu.sbatch            # submits the array, then the merge (afterok)
#   ARRAY=0-3 bash examples/sweeps/slurm_gpu.sbatch  # 4 shards
#
# Each task asks for one card (--gres=gpu:1). Vulkan does not read CUDA_VISIBLE_DEVICES, so
# pdesync's `--adapter auto` (the default) opens the card Slurm gave the task itself: by the
# UUID or PCI bus id in CUDA_VISIBLE_DEVICES / SLURM_STEP_GPUS / GPU_DEVICE_ORDINAL where they
# carry one, else by index among the node's cards in PCI bus order; with ConstrainDevices the
# task sees only its card and opens that. Tasks on one node never share a card; every
# manifest.json says which card and why ("backend": {"adapter": {"index", "pci_bus_id",
# "uuid"}, "adapter_selection"}). The shards otherwise work as in slurm.sbatch.
#SBATCH --job-name=pdesync-gpu-shards
#SBATCH --array=0-7
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=4
#SBATCH --output=pdesync-gpu-shard-%a.log
set -euo pipefail
SPEC=${SPEC:-examples/sweeps/noise_study.toml}
OUT=${OUT:-out/noise_study_gpu}
BIN=${BIN:-target/release/pdesync}

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  array=$(sbatch --parsable --export=ALL ${ARRAY:+--array="$ARRAY"} "$0")
  array=${array%%;*}
  merge=$(sbatch --parsable --dependency=afterok:"$array" --job-name=pdesync-merge \
    --output=pdesync-gpu-merge.log --wrap="$BIN merge $OUT")
  echo "array ${array}"
  echo "merge ${merge%%;*}"
  exit 0
fi
# the GPU computes in f32, a spec's default precision (noise_study.toml keeps it)
"$BIN" sweep "$SPEC" --out "$OUT" --quiet --set backend=gpu ${RESUME:+--resume}
