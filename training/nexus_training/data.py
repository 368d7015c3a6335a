"""Reading the shards written by `nexus prepare` (layout: issue-3 contract) and batching meshes with padding.

A shard `{split}-{n:05}.safetensors` holds `cells` I32 [SumV,3], `positions` F32 [SumV,3],
`faces` I32 [SumF,3] (local indices), `vertex_offsets`/`face_offsets` I64 [M+1],
`points`/`normals` F32 [M,P,3] and metadata `format`, `depth`, `points`, `ids`.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.numpy import load_file
from torch.utils.data import Dataset

from .losses import sample_face_triplets, unique_edges

SHARD_FORMAT = "nexus-shard-v1"


class ShardError(ValueError):
    """A shard does not follow the contract layout."""


def shard_files(root, split: str) -> list[Path]:
    """Shards of one split, sorted by name (plain and `-kKofN-` names)."""
    root = Path(root)
    return sorted(p for p in root.glob(f"{split}-*.safetensors"))


def read_shard(path, points: bool = False) -> list[dict]:
    """One shard -> list of meshes {id, positions (V,3) f32, cells (V,3) i32, faces (F,3) i64}.

    With `points`, each mesh also gets `points` (P,6) f32: the surface samples and their normals.
    """
    with safe_open(str(path), framework="numpy") as f:
        meta = f.metadata() or {}
    if meta.get("format") != SHARD_FORMAT:
        raise ShardError(f"{path}: format {meta.get('format')!r}, expected {SHARD_FORMAT!r}")
    t = load_file(str(path))
    ids = json.loads(meta.get("ids", "[]"))
    vo, fo = t["vertex_offsets"].astype(np.int64), t["face_offsets"].astype(np.int64)
    if len(vo) != len(fo) or len(vo) != len(ids) + 1:
        raise ShardError(f"{path}: {len(ids)} ids but offsets of length {len(vo)} and {len(fo)}")
    meshes = []
    for m, mesh_id in enumerate(ids):
        v0, v1, f0, f1 = vo[m], vo[m + 1], fo[m], fo[m + 1]
        faces = t["faces"][f0:f1].astype(np.int64)
        nv = int(v1 - v0)
        if len(faces) and (faces.min() < 0 or faces.max() >= nv):
            raise ShardError(f"{path}: mesh {mesh_id} has a face index outside 0..{nv}")
        meshes.append({"id": mesh_id, "positions": t["positions"][v0:v1].astype(np.float32),
                       "cells": t["cells"][v0:v1], "faces": faces, "depth": int(meta.get("depth", 9))})
        if points:
            meshes[-1]["points"] = np.concatenate([t["points"][m], t["normals"][m]], axis=-1).astype(np.float32)
    return meshes


class MeshDataset(Dataset):
    """All meshes of a split with 3 <= V <= max_vertices and at least one face, in shard order."""

    def __init__(self, root, split: str = "train", max_vertices: int | None = None, limit: int | None = None,
                 points: bool = False):
        self.root = Path(root)
        files = shard_files(root, split)
        if not files:
            raise FileNotFoundError(f"no {split}-*.safetensors shards in {root}")
        self.meshes = []
        self.skipped = 0
        for path in files:
            for m in read_shard(path, points):
                nv = len(m["positions"])
                if nv < 3 or len(m["faces"]) == 0 or (max_vertices and nv > max_vertices):
                    self.skipped += 1
                    continue
                self.meshes.append(m)
        if limit is not None:
            self.meshes = self.meshes[:limit]

    def __len__(self):
        return len(self.meshes)

    def __getitem__(self, i):
        return self.meshes[i]


def incidence_matrices(faces: np.ndarray, num_vertices: int):
    """Row-normalized incidence: vertex_from_face (V,F) = 1/deg(v), face_from_vertex (F,V) = 1/3."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    nf = len(faces)
    fv = np.zeros((nf, num_vertices), dtype=np.float32)
    rows = np.repeat(np.arange(nf), 3)
    fv[rows, faces.reshape(-1)] = 1.0
    vf = fv.T.copy()
    deg = vf.sum(1, keepdims=True)
    vf = np.divide(vf, deg, out=np.zeros_like(vf), where=deg > 0)
    return vf, fv / 3.0


def face_centroids(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return np.asarray(positions, dtype=np.float32)[np.asarray(faces).reshape(-1, 3)].mean(1).astype(np.float32)


SYMMETRIES = ("none", "yaw8", "cube48")


def symmetry_matrices(kind: str) -> np.ndarray:
    """Signed permutation matrices (K,3,3) of an augmentation: "none" (the identity), "yaw8" (the 8 symmetries of
    the square about the up axis y: flips of x and z and their swap) or "cube48" (all 48 of the cube). They map
    cell centres onto cell centres (the grid is symmetric about 0), so an augmented mesh is an exact mesh."""
    if kind not in SYMMETRIES:
        raise ValueError(f"unknown augmentation {kind!r}; known: {list(SYMMETRIES)}")
    if kind == "none":
        return np.eye(3, dtype=np.float32)[None]
    perms = [(0, 1, 2), (2, 1, 0)] if kind == "yaw8" else list(itertools.permutations(range(3)))
    signs = [(sx, 1, sz) for sx in (1, -1) for sz in (1, -1)] if kind == "yaw8" else list(
        itertools.product((1, -1), repeat=3))
    out = []
    for perm in perms:
        for sign in signs:
            m = np.zeros((3, 3), np.float32)
            m[np.arange(3), perm] = sign
            out.append(m)
    return np.stack(out)


class MeshCollate:
    """Pads a list of meshes to (B, Vmax, ...) with masks and samples the face triplets.

    With `augment` (see `symmetry_matrices`), each mesh's positions go through one symmetry drawn at random.

    Keys: positions (B,V,3), vertex_mask (B,V), face_centroids (B,F,3), face_mask (B,F),
    vertex_from_face (B,V,F), face_from_vertex (B,F,V), adjacency (B,V,V), triplets (B,T,3),
    triplet_labels (B,T), triplet_mask (B,T), triplet_kinds (B,T) (losses.POSITIVE, HARD_GRAPH, ...), plus the
    lists faces and ids.
    """

    def __init__(self, seed: int = 0, knn: int = 8, knn_negatives: int = 2, random_negatives: int = 2,
                 triplets: bool = True, augment: str = "none", wedge_negatives: int = 0):
        self.rng = np.random.default_rng(seed)
        self.knn, self.knn_negatives, self.random_negatives = knn, knn_negatives, random_negatives
        self.wedge_negatives = wedge_negatives
        self.triplets = triplets
        self.symmetries = symmetry_matrices(augment)

    def __call__(self, meshes: list[dict]) -> dict:
        B = len(meshes)
        V = max(len(m["positions"]) for m in meshes)
        Fm = max(len(m["faces"]) for m in meshes)
        out = {
            "positions": np.zeros((B, V, 3), np.float32), "vertex_mask": np.zeros((B, V), bool),
            "face_centroids": np.zeros((B, Fm, 3), np.float32), "face_mask": np.zeros((B, Fm), bool),
            "vertex_from_face": np.zeros((B, V, Fm), np.float32), "face_from_vertex": np.zeros((B, Fm, V), np.float32),
            "adjacency": np.zeros((B, V, V), np.float32),
        }
        tris = []
        for b, m in enumerate(meshes):
            p, f = m["positions"], m["faces"]
            if len(self.symmetries) > 1:
                p = p @ self.symmetries[self.rng.integers(len(self.symmetries))].T
            nv, nf = len(p), len(f)
            out["positions"][b, :nv] = p
            out["vertex_mask"][b, :nv] = True
            out["face_centroids"][b, :nf] = face_centroids(p, f)
            out["face_mask"][b, :nf] = True
            vf, fv = incidence_matrices(f, nv)
            out["vertex_from_face"][b, :nv, :nf] = vf
            out["face_from_vertex"][b, :nf, :nv] = fv
            e = unique_edges(f)
            out["adjacency"][b, e[:, 0], e[:, 1]] = 1.0
            out["adjacency"][b, e[:, 1], e[:, 0]] = 1.0
            if self.triplets:
                tris.append(sample_face_triplets(f, p, self.rng, self.knn, self.knn_negatives, self.random_negatives,
                                                 self.wedge_negatives))
        batch = {k: torch.from_numpy(v) for k, v in out.items()}
        if self.triplets:
            T = max(len(t[0]) for t in tris)
            tri = np.zeros((B, T, 3), np.int64)
            lab = np.zeros((B, T), np.float32)
            msk = np.zeros((B, T), bool)
            kinds = np.zeros((B, T), np.int8)
            for b, (t, lbl, kind) in enumerate(tris):
                tri[b, :len(t)], lab[b, :len(t)], msk[b, :len(t)], kinds[b, :len(t)] = t, lbl, True, kind
            batch.update(triplets=torch.from_numpy(tri), triplet_labels=torch.from_numpy(lab),
                         triplet_mask=torch.from_numpy(msk), triplet_kinds=torch.from_numpy(kinds))
        if all("cond" in m for m in meshes):  # condition tokens (B,M,C) of the topology denoiser, when given
            batch["cond"] = torch.stack([m["cond"] for m in meshes])
        batch["faces"] = [m["faces"] for m in meshes]
        batch["ids"] = [m["id"] for m in meshes]
        return batch


def to_device(batch: dict, device) -> dict:
    return {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}


def dataset_info(root) -> dict:
    """Hashes and counts of the shards' dataset.json (or {} when absent), for checkpoints and bundles."""
    import hashlib

    root = Path(root)
    out = {}
    for name in sorted(root.glob("dataset*.json")):
        raw = name.read_bytes()
        d = json.loads(raw)
        out[name.name] = {"dataset_json_sha256": hashlib.sha256(raw).hexdigest(),
                          "manifest_sha256": d.get("manifest_sha256"), "meshes": d.get("meshes"),
                          "data_dir": d.get("data_dir"), "depth": d.get("depth")}
    return out
