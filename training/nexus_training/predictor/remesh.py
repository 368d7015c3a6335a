"""Training meshes with the pipeline's vertices: farthest point samples of the surface, and as their faces the dual
of the surface's Voronoi cells (a restricted Delaunay triangulation of those samples).

`nexus generate` does not give the topology stage an artist's vertices: by default it gives an even spread of the
input points (farthest point sampling, faces / 2 of them). A predictor trained only on artist vertex sets never saw
such a set (experiment 0001: with them it lowered CD but raised HD). For these vertex sets the mesh to learn is the
one that joins two vertices exactly when their cells on the true surface touch:

- the true surface is sampled densely (`DENSE_PER_VERTEX` samples per vertex), each sample with its face's normal;
- each sample belongs to the nearest vertex whose normal is within `SIDE_COSINE` of its own, so that the two sides of
  a thin part (a blade, a sheet) get separate cells even where a vertex of one side is nearer;
- two vertices are joined when two neighbouring samples (k nearest, facing the same side) lie in their two cells;
- the faces are the triangles of that edge graph, taken greedily while each edge has at most two, first those that
  the most samples see as exactly their three cells around them (near a corner of the cells).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

DENSE_PER_VERTEX = 40
MAX_DENSE = 60_000
SIDE_COSINE = -0.5  # a cell takes samples whose normal is at most 120 degrees from its vertex's
NEIGHBOURS = 12  # dense samples' neighbourhood
CANDIDATE_CELLS = 8  # vertices tried per sample, nearest first


def farthest_vertices(points: np.ndarray, count: int, depth: int = 9, start: int = 0) -> np.ndarray:
    """`count` of `points` by farthest point sampling from point `start`, as the depth-`depth` grid's cell centres
    (duplicates merged): the vertices `nexus generate` makes by default (its subset and order differ)."""
    chosen, dist = [start], np.linalg.norm(points - points[start], axis=1)
    for _ in range(1, min(count, len(points))):
        chosen.append(int(dist.argmax()))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    cells = 2 ** depth
    q = np.clip(np.floor((points[chosen] + 1) / 2 * cells), 0, cells - 1)
    return (((np.unique(q, axis=0) + 0.5) / cells) * 2 - 1).astype(np.float32)


def sample_faces(positions: np.ndarray, faces: np.ndarray, count: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """`count` area-weighted samples (N,3) of a triangle mesh and their faces' unit normals (N,3)."""
    a, b, c = (positions[faces[:, i]].astype(np.float64) for i in range(3))
    cross = np.cross(b - a, c - a)
    area = np.linalg.norm(cross, axis=1)
    keep = area > 0
    a, b, c, cross, area = a[keep], b[keep], c[keep], cross[keep], area[keep]
    f = rng.choice(len(area), size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    p = a[f] + u[:, None] * (b[f] - a[f]) + v[:, None] * (c[f] - a[f])
    return p, cross[f] / area[f, None]


def dual_faces(vertices: np.ndarray, vertex_normals: np.ndarray, positions: np.ndarray, faces: np.ndarray,
               rng) -> np.ndarray:
    """The faces (F,3) over `vertices` (V,3) that the module doc defines, from the true mesh (positions, faces)."""
    V = len(vertices)
    if V < 3 or len(faces) == 0:
        return np.zeros((0, 3), np.int64)
    p, n = sample_faces(positions, faces, min(MAX_DENSE, DENSE_PER_VERTEX * V), rng)
    vn = vertex_normals / np.linalg.norm(vertex_normals, axis=1, keepdims=True).clip(1e-12)
    _, cand = cKDTree(vertices).query(p, k=min(CANDIDATE_CELLS, V))
    facing = np.einsum("nd,nkd->nk", n, vn[cand]) > SIDE_COSINE
    first = np.where(facing.any(1), facing.argmax(1), 0)
    label = cand[np.arange(len(p)), first]
    # neighbouring samples on the same side
    dist, nb = cKDTree(p).query(p, k=NEIGHBOURS + 1)
    reach = 1.5 * np.median(dist[:, -1])
    same = (dist <= reach) & (np.einsum("nd,nkd->nk", n, n[nb]) > SIDE_COSINE)
    cells = np.where(same, label[nb], -1)  # (N, k+1): the cells around each sample, -1 masked
    la, lb = np.broadcast_to(label[:, None], nb.shape)[same], cells[same]
    across = la != lb
    pairs = np.sort(np.stack([la[across], lb[across]], 1), 1)
    edges, contact = np.unique(pairs[:, 0] * V + pairs[:, 1], return_counts=True)
    # the edge graph's triangles, ranked by how many samples see exactly their three cells around them
    adjacent = [set() for _ in range(V)]
    for key in edges.tolist():
        a, b = divmod(key, V)
        adjacent[a].add(b)
        adjacent[b].add(a)
    triangles = {tuple(sorted((a, b, c))) for key in edges.tolist() for a, b in [divmod(key, V)]
                 for c in adjacent[a] & adjacent[b]}
    if not triangles:
        return np.zeros((0, 3), np.int64)
    tri = np.asarray(sorted(triangles), np.int64)
    tkeys = (tri[:, 0] * V + tri[:, 1]) * V + tri[:, 2]
    ordered = np.sort(cells, 1)
    new = np.ones(ordered.shape, bool)
    new[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    three = ((ordered >= 0) & new).sum(1) == 3
    seen = np.asarray([np.unique(r[r >= 0]) for r in ordered[three]], np.int64).reshape(-1, 3)
    vkeys, vcount = np.unique((seen[:, 0] * V + seen[:, 1]) * V + seen[:, 2], return_counts=True)
    votes = np.zeros(len(tkeys))
    at = np.searchsorted(vkeys, tkeys).clip(0, max(0, len(vkeys) - 1))
    hit = (len(vkeys) > 0) & (vkeys[at] == tkeys) if len(vkeys) else np.zeros(len(tkeys), bool)
    votes[hit] = vcount[at[hit]]
    weakest = np.minimum.reduce([contact[np.searchsorted(edges, k)] for k in
                                 (tri[:, 0] * V + tri[:, 1], tri[:, 1] * V + tri[:, 2], tri[:, 0] * V + tri[:, 2])])
    kept, per_edge = [], {}
    for a, b, c in tri[np.lexsort((-votes, -weakest))].tolist():
        sides = (a * V + b, b * V + c, a * V + c)
        if all(per_edge.get(s, 0) < 2 for s in sides):
            for s in sides:
                per_edge[s] = per_edge.get(s, 0) + 1
            kept.append((a, b, c))
    return np.asarray(kept, np.int64).reshape(-1, 3)


def remeshed(mesh: dict, rng) -> dict:
    """A copy of a shard mesh (with `points`) whose vertices are faces / 2 farthest samples of its surface points
    (from a random start) and whose faces are their `dual_faces`: the vertex sets the pipeline makes."""
    pts = mesh["points"]
    count = max(3, len(mesh["faces"]) // 2)
    vertices = farthest_vertices(pts[:, :3], count, start=int(rng.integers(len(pts))))
    _, near = cKDTree(pts[:, :3]).query(vertices)
    faces = dual_faces(vertices, pts[near, 3:], mesh["positions"], mesh["faces"], rng)
    return {"id": mesh["id"] + "#remeshed", "positions": vertices, "faces": faces, "points": pts}
