"""The vertex stage in Rust (`nexus vertices`, tract) on the meshes `nexus_training.vertex.eval` uses.

    python scripts/vertex_eval_rust.py --shards SHARDS --data ../../shared/data --meshes 32 \
        [--nexus ../target/release/nexus] [--bundle ../models/nexus-tiny] [--seed-offset 0]

The first N val rows of SHARDS/manifest.jsonl (the order of `MeshDataset(SHARDS, "val")`), each with its
own quantized face count as the budget and its index as the seed, as in the PyTorch evaluation. The CLI
samples its own point cloud from the mesh, so the figures agree in distribution, not mesh by mesh.
Prints one JSON summary: mean vertex CD, mean and median count ratio, mean share within one cell,
mean seconds per mesh and per level (the tract times of the vertex stage).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shards", required=True)
    ap.add_argument("--data", required=True, help="the folder the manifest's `source` paths are relative to")
    ap.add_argument("--meshes", type=int, default=32)
    ap.add_argument("--nexus", default=str(Path(__file__).resolve().parents[2] / "target" / "release" / "nexus"))
    ap.add_argument("--bundle", help="bundle folder (default: the CLI's, models/nexus-tiny)")
    ap.add_argument("--seed-offset", type=int, default=0, help="added to each mesh's index to make its seed")
    ap.add_argument("--selection", help="threshold or budget (default: the bundle's)")
    a = ap.parse_args(argv)
    rows = [json.loads(line) for line in (Path(a.shards) / "manifest.jsonl").read_text().splitlines() if line]
    val = sorted((r for r in rows if r["split"] == "val"), key=lambda r: (r["shard"], r["index"]))[:a.meshes]
    results = []
    for i, r in enumerate(val):
        cmd = [a.nexus, "vertices", str(Path(a.data) / r["source"]), "--json", "--faces", str(r["faces"]),
               "--seed", str(i + a.seed_offset)] + (["--bundle", a.bundle] if a.bundle else []) \
            + (["--selection", a.selection] if a.selection else [])
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            raise SystemExit(f"{r['id']}: {out.stderr.strip()}")
        results.append(json.loads(out.stdout))
    ratios = [x["vertex_ratio"] for x in results]
    print(json.dumps({
        "meshes": len(results),
        "selection": results[0]["selection"] if results else None,
        "vertex_cd": statistics.fmean(x["vertex_cd"] for x in results),
        "count_ratio": statistics.fmean(ratios),
        "count_ratio_median": statistics.median(ratios),
        "within_one_cell": statistics.fmean(x["within_one_cell"] for x in results),
        "seconds_per_mesh": statistics.fmean(x["total_s"] for x in results),
        "level_s": [round(statistics.fmean(lv), 4) for lv in zip(*(x["level_s"] for x in results))],
    }, indent=1))


if __name__ == "__main__":
    main()
