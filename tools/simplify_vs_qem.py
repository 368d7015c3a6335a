"""Our simplifier against open3d's quadric decimation from the same decoding, on the val meshes under 300 faces.

    python tools/simplify_vs_qem.py --data ../shared/data --out OUT [--nexus target/release/nexus]

For each such mesh, `nexus generate --faces 300` gives the 300-face decoding that `nexus generate --faces N` simplifies
to the true count N (the pipeline's path under 300 faces, same seed); open3d's `simplify_quadric_decimation` takes
that decoding to N as well. Both are scored by `nexus eval` against the original. Prints one JSON row per mesh
(CD, HD, faces, boundary edges) and the means.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import numpy as np
import open3d as o3d

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="dataset folder (manifest.jsonl, meshes/)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--nexus", default=str(REPO / "target" / "release" / "nexus"))
    ap.add_argument("--below", type=int, default=300, help="meshes with fewer true faces than this")
    args = ap.parse_args(argv)
    data, out = Path(args.data), Path(args.out)
    rows = [json.loads(line) for line in open(data / "manifest.jsonl")]
    rows = [r for r in rows if r["split"] == "val" and r["faces"] < args.below]

    def nexus(*a):
        return subprocess.run([args.nexus, *map(str, a)], capture_output=True, text=True, check=True).stdout

    results = []
    for r in rows:
        src, name = data / "meshes" / r["file"], Path(r["file"]).stem
        dense, ours, qem = (out / kind / f"{name}.obj" for kind in ("decoded300", "ours", "open3d"))
        for p in (dense, ours, qem):
            p.parent.mkdir(parents=True, exist_ok=True)
        nexus("generate", src, "-o", dense, "--faces", 300)
        nexus("generate", src, "-o", ours, "--faces", r["faces"])
        o3d.io.write_triangle_mesh(str(qem), o3d.io.read_triangle_mesh(str(dense)).simplify_quadric_decimation(
            r["faces"]))
        row = {"mesh": name, "true_faces": r["faces"]}
        for kind, path in (("ours", ours), ("open3d", qem)):
            e, info = json.loads(nexus("eval", path, src, "--json")), json.loads(nexus("info", path))
            row[kind] = {"cd": e["cd"], "hd": e["hd"], "faces": info["faces"], "boundary_edges": info["boundary_edges"]}
        print(json.dumps(row), flush=True)
        results.append(row)
    print(json.dumps({kind: {k: float(np.mean([r[kind][k] for r in results])) for k in ("cd", "hd", "boundary_edges")}
                      for kind in ("ours", "open3d")} | {"meshes": len(results)}))


if __name__ == "__main__":
    main()
