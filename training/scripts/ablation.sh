#!/usr/bin/env bash
# Topology autoencoder ablation at equal training steps (the direction of the
# paper's Table 6): spacetime interval against the Euclidean variant, and
# split against shared edge/face embeddings. The three runs go in parallel,
# one CPU thread each, then a table of their val metrics is printed.
#
#   training/scripts/ablation.sh SHARDS [STEPS=2000] [OUT=runs/ablation]
#
# Run from training/ with the package installed (PYTHON defaults to python).
set -euo pipefail
shards=${1:?usage: ablation.sh SHARDS [STEPS] [OUT]}
steps=${2:-2000}
out=${3:-runs/ablation}
py=${PYTHON:-python}
mkdir -p "$out"

run() {
    local name=$1
    shift
    "$py" -m nexus_training.latent.train --stage autoencoder --config tiny --data "$shards" \
        --out "$out/$name" --steps "$steps" --set "train.val_every=$steps" "$@" \
        > "$out/$name.out" 2>&1
}
run spacetime-split &
run euclidean-split --set autoencoder.interval=euclidean &
run spacetime-shared --set autoencoder.shared=true &
wait

"$py" - "$out" "$steps" <<'PY'
import json, pathlib, sys
out, steps = pathlib.Path(sys.argv[1]), sys.argv[2]
print(f"| variant ({steps} steps) | edge P | edge R | edge F1 | face P | face R | face F1 |")
print("|---|---|---|---|---|---|---|")
for name in ["spacetime-split", "euclidean-split", "spacetime-shared"]:
    rows = [json.loads(l) for l in open(out / name / "log.jsonl")]
    val = [r["val"] for r in rows if "val" in r][-1]
    keys = ["edge_precision", "edge_recall", "edge_f1", "face_precision", "face_recall", "face_f1"]
    print(f"| {name} | " + " | ".join(f"{val[k]:.3f}" for k in keys) + " |")
PY
