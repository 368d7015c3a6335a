"""Intervals, balanced BCE, face-triplet sampling and the autoencoder loss (DESIGN.md section 3).

Edge and face exist iff their logit is > 0. For the spacetime variant the
logit is the interval itself (no bias); the Euclidean ablation uses
`threshold - distance` with learned thresholds.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

TRIANGLE_CHUNK = 4096  # edges per chunk when enumerating triangles of a graph
EDGE_CAP_PER_VERTEX = 64  # metrics skip face enumeration when a prediction has more edges than this per vertex

# triplet kinds returned by `sample_face_triplets`
POSITIVE, HARD_GRAPH, HARD_KNN, RANDOM, HARD_WEDGE, CROWDED = 0, 1, 2, 3, 4, 6  # 5 was flip negatives (0002)
# CROWDED: a face with an edge that has more than two faces (a positive, like POSITIVE)


def _halves(z):
    h = z.shape[-1] // 2
    return z[..., :h], z[..., h:]


def edge_interval(zu: torch.Tensor, zv: torch.Tensor) -> torch.Tensor:
    """1st order interval |s_u-s_v|^2 - |t_u-t_v|^2 over the last axis ([s, t] halves)."""
    s, t = _halves(zu - zv)
    return (s * s).sum(-1) - (t * t).sum(-1)


def pairwise_edge_interval(z: torch.Tensor) -> torch.Tensor:
    """(B,V,c) -> (B,V,V) as n_u + n_v - 2 z_u^T J z_v, J = diag(I, -I)."""
    s, t = _halves(z)
    n = (s * s).sum(-1) - (t * t).sum(-1)  # (B,V)
    jz = torch.cat([s, -t], dim=-1)
    return n.unsqueeze(-1) + n.unsqueeze(-2) - 2.0 * torch.matmul(z, jz.transpose(-1, -2))


def _area2(a, b):
    """|a|^2 |b|^2 - (a.b)^2 over the last axis."""
    return (a * a).sum(-1) * (b * b).sum(-1) - (a * b).sum(-1) ** 2


def face_interval(zu, zv, zw) -> torch.Tensor:
    """2nd order interval As^2 - At^2 with a = z_u - z_w, b = z_v - z_w."""
    a_s, a_t = _halves(zu - zw)
    b_s, b_t = _halves(zv - zw)
    return _area2(a_s, b_s) - _area2(a_t, b_t)


def euclidean_edge_distance(zu, zv):
    return ((zu - zv) ** 2).sum(-1)


def pairwise_euclidean_distance(z):
    n = (z * z).sum(-1)
    return (n.unsqueeze(-1) + n.unsqueeze(-2) - 2.0 * torch.matmul(z, z.transpose(-1, -2))).clamp_min(0.0)


def euclidean_face_area2(zu, zv, zw):
    return _area2(zu - zw, zv - zw)


def edge_logits(ze, interval: str, threshold=None):
    """(B,V,ce) -> (B,V,V) logits."""
    if interval == "spacetime":
        return pairwise_edge_interval(ze)
    return threshold - pairwise_euclidean_distance(ze)


def face_logits(zu, zv, zw, interval: str, threshold=None):
    if interval == "spacetime":
        return face_interval(zu, zv, zw)
    return threshold - euclidean_face_area2(zu, zv, zw)


def balanced_bce(logits, labels, mask=None, balance: str = "groups"):
    """Mean BCE within each non-empty group, averaged over groups.

    `balance="groups"` (the paper): TP, TN, FP, FN by label and logit sign. `"label"`: positives and negatives,
    so that fewer errors always lower the loss (with the paper's groups, the misclassified groups' means stay
    above log 2 however few their members are). `"none"`: one group, the plain mean (the paper's "w/o balance
    loss" ablation).
    """
    labels = labels.float()
    if mask is None:
        mask = torch.ones_like(labels, dtype=torch.bool)
    bce = F.binary_cross_entropy_with_logits(logits, labels, reduction="none")
    pos, pred = labels > 0.5, logits > 0
    if balance == "groups":
        groups = (pos & pred, ~pos & ~pred, ~pos & pred, pos & ~pred)  # TP, TN, FP, FN
    elif balance == "label":
        groups = (pos, ~pos)
    elif balance == "none":
        groups = (torch.ones_like(pos),)
    else:
        raise ValueError(f"unknown balance {balance!r}; known: groups, label, none")
    losses = []
    for group in groups:
        g = group & mask
        if bool(g.any()):
            losses.append(bce[g].mean())
    if not losses:
        return logits.sum() * 0.0
    return torch.stack(losses).mean()


def kl_divergence(mean, logvar, mask):
    """Mean over real vertices and latent channels of KL(N(mean, exp logvar) || N(0, I))."""
    kl = 0.5 * (mean * mean + logvar.exp() - 1.0 - logvar)  # (B,V,L)
    m = mask.unsqueeze(-1).float()
    return (kl * m).sum() / (m.sum() * mean.shape[-1]).clamp_min(1.0)


# ---- triplets -----------------------------------------------------------------------------------------------


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """faces (F,3) -> sorted unique edges (E,2) with u < v."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [0, 2]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0) if len(e) else e.reshape(0, 2)


def triangles_of(upper: torch.Tensor) -> torch.Tensor:
    """Strictly upper-triangular bool adjacency (V,V) -> triangles (T,3) with u < v < w."""
    edges = upper.nonzero()  # (E,2), u < v
    out = []
    for start in range(0, edges.shape[0], TRIANGLE_CHUNK):
        e = edges[start:start + TRIANGLE_CHUNK]
        common = upper[e[:, 0]] & upper[e[:, 1]]  # (E,V): w adjacent to both and w > v (upper rows of v)
        idx, w = common.nonzero(as_tuple=True)
        out.append(torch.stack([e[idx, 0], e[idx, 1], w], dim=1))
    return torch.cat(out) if out else edges.new_zeros((0, 3))


def graph_triangles(faces: np.ndarray, num_vertices: int) -> np.ndarray:
    """Triangles (u<v<w) of the edge graph of `faces`."""
    upper = torch.zeros((num_vertices, num_vertices), dtype=torch.bool)
    e = torch.from_numpy(unique_edges(faces))
    if len(e):
        upper[e[:, 0], e[:, 1]] = True
    return triangles_of(upper).numpy()


def _keys(tri: np.ndarray, v: int) -> np.ndarray:
    s = np.sort(tri, axis=1).astype(np.int64)
    return (s[:, 0] * v + s[:, 1]) * v + s[:, 2]


def wedges(faces: np.ndarray, num_vertices: int, per_vertex: int, rng: np.random.Generator) -> np.ndarray:
    """`per_vertex` random wedges (a, b, c) per vertex b of degree >= 2: a and c two distinct neighbours of b in
    the edge graph of `faces`. Such a triplet has two true edges, and is a face candidate as soon as the decoder
    predicts the third (a quad's diagonal, most often)."""
    e = unique_edges(faces)
    if per_vertex <= 0 or len(e) == 0:
        return np.zeros((0, 3), np.int64)
    both = np.concatenate([e, e[:, ::-1]])
    both = both[np.lexsort((both[:, 1], both[:, 0]))]  # by centre, then neighbour
    degree = np.bincount(both[:, 0], minlength=num_vertices)
    start = np.concatenate([[0], np.cumsum(degree)[:-1]])
    centre = np.repeat(np.flatnonzero(degree >= 2), per_vertex)
    d = degree[centre]
    i = (rng.random(len(centre)) * d).astype(np.int64)
    j = (rng.random(len(centre)) * (d - 1)).astype(np.int64)
    j += j >= i  # a second neighbour, distinct from the first
    nb = both[:, 1]
    return np.stack([nb[start[centre] + i], centre, nb[start[centre] + j]], axis=1)


def flips(faces: np.ndarray) -> np.ndarray:
    """The two triangles of each edge's flipped diagonal: for faces (u, w, x) and (u, w, y) on the edge u-w, the
    triplets (u, x, y) and (w, x, y). The decoder's commonest false faces are these
    (training/experiments/0022-face-probability.md): the quad split the other way."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) < 2:
        return np.zeros((0, 3), np.int64)
    # each face's three sides as (edge key, opposite vertex), grouped by edge
    sides = np.concatenate([np.stack([np.minimum(f[:, a], f[:, b]), np.maximum(f[:, a], f[:, b]), f[:, c]], 1)
                            for a, b, c in ((0, 1, 2), (1, 2, 0), (0, 2, 1))])
    sides = sides[np.lexsort((sides[:, 2], sides[:, 1], sides[:, 0]))]
    same = np.all(sides[1:, :2] == sides[:-1, :2], axis=1)
    # pairs of consecutive sides on one edge (an edge of more than two faces gives each consecutive pair)
    first, second = sides[:-1][same], sides[1:][same]
    x, y = first[:, 2], second[:, 2]
    keep = x != y
    u, w, x, y = first[keep, 0], first[keep, 1], x[keep], y[keep]
    return np.concatenate([np.stack([u, x, y], 1), np.stack([w, x, y], 1)])


def crowded_faces(faces) -> np.ndarray:
    """(F,) bool: the faces with an edge that has more than two faces (a non-manifold edge)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [0, 2]]], 1), -1).reshape(-1, 2)  # (3F,2)
    _, inverse, count = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    return (count[inverse.reshape(-1)] > 2).reshape(-1, 3).any(1)


def sample_face_triplets(faces, positions, rng: np.random.Generator, knn: int = 8, knn_per_vertex: int = 2,
                         random_per_vertex: int = 2, wedge_per_vertex: int = 0):
    """All faces plus negatives: graph triangles that are not faces, nearby-vertex triplets, random ones and
    (with `wedge_per_vertex`, ours, not the paper's) wedges of the edge graph ([`wedges`]).

    Returns (triplets (T,3) int64, labels (T,) float32, kinds (T,) int8; a face is POSITIVE, or CROWDED on a
    non-manifold edge). A sampled triplet that is a face is labelled positive (and dropped as a duplicate of the
    face).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    pos = np.asarray(positions, dtype=np.float32)
    v = len(pos)
    crowded = crowded_faces(faces)
    parts = [(np.sort(faces[~crowded], axis=1), POSITIVE), (np.sort(faces[crowded], axis=1), CROWDED)]
    parts.append((graph_triangles(faces, v), HARD_GRAPH))
    if v >= 3:
        k = min(knn, v - 1)
        d = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
        np.fill_diagonal(d, np.inf)
        near = np.argsort(d, axis=1)[:, :k]  # (V,k)
        centre = np.repeat(np.arange(v), knn_per_vertex)
        a = rng.integers(0, k, size=len(centre))
        b = rng.integers(0, k, size=len(centre))
        tri = np.stack([centre, near[centre, a], near[centre, b]], axis=1)
        parts.append((tri, HARD_KNN))
        rnd = rng.integers(0, v, size=(v * random_per_vertex, 3))
        parts.append((rnd, RANDOM))
        parts.append((wedges(faces, v, wedge_per_vertex, rng), HARD_WEDGE))
    tri = np.concatenate([p for p, _ in parts])
    kinds = np.concatenate([np.full(len(p), k, dtype=np.int8) for p, k in parts])
    distinct = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri, kinds = tri[distinct], kinds[distinct]
    keys = _keys(tri, v)
    _, first = np.unique(keys, return_index=True)  # first occurrence wins: faces come first
    first.sort()
    tri, kinds, keys = tri[first], kinds[first], keys[first]
    labels = np.isin(keys, _keys(faces, v)).astype(np.float32) if len(faces) else np.zeros(len(tri), np.float32)
    return np.sort(tri, axis=1), labels, kinds


# ---- loss and metrics ---------------------------------------------------------------------------------------


def autoencoder_loss(model, batch, kl_weight: float, face_weight: float = 1.0, sample: bool = True,
                     balance: str = "groups"):
    """Returns (total, parts dict of floats) for a padded batch (see data.collate_meshes)."""
    core = model if hasattr(model, "cfg") else model.module
    mean, logvar, z = model(batch, sample=sample)
    edge, face = topology_loss(core, z, batch, balance)
    kl = kl_divergence(mean, logvar, batch["vertex_mask"])
    total = edge + face_weight * face + kl_weight * kl
    return total, {"loss": total.item(), "edge": edge.item(), "face": face.item(), "kl": kl.item()}


def topology_loss(core, z, batch, balance: str = "groups"):
    """Balanced BCE of the decoder's embeddings z (B,V,ce+cf): all vertex pairs for edges, the batch's
    triplets for faces. `core` is the (unwrapped) autoencoder, for its config and split."""
    cfg = core.cfg
    ze, zf = core.decoder.split(z)
    vm = batch["vertex_mask"]
    V = vm.shape[1]
    upper = torch.triu(torch.ones(V, V, dtype=torch.bool, device=vm.device), diagonal=1)
    pair_mask = vm.unsqueeze(-1) & vm.unsqueeze(-2) & upper
    e_logits = edge_logits(ze, cfg.interval, core.edge_threshold)
    edge = balanced_bce(e_logits, batch["adjacency"], pair_mask, balance)
    tri = batch["triplets"]  # (B,T,3)
    gather = [torch.gather(zf, 1, tri[..., i:i + 1].expand(-1, -1, zf.shape[-1])) for i in range(3)]
    f_logits = face_logits(*gather, cfg.interval, core.face_threshold)
    face = balanced_bce(f_logits, batch["triplet_labels"], batch["triplet_mask"], balance)
    return edge, face


def _counts(pred_keys: np.ndarray, true_keys: np.ndarray):
    tp = int(np.isin(pred_keys, true_keys).sum())
    return tp, len(pred_keys) - tp, len(true_keys) - tp


@torch.no_grad()
def decode_topology(ze, zf, interval: str = "spacetime", edge_threshold=None, face_threshold=None,
                    faces_per_edge: int | None = None, min_face_probability: float | None = None):
    """core's `decode_topology` for one mesh: ze (V,ce), zf (V,cf) -> edges (E,2) with u < v and a positive edge
    logit, and faces (F,3) with u < v < w: the triangles of those edges with a positive face logit, then with
    `faces_per_edge` at most that many on any edge (core's `DecodeOptions::faces_per_edge`). With
    `min_face_probability` p (core's option of that name), the triangles of the pairs with sigma(logit) > p whose
    sigma(face) * prod sigma(edge) > p instead, and the edges of those faces join the positive ones. Both in
    lexicographic order (`nonzero` and `triangles_of` emit it, and the filters keep it). A degenerate prediction
    (more than EDGE_CAP_PER_VERTEX candidate edges per vertex) gets no faces."""
    V = ze.shape[0]
    logits = edge_logits(ze.unsqueeze(0), interval, edge_threshold)[0]
    triu = torch.triu(torch.ones(V, V, dtype=torch.bool, device=ze.device), diagonal=1)
    if min_face_probability is not None and not 0 < min_face_probability < 1:
        raise ValueError(f"the minimum face probability {min_face_probability} is not strictly between 0 and 1")
    floor = 0.0 if min_face_probability is None else candidate_threshold(min_face_probability)
    upper = (logits > floor) & triu
    edges = upper.nonzero()
    if len(edges) > EDGE_CAP_PER_VERTEX * V:
        return edges[logits[edges[:, 0], edges[:, 1]] > 0], edges.new_zeros((0, 3))
    tri = triangles_of(upper)
    if len(tri):
        fl = face_logits(zf[tri[:, 0]], zf[tri[:, 1]], zf[tri[:, 2]], interval, face_threshold)
        keep = fl > 0 if min_face_probability is None else face_log_probability(tri, fl, logits) > math.log(
            min_face_probability)
        tri, fl = tri[keep], fl[keep]
        if faces_per_edge is not None:
            tri = cap_faces_per_edge(tri, fl, logits, faces_per_edge)
    if min_face_probability is not None:  # a candidate below 0 stays only as the edge of a kept face
        used = torch.zeros_like(upper)
        for a, b in ((0, 1), (1, 2), (0, 2)):
            used[tri[:, a], tri[:, b]] = True
        edges = edges[(logits[edges[:, 0], edges[:, 1]] > 0) | used[edges[:, 0], edges[:, 1]]]
    return edges, tri


def candidate_threshold(p: float) -> float:
    """core's `candidate_threshold`: the edge logit below which no edge of a face of probability > p lies
    (logit(p)), lowered a little so that rounding loses no candidate, as float32."""
    logit = math.log(p) - math.log1p(-p)
    return float(np.float32(logit - 1e-3 * (1.0 + abs(logit))))


def face_log_probability(tri, face_logit, edge_logit):
    """log sigma(face) + the log sigma of its three edges (`edge_logit` (V,V)) for faces `tri` (T,3), in float64:
    the score of core's faces-per-edge cap and of its minimum face probability."""
    u, v, w = tri[:, 0], tri[:, 1], tri[:, 2]
    ls = F.logsigmoid
    return (ls(face_logit.double()) + ls(edge_logit[u, v].double()) + ls(edge_logit[v, w].double())
            + ls(edge_logit[u, w].double()))


def ensemble_embeddings(zs: list[torch.Tensor]) -> torch.Tensor:
    """core's `ensemble_embeddings`: K embeddings (V,c) with [s, t] halves -> (V, K c) = [s_1..s_K, t_1..t_K] / sqrt(K).
    Its edge interval is the mean of the samples' edge intervals; K identical samples pool to the intervals of one."""
    if len(zs) == 1:
        return zs[0]
    h = zs[0].shape[-1] // 2
    return torch.cat([z[..., :h] for z in zs] + [z[..., h:] for z in zs], -1) / len(zs) ** 0.5


@torch.no_grad()
def topology_counts(ze, zf, faces, interval: str = "spacetime", edge_threshold=None, face_threshold=None,
                    faces_per_edge: int | None = None, min_face_probability: float | None = None):
    """One mesh: ze (V,ce), zf (V,cf), true faces (F,3) -> tp/fp/fn of edges and faces of `decode_topology`."""
    V = ze.shape[0]
    pe, tri = decode_topology(ze, zf, interval, edge_threshold, face_threshold, faces_per_edge, min_face_probability)
    pe = pe.cpu().numpy()
    true_e = unique_edges(faces)
    etp, efp, efn = _counts(pe[:, 0] * V + pe[:, 1], true_e[:, 0] * V + true_e[:, 1])
    ftp, ffp, ffn = _counts(_keys(tri.cpu().numpy(), V), _keys(np.asarray(faces).reshape(-1, 3), V))
    return {"edge_tp": etp, "edge_fp": efp, "edge_fn": efn, "face_tp": ftp, "face_fp": ffp, "face_fn": ffn}


def cap_faces_per_edge(tri, face_logit, edge_logit, cap: int):
    """The faces of `tri` (T,3) kept by core's greedy pass, in their order: in descending log sigma(face) + the log sigma of its three
    edges (`edge_logit` (V,V)), a face is accepted while each of its edges has fewer than `cap` faces."""
    score = face_log_probability(tri, face_logit, edge_logit)
    order = torch.sort(-score, stable=True).indices.tolist()  # ties: the earlier face first
    t = tri.tolist()
    count: dict[tuple[int, int], int] = {}
    kept = []
    for i in order:
        a, b, c = t[i]
        edges = ((a, b), (b, c), (a, c))
        if all(count.get(e, 0) < cap for e in edges):
            for e in edges:
                count[e] = count.get(e, 0) + 1
            kept.append(i)
    return tri[sorted(kept)]


def f1_from_counts(c: dict) -> dict:
    out = {}
    for k in ("edge", "face"):
        tp, fp, fn = c[f"{k}_tp"], c[f"{k}_fp"], c[f"{k}_fn"]
        # as core's `metrics::compare_topology` (tests/golden/metrics.json): 1 for nothing against nothing, else 0
        # over an empty set
        p = tp / (tp + fp) if tp + fp else (1.0 if fn == 0 else 0.0)
        r = tp / (tp + fn) if tp + fn else (1.0 if fp == 0 else 0.0)
        out[f"{k}_precision"], out[f"{k}_recall"] = p, r
        out[f"{k}_f1"] = 2 * p * r / (p + r) if p + r else 0.0
    return out
