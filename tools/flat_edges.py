"""How artists split their flat quads: the share of edges between nearly coplanar faces that are locally Delaunay.

    python tools/flat_edges.py --data ../shared/data [--split train] [--limit 150] [--angle 10]

For every edge of exactly two faces whose normals are within `--angle` degrees, and whose quad is convex (its other
diagonal would split it into two faces on the same side) and has that diagonal free, it counts whether the edge is
locally Delaunay (its two opposite angles sum to at most pi), whether it is the shorter diagonal, and ties (the
diagonals within 1e-4 of each other's length). `nexus-core`'s edge flips (`core/src/surface/flip.rs`, DELAUNAY)
use the rule this measures. Prints one JSON line.
"""

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np


def angle(p, q, r):
    """The angle at `p` between `q - p` and `r - p`."""
    u, v = q - p, r - p
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), np.dot(u, v)))


def count_flat_edges(vertices: np.ndarray, faces: np.ndarray, max_angle: float, counts: dict) -> None:
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    opposite = defaultdict(list)
    for j, f in enumerate(faces):
        for k in range(3):
            a, b = sorted((int(f[k]), int(f[(k + 1) % 3])))
            opposite[(a, b)].append((j, int(f[(k + 2) % 3])))
    for (a, b), pair in opposite.items():
        if len(pair) != 2 or np.dot(n[pair[0][0]], n[pair[1][0]]) < np.cos(max_angle):
            continue
        (j1, c), (j2, d) = pair
        if (min(c, d), max(c, d)) in opposite:
            continue
        A, B, C, D = vertices[a], vertices[b], vertices[c], vertices[d]
        up = n[j1] + n[j2]
        if np.dot(np.cross(D - C, A - C), up) * np.dot(np.cross(D - C, B - C), up) >= 0:
            counts["non_convex"] += 1
            continue
        counts["flat_convex"] += 1
        counts["delaunay"] += int(angle(C, A, B) + angle(D, A, B) <= np.pi)
        ab, cd = np.linalg.norm(A - B), np.linalg.norm(C - D)
        counts["shorter"] += int(ab < cd)
        counts["tie"] += int(abs(ab - cd) < 1e-4 * ab)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True, help="data folder with manifest.jsonl and meshes/")
    p.add_argument("--split", default="train")
    p.add_argument("--limit", type=int, default=150, help="the first N meshes of the split (default 150)")
    p.add_argument("--max-faces", type=int, default=2000)
    p.add_argument("--angle", type=float, default=10.0, help="most degrees between the two faces' normals")
    args = p.parse_args()
    import open3d as o3d  # only here: the counting itself needs numpy alone

    rows = [json.loads(line) for line in (args.data / "manifest.jsonl").read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r["split"] == args.split and r["faces"] <= args.max_faces][: args.limit]
    meshes_dir = (args.data / "meshes").resolve()
    counts = defaultdict(int)
    for r in rows:
        path = (meshes_dir / r["file"]).resolve()
        if not path.is_relative_to(meshes_dir) or not path.is_file():
            raise SystemExit(f"error: manifest row {r['file']!r} is not a file inside {meshes_dir}")
        mesh = o3d.io.read_triangle_mesh(str(path))
        mesh.remove_duplicated_vertices()
        count_flat_edges(np.asarray(mesh.vertices), np.asarray(mesh.triangles), np.radians(args.angle), counts)
    total = max(counts["flat_convex"], 1)
    shares = {k: round(counts[k] / total, 3) for k in ("delaunay", "shorter", "tie")}
    print(json.dumps({"meshes": len(rows), **counts, "shares": shares}))


if __name__ == "__main__":
    main()
