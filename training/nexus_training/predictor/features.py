"""Geometric inputs of the topology predictor, computed once per mesh (mirrored by Rust core at inference).

For V vertices x (cell centres) and P surface samples with unit normals:
- `neighbours` (V,K): the vertex itself first, then its K-1 nearest other vertices (by distance, ties by index);
  a mesh of fewer than K vertices repeats the vertex itself, masked out by `neighbour_mask`;
- `scale` (V,): the local spacing r, the mean distance to the `SCALE_NEIGHBOURS` nearest other vertices;
- `pair` (V,K,PAIR_FEATURES): for each neighbour j of i, with d = x_j - x_i and the surface sample nearest to the
  midpoint (its distance m and normal n): d / r_i, |d| / r_i, m / |d|, |n . d| / |d|, |n_i . n_j| (normals of the
  samples nearest to each vertex), |n_i . d| / |d|;
- `surface` (V,M,6): the M surface samples nearest to each vertex, as (p - x_i) / r_i and the normal.
Vector parts (d, p - x, normals) rotate with the mesh, everything else is invariant; `rotate` applies a rotation.
"""

from __future__ import annotations

import numpy as np
import torch

NEIGHBOURS = 16  # K: the vertex itself and its 15 nearest vertices
SURFACE = 16  # M: surface samples per vertex
SCALE_NEIGHBOURS = 4  # vertices in the local spacing
PAIR_FEATURES = 8
MIN_SCALE = 1e-3  # floor of the local spacing (coincident vertices)
CHUNK = 4096  # queries per distance tile


def nearest(queries: torch.Tensor, points: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(Q,3), (P,3) -> distances and indices (Q,k) of the k nearest points, ascending, in tiles of CHUNK."""
    dist, idx = [], []
    for start in range(0, len(queries), CHUNK):
        d = torch.cdist(queries[start:start + CHUNK].double(), points.double())
        v, i = torch.topk(d, k, dim=1, largest=False, sorted=True)
        dist.append(v)
        idx.append(i)
    return torch.cat(dist).float(), torch.cat(idx)


def mesh_features(positions: np.ndarray, points: np.ndarray, neighbours: int = NEIGHBOURS,
                  surface: int = SURFACE) -> dict:
    """positions (V,3), points (P,6) samples and normals -> the dict of arrays described in the module doc."""
    x = torch.from_numpy(np.asarray(positions, np.float32))
    pts = torch.from_numpy(np.asarray(points, np.float32))
    p, n = pts[:, :3], pts[:, 3:]
    V = len(x)
    k_real = min(neighbours - 1, V - 1)
    dist, idx = nearest(x, x, k_real + 1)  # self first (distance 0)
    # ties at distance 0 (merged cells cannot occur, but be safe): force self to the front
    idx[:, 0] = torch.arange(V)
    nb = torch.arange(V).unsqueeze(1).repeat(1, neighbours)
    nb[:, :k_real + 1] = idx
    mask = torch.zeros(V, neighbours, dtype=torch.bool)
    mask[:, :k_real + 1] = True
    s = min(SCALE_NEIGHBOURS, k_real)
    scale = dist[:, 1:1 + s].mean(1).clamp_min(MIN_SCALE) if s > 0 else torch.ones(V)
    # the surface around each vertex
    sd, si = nearest(x, p, min(surface, len(p)))
    if si.shape[1] < surface:  # fewer samples than M: repeat the nearest
        si = torch.cat([si, si[:, :1].expand(-1, surface - si.shape[1])], 1)
    rel = (p[si] - x[:, None]) / scale[:, None, None]
    surf = torch.cat([rel, n[si]], -1)
    vertex_normal = n[si[:, 0]]  # (V,3)
    # pairs
    d = x[nb] - x[:, None]  # (V,K,3)
    length = d.norm(dim=-1).clamp_min(1e-9)
    unit = d / length[..., None]
    mid = (x[nb] + x[:, None]) / 2
    md, mi = nearest(mid.reshape(-1, 3), p, 1)
    md, mn = md.reshape(V, neighbours), n[mi.reshape(V, neighbours)]
    ni, nj = vertex_normal[:, None].expand(-1, neighbours, -1), vertex_normal[nb]
    pair = torch.cat([d / scale[:, None, None], (length / scale[:, None])[..., None], (md / length)[..., None],
                      (mn * unit).sum(-1, keepdim=True).abs(), (ni * nj).sum(-1, keepdim=True).abs(),
                      (ni * unit).sum(-1, keepdim=True).abs()], -1)
    pair = torch.where(mask[..., None], pair, torch.zeros_like(pair))
    pair[:, 0] = 0.0  # the vertex itself
    return {"neighbours": nb.numpy(), "neighbour_mask": mask.numpy(), "scale": scale.numpy(),
            "pair": pair.numpy().astype(np.float32), "surface": surf.numpy().astype(np.float32)}


def rotate(features: dict, positions: np.ndarray, matrix: np.ndarray) -> tuple[dict, np.ndarray]:
    """The features and positions of the mesh rotated by `matrix` (3,3): only their vector parts change."""
    r = np.asarray(matrix, np.float32).T
    out = dict(features)
    pair = features["pair"].copy()
    pair[..., :3] = pair[..., :3] @ r
    surf = features["surface"].copy()
    surf[..., :3] = surf[..., :3] @ r
    surf[..., 3:] = surf[..., 3:] @ r
    out["pair"], out["surface"] = pair, surf
    return out, (np.asarray(positions, np.float32) @ r).astype(np.float32)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation (3,3) (QR of a Gaussian matrix, signs fixed)."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q.astype(np.float32)
