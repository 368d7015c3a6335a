"""Geometric inputs of the topology predictor, computed once per mesh (mirrored by Rust core at inference).

Every feature is expressed in a local frame of its vertex, so the predictor is exactly invariant to rotations and
translations of the input: no augmentation is needed to learn that, which matters on two CPU cores. The frame of
vertex i is (e1, e2, n): n is the normal of the surface sample nearest to i, e1 the direction to the nearest other
vertex whose offset is not along n, projected onto the tangent plane, and e2 = n x e1.

For V vertices x (cell centres) and P surface samples with unit normals:
- `neighbours` (V,K): the vertex itself first, then its K-1 nearest other vertices (by distance, ties by index);
  a mesh of fewer than K vertices repeats the vertex itself, masked out by `neighbour_mask`;
- `scale` (V,): the local spacing r, the mean distance to the `SCALE_NEIGHBOURS` nearest other vertices;
- `pair` (V,K,PAIR_FEATURES): for each neighbour j of i, with d = x_j - x_i: d / r_i in i's frame, |d| / r_i (the
  `VERTEX_PAIR_FEATURES` that the vertices alone give), then, with the surface sample nearest to the midpoint (its
  distance m and normal n_m): m / |d|, |n_m . d| / |d|, and the normal of j in i's frame;
- `surface` (V,M,6): the M surface samples nearest to each vertex, as (p - x_i) / r_i and the normal, in i's frame;
- `spacing` (float): the median of the local spacings, the unit of the positions the model reads (so that its
  position channels do not depend on the mesh's size or vertex count);
- `colour` (V,): a colour in 0..COLOURS of the neighbour graph (i ~ j when either is among the other's neighbours),
  different for any two neighbours (greedy; a rare vertex with every colour taken nearby wraps around).

Why colours: a smooth network gives nearby vertices nearby embeddings, so the edge interval |s_u - s_v|^2 - ... of
two neighbours starts near 0 and cannot tell the 6 edges of a vertex from its 10 other neighbours. One-hot colours
in the space half give every two neighbours exactly |s_u - s_v|^2 = 2 a^2 (and every three an area^2 of 3 a^4),
whatever the colouring: a constant the network then corrects, per pair, with what it learns.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

NEIGHBOURS = 16  # K: the vertex itself and its 15 nearest vertices
SURFACE = 16  # M: surface samples per vertex
SCALE_NEIGHBOURS = 4  # vertices in the local spacing
PAIR_FEATURES = 9
VERTEX_PAIR_FEATURES = 4  # the first four (d / r, |d| / r) come from the vertices alone
COLOURS = 32  # one-hot colour channels in each space half
TANGENT_SHARE = 0.1  # the frame's e1 comes from the nearest neighbour at least this far off the normal
MIN_SCALE = 1e-3  # floor of the local spacing (coincident vertices)
TIE_SLACK = 16  # extra neighbours asked of the k-d tree, so that ties at the k-th are settled by index


def nearest(queries: torch.Tensor, points: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(Q,3), (P,3) -> distances and indices (Q,k) of the k nearest points, by distance, ties by index.

    Vertices are cell centres, so equal distances are common (about one tie per vertex among 16 neighbours on
    val) and exact in float64; a k-d tree breaks them in no fixed order. So `TIE_SLACK` more are asked for and
    each row is sorted by (distance, index): an order that core can reproduce."""
    q = min(k + TIE_SLACK, len(points))
    dist, idx = cKDTree(points.double().numpy()).query(queries.double().numpy(), k=q)
    dist, idx = np.asarray(dist).reshape(len(queries), q), np.asarray(idx).reshape(len(queries), q)
    order = np.lexsort((idx, dist), axis=1)[:, :k]
    dist, idx = np.take_along_axis(dist, order, 1), np.take_along_axis(idx, order, 1)
    return torch.from_numpy(dist).float(), torch.from_numpy(idx).long()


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
    vertex_normal = n[si[:, 0]]  # (V,3)
    frame = local_frames(x, nb, mask, vertex_normal)  # (V,3,3): rows e1, e2, n
    to_local = lambda v: torch.einsum("vab,vkb->vka", frame, v)  # noqa: E731
    surf = torch.cat([to_local((p[si] - x[:, None]) / scale[:, None, None]), to_local(n[si])], -1)
    # pairs
    d = x[nb] - x[:, None]  # (V,K,3)
    length = d.norm(dim=-1).clamp_min(1e-9)
    mid = (x[nb] + x[:, None]) / 2
    md, mi = nearest(mid.reshape(-1, 3), p, 1)
    md, mn = md.reshape(V, neighbours), n[mi.reshape(V, neighbours)]
    pair = torch.cat([to_local(d / scale[:, None, None]), (length / scale[:, None])[..., None],
                      (md / length)[..., None], ((mn * d).sum(-1, keepdim=True) / length[..., None]).abs(),
                      to_local(vertex_normal[nb])], -1)
    pair = torch.where(mask[..., None], pair, torch.zeros_like(pair))
    pair[:, 0] = 0.0  # the vertex itself
    return {"neighbours": nb.numpy(), "neighbour_mask": mask.numpy(), "scale": scale.numpy(),
            "pair": pair.numpy().astype(np.float32), "surface": surf.numpy().astype(np.float32),
            "colour": colour_graph(nb.numpy(), mask.numpy()), "spacing": float(scale.median())}


def colour_graph(nb: np.ndarray, mask: np.ndarray, colours: int = COLOURS) -> np.ndarray:
    """Greedy colours (V,) of the symmetric neighbour graph, vertices in index order."""
    V = len(nb)
    adjacent = [set() for _ in range(V)]
    for i, j in zip(*np.nonzero(mask[:, 1:])):
        k = int(nb[i, j + 1])
        if k != i:
            adjacent[i].add(k)
            adjacent[k].add(int(i))
    colour = np.full(V, -1, np.int64)
    for i in range(V):
        taken = {colour[k] for k in adjacent[i]}
        c = next((c for c in range(colours) if c not in taken), i % colours)
        colour[i] = c
    return colour


def local_frames(x: torch.Tensor, nb: torch.Tensor, mask: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
    """(V,3,3) right-handed orthonormal frames, rows (e1, e2, n), as the module doc defines them."""
    n = normal / normal.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    d = x[nb[:, 1:]] - x[:, None]  # (V,K-1,3)
    tangent = d - (d * n[:, None]).sum(-1, keepdim=True) * n[:, None]
    ok = mask[:, 1:] & (tangent.norm(dim=-1) > TANGENT_SHARE * d.norm(dim=-1))
    first = torch.where(ok.any(1), ok.float().argmax(1), torch.zeros(len(x), dtype=torch.long))
    e1 = tangent[torch.arange(len(x)), first]
    # no usable neighbour (a lone vertex, or all along the normal): any tangent direction
    fallback = torch.where((n[:, :1].abs() < 0.9), torch.tensor([1.0, 0, 0]).expand_as(n),
                           torch.tensor([0, 1.0, 0]).expand_as(n))
    fallback = fallback - (fallback * n).sum(-1, keepdim=True) * n
    e1 = torch.where(ok.any(1, keepdim=True), e1, fallback)
    e1 = e1 / e1.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.stack([e1, torch.cross(n, e1, dim=-1), n], 1)
