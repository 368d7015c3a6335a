"""Small numpy helpers shared by the baselines and the renders."""

from __future__ import annotations

import numpy as np

# Ball-pivoting radii as multiples of the mean nearest-neighbour distance.
BALL_RADIUS_FACTORS: tuple[float, ...] = (1.5, 3.0, 6.0)


def normalization(positions: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and scale of DESIGN.md's normalization.

    The bounding-box centre goes to the origin and the longest side spans
    [-1, 1]: `normalized = (p - centre) * scale`.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"positions must be a non-empty [N, 3] array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("positions hold NaN or infinite values")
    lo, hi = p.min(axis=0), p.max(axis=0)
    extent = float((hi - lo).max())
    if extent <= 0.0:
        raise ValueError("all positions coincide; there is no bounding box to normalize")
    return (lo + hi) / 2.0, 2.0 / extent


def normalize(positions: np.ndarray) -> np.ndarray:
    """`positions` in the normalized frame (float64)."""
    centre, scale = normalization(positions)
    return (np.asarray(positions, dtype=np.float64) - centre) * scale


def ball_radii(nn_distances: np.ndarray, factors: tuple[float, ...] = BALL_RADIUS_FACTORS) -> list[float]:
    """Ball-pivoting radii: each factor times the mean nearest-neighbour distance."""
    d = np.asarray(nn_distances, dtype=np.float64)
    d = d[np.isfinite(d)]
    if len(d) == 0:
        raise ValueError("no nearest-neighbour distances (fewer than 2 points?)")
    mean = float(d.mean())
    if mean <= 0.0:
        raise ValueError("the points all coincide (mean nearest-neighbour distance is 0)")
    return [f * mean for f in factors]


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals from the stored winding; zero for degenerate faces."""
    p = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)
