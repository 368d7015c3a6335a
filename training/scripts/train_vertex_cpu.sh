#!/usr/bin/env bash
# The CPU-sized vertex stage: teacher, then the reflow student initialized from it (one torch thread).
#   scripts/train_vertex_cpu.sh SHARDS [OUT=/work/runs] [TEACHER_STEPS=1500] [STUDENT_STEPS=0]
#       [TEACHER_MINUTES=60] [STUDENT_MINUTES=12]
# Each stage stops at its step count or its training-time limit, whichever comes first, with a
# checkpoint; both resume from OUT/vertex-{teacher,student}/ckpt.pt when rerun. STUDENT_STEPS=0
# (the default: the shipped bundle has no student) skips the student.
set -euo pipefail
SHARDS=${1:?usage: train_vertex_cpu.sh SHARDS [OUT] [TEACHER_STEPS] [STUDENT_STEPS]}
OUT=${2:-/work/runs}
TEACHER_STEPS=${3:-1500}
STUDENT_STEPS=${4:-0}
TEACHER_MINUTES=${5:-60}
STUDENT_MINUTES=${6:-12}
PY=${PYTHON:-python}
cd "$(dirname "$0")/.."
$PY -m nexus_training.vertex.train --stage teacher --config tiny --data "$SHARDS" --out "$OUT/vertex-teacher" \
    --steps "$TEACHER_STEPS" --resume --set train.max_minutes="$TEACHER_MINUTES"
[ "$STUDENT_STEPS" -gt 0 ] || exit 0
$PY -m nexus_training.vertex.train --stage student --config tiny --data "$SHARDS" --out "$OUT/vertex-student" \
    --teacher "$OUT/vertex-teacher/ckpt.pt" --steps "$STUDENT_STEPS" --resume \
    --set train.lr=3e-4 --set train.warmup=20 --set train.val_every=60 --set train.ckpt_every=30 \
    --set train.max_minutes="$STUDENT_MINUTES"
