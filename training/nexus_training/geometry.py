"""Quantization, Morton codes and octree levels in numpy, bit-exact with `nexus-core`.

Used by the golden-vector parity tests; the shards already carry quantized
cells, so training itself never re-quantizes.
"""

from __future__ import annotations

import numpy as np


def quantize_points(points: np.ndarray, depth: int) -> np.ndarray:
    """float32 [N,3] in [-1,1] -> int64 cells [N,3]: clamp(floor((x+1)/2*2^D), 0, 2^D-1) in float64."""
    x = np.asarray(points, dtype=np.float32).astype(np.float64)
    q = np.floor((x + 1.0) * 0.5 * float(2**depth))
    return np.clip(q, 0, 2**depth - 1).astype(np.int64)


def cell_centres(cells: np.ndarray, depth: int) -> np.ndarray:
    """int cells [N,3] -> float32 centres ((q+0.5)/2^D)*2-1, computed in float64."""
    q = np.asarray(cells, dtype=np.float64)
    return (((q + 0.5) / float(2**depth)) * 2.0 - 1.0).astype(np.float32)


def _spread3(v: np.ndarray) -> np.ndarray:
    """Inserts two zero bits between the bits of each (up to 21-bit) value."""
    x = v.astype(np.uint64) & np.uint64(0x1FFFFF)
    x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
    return x


def morton_encode(cells: np.ndarray) -> np.ndarray:
    """int cells [N,3] -> uint64 Morton codes, x the most significant bit of each triple."""
    c = np.asarray(cells, dtype=np.int64)
    return (_spread3(c[:, 0]) << np.uint64(2)) | (_spread3(c[:, 1]) << np.uint64(1)) | _spread3(c[:, 2])


def dedup_faces(faces: np.ndarray) -> np.ndarray:
    """Keeps faces with three distinct indices whose vertex set was not seen before, in order."""
    seen: set[tuple[int, int, int]] = set()
    kept = []
    for f in np.asarray(faces, dtype=np.int64).reshape(-1, 3):
        a, b, c = (int(i) for i in f)
        if a == b or b == c or a == c:
            continue
        key = tuple(sorted((a, b, c)))
        if key in seen:
            continue
        seen.add(key)
        kept.append((a, b, c))
    return np.asarray(kept, dtype=np.int64).reshape(-1, 3)


def quantize_mesh(points: np.ndarray, faces: np.ndarray, depth: int):
    """Mirrors core `quantize_mesh`: unique cells in Morton order, vertex map, remapped deduplicated faces.

    Returns (cells [U,3] int64, morton [U] uint64, vertex_map [N] int64, faces [F',3] int64).
    """
    q = quantize_points(points, depth)
    codes = morton_encode(q)
    unique, first, inverse = np.unique(codes, return_index=True, return_inverse=True)
    cells = q[first]
    vertex_map = inverse.reshape(-1).astype(np.int64)
    qfaces = dedup_faces(vertex_map[np.asarray(faces, dtype=np.int64).reshape(-1, 3)])
    return cells, unique, vertex_map, qfaces


def octree_levels(cells: np.ndarray, depth: int) -> list[list[int]]:
    """Occupancy bytes per level d = 0..D-1 (nodes in Morton order, bit k = 4*bx + 2*by + bz of the child)."""
    c = np.asarray(cells, dtype=np.int64)
    levels = []
    for d in range(depth):
        child = c >> (depth - d - 1)  # coordinates at level d+1
        parent = child >> 1
        k = 4 * (child[:, 0] & 1) + 2 * (child[:, 1] & 1) + (child[:, 2] & 1)
        pcode = morton_encode(parent)
        order = np.unique(pcode)
        byte = {int(p): 0 for p in order}
        for p, bit in zip(pcode.tolist(), k.tolist()):
            byte[p] |= 1 << bit
        levels.append([byte[int(p)] for p in order])
    return levels


def node_centres(nodes: np.ndarray, level: int) -> np.ndarray:
    """Integer node coordinates [N,3] of `level` -> float32 centres in [-1,1]^3, like core `node_centre`."""
    if level == 0:
        return np.zeros((len(nodes), 3), np.float32)
    return cell_centres(nodes, level)


def level_tokens(cells: np.ndarray, depth: int, level: int):
    """The vertex model's tokens for creating `level` (1..=D), like core `Octree::level_tokens`.

    `cells` [V,3] are the quantized cells at depth D. Returns (parents [N,3] int64, the nodes of
    level-1 in Morton order, occupancy [N] uint8 with bit k = 4*bx + 2*by + bz of each occupied child).
    """
    if not 1 <= level <= depth:
        raise ValueError(f"level {level} outside 1..={depth}")
    children = np.unique(morton_encode(np.asarray(cells, np.int64) >> (depth - level)))  # Morton order
    parent_codes, inverse = np.unique(children >> np.uint64(3), return_inverse=True)
    occupancy = np.zeros(len(parent_codes), np.uint8)
    np.bitwise_or.at(occupancy, inverse.reshape(-1), (np.uint8(1) << (children & np.uint64(7)).astype(np.uint8)))
    return morton_decode(parent_codes), occupancy


def _compact3(x: np.ndarray) -> np.ndarray:
    """Inverse of `_spread3`: keeps every third bit."""
    x = x.astype(np.uint64) & np.uint64(0x1249249249249249)
    x = (x | (x >> np.uint64(2))) & np.uint64(0x10C30C30C30C30C3)
    x = (x | (x >> np.uint64(4))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x >> np.uint64(8))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x >> np.uint64(16))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x >> np.uint64(32))) & np.uint64(0x1FFFFF)
    return x.astype(np.int64)


def morton_decode(codes: np.ndarray) -> np.ndarray:
    """uint64 Morton codes -> int64 cells [N,3] (inverse of `morton_encode`)."""
    c = np.asarray(codes, dtype=np.uint64)
    return np.stack([_compact3(c >> np.uint64(2)), _compact3(c >> np.uint64(1)), _compact3(c)], axis=-1)


def child_cells(parents: np.ndarray, occupancy: np.ndarray) -> np.ndarray:
    """Parents [N,3] and their occupancy bytes -> the occupied children [K,3] in Morton order."""
    p = np.asarray(parents, np.int64)
    bits = (np.asarray(occupancy, np.uint8)[:, None] >> np.arange(8, dtype=np.uint8)) & 1  # (N,8)
    n, k = np.nonzero(bits)
    offs = np.stack([(k >> 2) & 1, (k >> 1) & 1, k & 1], axis=-1)
    return 2 * p[n] + offs


def child_distances(parents: np.ndarray, level: int, points: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """For each node of level-1 (`parents` [N,3]) and each child bit k, the distance from the child's centre
    at `level` to the nearest of `points` [P,3], in units of the child's cell side 2 / 2^level; [N,8] float32.

    The vertex denoiser's local input `near`, like core `occupancy::child_distances`: distances in float64 from
    the float32 centres and points, rounded to float32 once.
    """
    kids = child_cells(parents, np.full(len(parents), 0xFF, np.uint8))  # bit order within each parent
    centres = cell_centres(kids, level).astype(np.float64)
    pts = np.asarray(points, np.float32).astype(np.float64)
    p2 = (pts ** 2).sum(1)
    best = np.empty(len(centres), np.float64)
    for i in range(0, len(centres), chunk):
        c = centres[i:i + chunk]
        d2 = (c ** 2).sum(1)[:, None] + p2[None] - 2.0 * c @ pts.T  # float64: no cancellation at these scales
        best[i:i + chunk] = np.maximum(d2.min(1), 0.0)
    return (np.sqrt(best) * (2.0 ** level / 2.0)).astype(np.float32).reshape(len(parents), 8)


def farthest_point_sampling(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices of `count` points by FPS, like `nexus_core::sample::farthest_point_sampling`.

    Squared distances in float64 from the float32 coordinates; the first index is `start`;
    ties go to the lowest index; chosen points are never chosen again (even duplicates).
    """
    p = np.asarray(points, dtype=np.float32).astype(np.float64)[:, :3]
    count = min(count, len(p))
    chosen = np.empty(count, np.int64)
    min_d2 = np.full(len(p), np.inf)
    nxt = start
    for i in range(count):
        chosen[i] = nxt
        min_d2[nxt] = -1.0
        d = p - p[nxt]
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        live = min_d2 >= 0.0
        min_d2[live] = np.minimum(min_d2[live], d2[live])
        nxt = int(np.argmax(min_d2))  # first maximum = lowest index
    return chosen
