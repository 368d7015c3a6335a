"""A tiny writer of the `nexus prepare` shard layout (issue-3 contract), pure numpy + safetensors, for tests."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from safetensors.numpy import save_file

from nexus_training.geometry import cell_centres, quantize_mesh


def icosphere(subdivisions: int = 1):
    t = (1.0 + 5 ** 0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    v = [np.array(p, dtype=np.float64) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache, nf = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]

        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return np.array(v, dtype=np.float32), np.array(f, dtype=np.int64)


def grid(n: int = 6):
    """An n x n open grid of triangles, bent."""
    xs, ys = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    v = np.stack([xs.ravel(), ys.ravel(), 0.3 * np.sin(2 * xs.ravel())], 1).astype(np.float32)
    f = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            f += [(a, b, d), (a, d, c)]
    return v, np.array(f, dtype=np.int64)


def normalize(p):
    lo, hi = p.min(0), p.max(0)
    return ((p - (lo + hi) / 2) * (2.0 / (hi - lo).max())).astype(np.float32)


def example_meshes(seed: int = 0, count: int = 6):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        v, f = (icosphere(1 + i % 2) if i % 3 != 2 else grid(5 + i))
        v = v * rng.uniform(0.5, 1.5, size=3).astype(np.float32)
        out.append((f"synthetic/mesh{i}", normalize(v), f))
    return out


def write_shards(root, meshes, split="train", depth=9, points=16, per_shard=4):
    """Writes `{split}-{n:05}.safetensors`, manifest.jsonl and dataset.json in the contract layout."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    rows, shards = [], {}
    for s in range(0, len(meshes), per_shard):
        chunk = meshes[s:s + per_shard]
        cells, pos, faces, vo, fo, pts, nrm, ids = [], [], [], [0], [0], [], [], []
        for mid, v, f in chunk:
            c, _, _, qf = quantize_mesh(v, f, depth)
            cells.append(c.astype(np.int32))
            pos.append(cell_centres(c, depth))
            faces.append(qf.astype(np.int32))
            vo.append(vo[-1] + len(c))
            fo.append(fo[-1] + len(qf))
            pts.append(v[np.arange(points) % len(v)])
            nrm.append(np.tile(np.array([0, 0, 1], np.float32), (points, 1)))
            ids.append(mid)
        name = f"{split}-{s // per_shard:05}.safetensors"
        save_file({"cells": np.concatenate(cells), "positions": np.concatenate(pos), "faces": np.concatenate(faces),
                   "vertex_offsets": np.array(vo, np.int64), "face_offsets": np.array(fo, np.int64),
                   "points": np.stack(pts).astype(np.float32), "normals": np.stack(nrm)},
                  str(root / name), metadata={"format": "nexus-shard-v1", "depth": str(depth), "points": str(points),
                                              "ids": json.dumps(ids)})
        shards[name] = hashlib.sha256((root / name).read_bytes()).hexdigest()
        for i, (mid, _, _) in enumerate(chunk):
            rows.append({"id": mid, "split": split, "shard": name, "index": i,
                         "vertices": int(vo[i + 1] - vo[i]), "faces": int(fo[i + 1] - fo[i])})
    with open(root / "manifest.jsonl", "a") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")
    man = (root / "manifest.jsonl").read_bytes()
    (root / "dataset.json").write_text(json.dumps({"format": "nexus-dataset-v1", "depth": depth, "points": points,
                                                   "meshes": len(rows), "shards": shards, "data_dir": "synthetic",
                                                   "manifest_sha256": hashlib.sha256(man).hexdigest()}))
    return root
