#!/usr/bin/env bash
# Builds models/nexus-tiny from scratch, the recipe of training/README.md ("Reproduce the shipped bundle"):
# shards, the topology autoencoder and denoiser, the vertex teacher, the bundle, then the topology predictor.
# Every run uses one torch thread; on 2 cores, about 9 hours of training (the times in the README).
#   scripts/reproduce_nexus_tiny.sh DATA RUNS
# DATA: the meshes and their manifest.jsonl (docs/dataset.md); RUNS: a folder for the shards and the runs.
# Rerunning resumes: a finished run stops at once, an interrupted one goes on from its checkpoint.
set -euo pipefail
DATA=${1:?usage: reproduce_nexus_tiny.sh DATA RUNS}
RUNS=${2:?usage: reproduce_nexus_tiny.sh DATA RUNS}
PY=${PYTHON:-python}
DATA=$(cd "$DATA" && pwd)
mkdir -p "$RUNS" && RUNS=$(cd "$RUNS" && pwd)
cd "$(dirname "$0")/.."
SHARDS=$RUNS/shards
[ -f "$SHARDS/dataset.json" ] || (cd .. && cargo run --release -p nexus-cli -- prepare "$DATA" -o "$SHARDS")

$PY -m nexus_training.latent.train --stage autoencoder --data "$SHARDS" --out "$RUNS/ae-tiny" --resume --steps 8000 \
    --set train.val_every=1000
$PY -m nexus_training.latent.train --stage denoiser --data "$SHARDS" --out "$RUNS/dn-tiny" \
    --autoencoder "$RUNS/ae-tiny/ckpt.pt" --resume --steps 7500
for STEPS in 17500 25000 35000; do
    $PY -m nexus_training.latent.train --stage denoiser --data "$SHARDS" --out "$RUNS/dn-tiny" \
        --autoencoder "$RUNS/ae-tiny/ckpt.pt" --resume --steps $STEPS --set train.decoder_weight=0.5
done
$PY -m nexus_training.latent.export --autoencoder "$RUNS/ae-tiny/ckpt.pt" --denoiser "$RUNS/dn-tiny/ckpt.pt" \
    --data "$SHARDS" --out "$RUNS/topology-tiny" --steps 2
scripts/train_vertex_cpu.sh "$SHARDS" "$RUNS"
scripts/build_nexus_tiny.sh "$SHARDS" "$RUNS"

P=(--set train.threads=1 --set train.val_meshes=32 --set train.val_every=400 --set train.warmup=100
   --set train.max_vertices=1500)
# one 20,000-step schedule: its first 7,333 steps on all the samples, then thinned to the users' densities
$PY -m nexus_training.predictor.train --data "$SHARDS" --out "$RUNS/pred" --resume "${P[@]}" --stop-at 7333
$PY -m nexus_training.predictor.train --data "$SHARDS" --out "$RUNS/pred" --resume "${P[@]}" \
    --set train.min_points=1024 --stop-at 9000
$PY -m nexus_training.predictor.export --checkpoint "$RUNS/pred/ckpt.pt" --data "$SHARDS" --bundle ../models/nexus-tiny \
    --recipe training/scripts/reproduce_nexus_tiny.sh
