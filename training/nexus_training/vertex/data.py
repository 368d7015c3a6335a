"""Vertex-stage samples: one (mesh, level) pair -> the level's parent tokens, child bits and the condition input.

A sample for creating level d (1..D) holds the occupied nodes of level d-1 in Morton order
(`geometry.level_tokens`, the same as core `Octree::level_tokens`), their centres in the common
frame, the target analog bits 2b-1, each child's distance to the nearest of the P points (or of
`near_points` surface samples, when set) in child cells (`geometry.child_distances`, the denoiser's
`near` input), P surface points with normals and the M FPS queries
(`geometry.farthest_point_sampling`, start 0, like the Rust side), and the mesh's own face count.
"""

from __future__ import annotations

import numpy as np
import torch

from ..geometry import child_distances, farthest_point_sampling, level_tokens, morton_encode, node_centres


def level_token_counts(cells: np.ndarray, depth: int) -> np.ndarray:
    """Number of tokens (occupied parents at level d-1) for d = 1..D, shape (D,)."""
    codes = morton_encode(np.asarray(cells, np.int64))
    return np.array([len(np.unique(codes >> np.uint64(3 * (depth - d + 1)))) for d in range(1, depth + 1)])


def level_probabilities(counts: np.ndarray, uniform: float) -> np.ndarray:
    """`uniform` share spread evenly over the levels, the rest proportional to the token counts."""
    c = np.asarray(counts, np.float64)
    return uniform / len(c) + (1.0 - uniform) * c / c.sum()


def bits_of(occupancy: np.ndarray) -> np.ndarray:
    """Occupancy bytes (N,) -> analog bits (N,8) in {-1, +1}, bit k in column k."""
    b = (np.asarray(occupancy, np.uint8)[:, None] >> np.arange(8, dtype=np.uint8)) & 1
    return (2.0 * b - 1.0).astype(np.float32)


def condition_inputs(points: np.ndarray, count: int, queries: int, rng: np.random.Generator | None):
    """(P0,6) surface samples -> `count` of them (a random subset; the first ones without rng), and the FPS queries."""
    if rng is not None and len(points) > count:
        pts = points[np.sort(rng.choice(len(points), count, replace=False))]
    else:
        pts = points[:count]
    return pts, pts[farthest_point_sampling(pts[:, :3], queries, 0)]


def near_cloud(points: np.ndarray, cfg, condition_points: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
    """(P0,6) surface samples -> the (K,3) points `near` measures to: the condition points when
    `cfg.near_points` is 0, else `near_points` of the samples (a random subset; the first ones without rng)."""
    if cfg.near_points <= 0:
        return condition_points[:, :3]
    if rng is not None and len(points) > cfg.near_points:
        return points[np.sort(rng.choice(len(points), cfg.near_points, replace=False)), :3]
    return points[:cfg.near_points, :3]


def make_sample(mesh: dict, level: int, cfg, max_tokens: int, rng: np.random.Generator | None) -> dict:
    """One training/validation sample; a level above `max_tokens` parents is cropped to a Morton window."""
    depth = cfg.depth
    parents, occ = level_tokens(mesh["cells"], depth, level)
    if len(parents) > max_tokens:
        start = int(rng.integers(0, len(parents) - max_tokens + 1)) if rng is not None else 0
        parents, occ = parents[start:start + max_tokens], occ[start:start + max_tokens]
    pts, qs = condition_inputs(mesh["points"], cfg.points, cfg.condition_tokens, rng)
    cloud = near_cloud(mesh["points"], cfg, pts, rng)
    return {"bits": bits_of(occ), "parents": node_centres(parents, level - 1), "parent_cells": parents,
            "near": child_distances(parents, level, cloud), "near_cloud": cloud, "level": level, "points": pts,
            "queries": qs, "faces": float(len(mesh["faces"])), "id": mesh["id"]}


def collate_samples(samples: list[dict]) -> dict:
    """Pads the token axis: bits, near (B,N,8), parents (B,N,3), token_mask (B,N); points (B,P,6), queries (B,M,6)."""
    B, N = len(samples), max(len(s["bits"]) for s in samples)
    bits = np.zeros((B, N, 8), np.float32)
    near = np.zeros((B, N, 8), np.float32)
    parents = np.zeros((B, N, 3), np.float32)
    mask = np.zeros((B, N), bool)
    for b, s in enumerate(samples):
        n = len(s["bits"])
        bits[b, :n], near[b, :n], parents[b, :n], mask[b, :n] = s["bits"], s["near"], s["parents"], True
    return {"bits": torch.from_numpy(bits), "near": torch.from_numpy(near), "parents": torch.from_numpy(parents),
            "token_mask": torch.from_numpy(mask),
            "level": torch.tensor([s["level"] for s in samples], dtype=torch.int64),
            "faces": torch.tensor([s["faces"] for s in samples], dtype=torch.float32),
            "points": torch.from_numpy(np.stack([s["points"] for s in samples])),
            "queries": torch.from_numpy(np.stack([s["queries"] for s in samples])),
            "ids": [s["id"] for s in samples]}


class VertexCollate:
    """Draws a level per mesh (weighted toward the deep levels with many tokens) and batches the samples."""

    def __init__(self, cfg, train_cfg, seed: int = 0):
        self.cfg, self.t = cfg, train_cfg
        self.rng = np.random.default_rng(seed)

    def __call__(self, meshes: list[dict]) -> dict:
        samples = []
        for m in meshes:
            if "level_counts" not in m:
                m["level_counts"] = level_token_counts(m["cells"], self.cfg.depth)
            p = level_probabilities(m["level_counts"], self.t.level_uniform)
            level = int(self.rng.choice(self.cfg.depth, p=p)) + 1
            samples.append(make_sample(m, level, self.cfg, self.t.max_tokens, self.rng))
        return collate_samples(samples)


def validation_samples(meshes: list[dict], cfg, max_tokens: int, seed: int = 0) -> list[dict]:
    """A fixed sample per val mesh: level i % D + 1 for mesh i, seeded point subsets."""
    rng = np.random.default_rng(seed)
    return [make_sample(m, i % cfg.depth + 1, cfg, max_tokens, rng) for i, m in enumerate(meshes)]
