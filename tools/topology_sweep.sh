#!/usr/bin/env bash
# The topology stage given the true vertices, on every 4th val mesh (24 of 96, sorted by path), with one set of
# `nexus topology generate` options: mean CD, HD, face F1 and face count (each from `topology generate --json`,
# 50,000 samples). For quick comparisons of decoding options; report set figures with tools/eval_set.py.
#
#   tools/topology_sweep.sh NAME [OPTIONS...]     e.g. tools/topology_sweep.sh scale2 --evidence-scale 2
#
# Writes OUT/NAME/<mesh>.json (OUT: $SWEEP_OUT, default /tmp/topology-sweep) and prints one line.
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: tools/topology_sweep.sh NAME [OPTIONS...]}
shift
nexus=${NEXUS:-${CARGO_TARGET_DIR:-$HOME/.cache/nexus/target}/release/nexus}
data=${DATA:-../shared/data}
out=${SWEEP_OUT:-/tmp/topology-sweep}/$name
mkdir -p "$out"
find "$data/meshes/val" -type f | sort | awk 'NR % 4 == 1' | while read -r mesh; do
    base=${mesh#"$data/meshes/val/"}
    base=${base%.*}
    base=${base//\//__}
    "$nexus" topology generate "$mesh" --json "$@" > "$out/$base.json" 2>/dev/null || echo '{"failed": true}' > "$out/$base.json"
done
python3 - "$out" "$name" <<'P'
import glob, json, sys
rows = [json.load(open(f)) for f in sorted(glob.glob(sys.argv[1] + "/*.json"))]
ok = [r for r in rows if r.get("cd") is not None]
mean = lambda k: sum(r[k] for r in ok) / len(ok)
print(f"{sys.argv[2]}: {len(ok)}/{len(rows)} meshes, CD {mean('cd'):.4f}, HD {mean('hd'):.3f}, "
      f"face F1 {mean('face_f1'):.3f}, faces {mean('faces'):.0f}")
P
