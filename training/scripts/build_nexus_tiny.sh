#!/usr/bin/env bash
# Evaluates the vertex teacher and the reflow student on val and assembles the generation bundle
# models/nexus-tiny (the topology bundle exported by `nexus_training.latent.export` to $TOPOLOGY, default
# RUNS/topology-tiny, + the shipped vertex checkpoint, both evaluations in its manifest).
#   [TOPOLOGY=DIR] scripts/build_nexus_tiny.sh SHARDS [RUNS=/work/runs] [MESHES=32] [SHIPPED=teacher|student] [STEPS=1]
# The student is evaluated only when RUNS/vertex-student/ckpt.pt exists.
set -euo pipefail
SHARDS=${1:?usage: build_nexus_tiny.sh SHARDS [RUNS] [MESHES] [SHIPPED] [STEPS]}
RUNS=${2:-/work/runs}
MESHES=${3:-32}
SHIPPED=${4:-teacher}
STEPS=${5:-1}
TOPOLOGY=${TOPOLOGY:-$RUNS/topology-tiny}
PY=${PYTHON:-python}
cd "$(dirname "$0")/.."
BUDGETS=0.25,0.5,1,2,4
EVALS=()
if [ -f "$RUNS/vertex-student/ckpt.pt" ]; then
    $PY -m nexus_training.vertex.eval --data "$SHARDS" --meshes "$MESHES" --selection budget \
        --checkpoint "$RUNS/vertex-student/ckpt.pt" --steps 1,2,4 --out "$RUNS/vertex-eval-student.json"
    EVALS+=(--eval "$RUNS/vertex-eval-student.json")
fi
# the shipped steps first: the face-budget curve uses the first steps value; both child selections
# (the shipped one, budget, then threshold for comparison)
for SELECTION in budget threshold; do
    $PY -m nexus_training.vertex.eval --data "$SHARDS" --meshes "$MESHES" --budgets $BUDGETS --selection $SELECTION \
        --checkpoint "$RUNS/vertex-teacher/ckpt.pt" --steps "$STEPS",1,2,4,8 --out "$RUNS/vertex-eval-teacher-$SELECTION.json"
    EVALS+=(--eval "$RUNS/vertex-eval-teacher-$SELECTION.json")
done
$PY -m nexus_training.vertex.export --checkpoint "$RUNS/vertex-$SHIPPED/ckpt.pt" --steps "$STEPS" --data "$SHARDS" \
    --selection budget --topology "$TOPOLOGY" --out ../models/nexus-tiny "${EVALS[@]}" ${NOTE:+--note "$NOTE"}
