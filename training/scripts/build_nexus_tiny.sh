#!/usr/bin/env bash
# Evaluates the vertex teacher and student on val and assembles the generation bundle models/nexus-tiny
# (the topology models of models/topology-tiny + the shipped vertex checkpoint, its eval in the manifest).
#   scripts/build_nexus_tiny.sh SHARDS [RUNS=/work/runs] [MESHES=48] [SHIPPED=RUNS/vertex-student/ckpt.pt]
set -euo pipefail
SHARDS=${1:?usage: build_nexus_tiny.sh SHARDS [RUNS] [MESHES] [SHIPPED]}
RUNS=${2:-/work/runs}
MESHES=${3:-48}
SHIPPED=${4:-$RUNS/vertex-student/ckpt.pt}
PY=${PYTHON:-python}
cd "$(dirname "$0")/.."
EVAL="$RUNS/vertex-eval.json"
if [ "$SHIPPED" = "$RUNS/vertex-student/ckpt.pt" ]; then
  $PY -m nexus_training.vertex_eval --data "$SHARDS" --meshes "$MESHES" --budgets 0.25,0.5,1,2,4 --out "$EVAL" \
      --checkpoint "$RUNS/vertex-teacher/ckpt.pt" --steps 1,2,4,8 --checkpoint "$SHIPPED" --steps 2,1,4
else
  $PY -m nexus_training.vertex_eval --data "$SHARDS" --meshes "$MESHES" --budgets 0.25,0.5,1,2,4 --out "$EVAL" \
      --checkpoint "$SHIPPED" --steps 8,1,2,4
fi
$PY -m nexus_training.vertex_export --checkpoint "$SHIPPED" --data "$SHARDS" --topology ../models/topology-tiny \
    --out ../models/nexus-tiny --eval "$EVAL" ${NOTE:+--note "$NOTE"}
