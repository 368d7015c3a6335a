"""Coarse-to-fine vertex sampling (Euler per level, the consistency rule) and the vertex metrics.

Level d = 1..D: the tokens are the occupied nodes of level d-1 (the root first), the model turns
noise into 8 analog child bits per token, bits > 0 are occupied, and a token with no positive bit
keeps its largest one (DESIGN.md); or, with the "budget" selection, the expected number of the likeliest
children is kept, at most the face budget's vertices. The children, in Morton order, are the next
level's tokens.
"""

from __future__ import annotations

import numpy as np
import torch

from ..geometry import cell_centres, child_cells, child_distances, node_centres


def euler_bits(denoiser, cond, level: int, parents: torch.Tensor, near: torch.Tensor, faces: float, steps: int,
               generator: torch.Generator | None = None, noise: torch.Tensor | None = None) -> torch.Tensor:
    """Integrates the velocity from t=1 (noise) to t=0 for one level; parents (N,3), near (N,8) -> bits (N,8)."""
    x = noise if noise is not None else torch.randn(len(parents), 8, generator=generator)
    lv = torch.tensor([level], dtype=torch.int64)
    fc = torch.tensor([faces], dtype=torch.float32)
    for i in range(steps):
        t = torch.tensor([1.0 - i / steps])
        v = denoiser(x[None], t, lv, parents[None], near[None], cond, fc)[0]
        x = x - v / steps
    return x


SELECTIONS = ("threshold", "budget")


def budget_vertices(faces: float) -> int:
    """The vertex count of a face budget (F = 2V on a closed mesh), at least 1 (engine `vertex::budget_vertices`)."""
    return max(1, int(faces) // 2)


def largest_child(bits: np.ndarray) -> np.ndarray:
    """(N,8) -> (N,) index of each row's largest value: the first on ties, NaN smallest (as core)."""
    return np.argmax(np.nan_to_num(np.asarray(bits, np.float32), nan=-np.inf), axis=1)


def budget_mask(bits: np.ndarray, max_nodes: int) -> np.ndarray:
    """Analog bits (N,8) -> bool (N,8): each row's largest child, then the K - N largest others, with
    K = min(round(sum p), max_nodes), p = (bits + 1) / 2 clipped to [0,1] (core `occupancy_expected_count`).

    One Euler step returns about E[bits] = 2p - 1, so `bits > 0` keeps only children with p > 1/2 and
    undershoots; the expected count overshoots as errors compound over levels, and no level needs more
    nodes than the vertices asked for (`max_nodes`).
    """
    b = np.asarray(bits, np.float32)
    n = len(b)
    k = min(int(np.floor(np.nansum(np.clip((b + 1.0) / 2.0, 0.0, 1.0), dtype=np.float64) + 0.5)), max_nodes)
    on = np.zeros(b.shape, bool)
    on[np.arange(n), largest_child(b)] = True
    flat = b.reshape(-1)
    rest = np.nonzero(~on.reshape(-1) & ~np.isnan(flat))[0]
    rest = rest[np.argsort(-flat[rest], kind="stable")]
    on.reshape(-1)[rest[:max(0, k - n)]] = True
    return on


def consistent_occupancy(bits: torch.Tensor, selection: str = "threshold", max_nodes: int = 0) -> np.ndarray:
    """Analog bits (N,8) -> occupancy bytes (N,): bit k set where bits[:,k] > 0, an empty row keeping its
    largest child; or, `selection="budget"`, `budget_mask(bits, max_nodes)`."""
    if selection not in SELECTIONS:
        raise ValueError(f"unknown selection {selection!r}; known: {SELECTIONS}")
    b = bits.cpu().numpy()
    if selection == "budget":
        on = budget_mask(b, max_nodes)
    else:
        on = b > 0
        empty = np.nonzero(~on.any(1))[0]
        on[empty, largest_child(b[empty])] = True
    return (on.astype(np.uint8) << np.arange(8, dtype=np.uint8)).sum(1).astype(np.uint8)


@torch.no_grad()
def generate_cells(model, points: np.ndarray, queries: np.ndarray, faces: float, steps: int, depth: int,
                   seed: int = 0, max_tokens: int = 50000, on_level=None, selection: str = "threshold",
                   near_cloud: np.ndarray | None = None):
    """Grows the octree from the root; returns (cells at depth D in Morton order (K,3), tokens per level).

    `near` measures to `near_cloud` (K,3) when given (`data.near_cloud`), else to the condition points.

    Stops early (returning the cells reached, scaled to depth D) if a level would exceed `max_tokens`.
    `on_level()` is called after each level (timing).
    """
    g = torch.Generator().manual_seed(seed)
    cond = model.encoder(torch.from_numpy(points)[None], torch.from_numpy(queries)[None])
    cloud = points[:, :3] if near_cloud is None else near_cloud
    nodes = np.zeros((1, 3), np.int64)
    counts = []
    for level in range(1, depth + 1):
        counts.append(len(nodes))
        parents = torch.from_numpy(node_centres(nodes, level - 1))
        near = torch.from_numpy(child_distances(nodes, level, cloud))
        bits = euler_bits(model.denoiser, cond, level, parents, near, faces, steps, g)
        nodes = child_cells(nodes, consistent_occupancy(bits, selection, budget_vertices(faces)))
        if on_level is not None:
            on_level()
        if len(nodes) > max_tokens and level < depth:
            return nodes << (depth - level), counts
    return nodes, counts


def nearest_distances(a: np.ndarray, b: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """For each row of a (n,3), the Euclidean distance to the nearest row of b (m,3), in float64."""
    ta, tb = torch.from_numpy(np.asarray(a, np.float64)), torch.from_numpy(np.asarray(b, np.float64))
    return torch.cat([torch.cdist(ta[i:i + chunk], tb).min(1).values for i in range(0, len(ta), chunk)]).numpy()


def vertex_metrics(cells: np.ndarray, true_cells: np.ndarray, depth: int) -> dict:
    """Chamfer (as core `chamfer_distance`: mean of the two directed means, not squared) between cell centres,
    count ratio, and the shares of generated cells on a true cell / within one cell (Chebyshev <= 1)."""
    gen, true = cell_centres(cells, depth), cell_centres(true_cells, depth)
    d_gt, d_tg = nearest_distances(gen, true), nearest_distances(true, gen)
    cheb = nearest_chebyshev(cells, true_cells)
    return {"vertices": int(len(cells)), "true_vertices": int(len(true_cells)),
            "vertex_cd": float((d_gt.mean() + d_tg.mean()) / 2), "count_ratio": len(cells) / len(true_cells),
            "exact_share": float((cheb == 0).mean()), "within_one_cell": float((cheb <= 1).mean()),
            "recall_within_one_cell": float((nearest_chebyshev(true_cells, cells) <= 1).mean())}


def nearest_chebyshev(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each integer cell of a, the Chebyshev distance to the nearest cell of b."""
    chunk = max(1, 4_000_000 // max(1, len(b)))
    ta, tb = torch.from_numpy(np.asarray(a, np.int64)), torch.from_numpy(np.asarray(b, np.int64))
    out = [(ta[i:i + chunk, None, :] - tb[None]).abs().amax(-1).amin(1) for i in range(0, len(ta), chunk)]
    return torch.cat(out).numpy()
