#!/usr/bin/env bash
# Bounded GPU run of the "small" config (augmented, with wedge negatives): autoencoder, then denoiser, then export.
# Usage: training/scripts/train_gpu.sh SHARDS [OUT_BUNDLE] [MAX_MINUTES]
# Every stage runs under `timeout`, so the whole script stops within about MAX_MINUTES
# (default 30: 18 for the autoencoder, 9 for the denoiser, 3 for export). A stage
# stopped by the timeout keeps its last checkpoint (every 1000 steps); rerun with the
# same OUT to resume. With several GPUs the stages run under torchrun (DDP, nccl).
set -euo pipefail
SHARDS=${1:?usage: train_gpu.sh SHARDS [OUT_BUNDLE] [MAX_MINUTES]}
BUNDLE=${2:-../models/topology-small}
MINUTES=${3:-30}
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
GPUS=$($PY -c "import torch; print(torch.cuda.device_count())")
if [ "$GPUS" -lt 1 ]; then echo "no CUDA device visible" >&2; exit 1; fi
if [ "$GPUS" -gt 1 ]; then LAUNCH=(.venv/bin/torchrun --standalone --nproc_per_node "$GPUS" -m nexus_training.latent.train)
else LAUNCH=($PY -m nexus_training.latent.train); fi
AE_S=$((MINUTES * 60 * 6 / 10)); DN_S=$((MINUTES * 60 * 3 / 10)); EX_S=$((MINUTES * 60 / 10))
timeout --signal=INT "$AE_S" "${LAUNCH[@]}" --stage autoencoder --config small --data "$SHARDS" \
    --out runs/ae-small --resume || echo "autoencoder stage stopped (status $?); using its last checkpoint"
timeout --signal=INT "$DN_S" "${LAUNCH[@]}" --stage denoiser --config small --data "$SHARDS" \
    --out runs/dn-small --autoencoder runs/ae-small/ckpt.pt --resume || echo "denoiser stage stopped (status $?)"
timeout "$EX_S" $PY -m nexus_training.latent.export --autoencoder runs/ae-small/ckpt.pt --denoiser runs/dn-small/ckpt.pt \
    --data "$SHARDS" --out "$BUNDLE"
