"""Parity with nexus-core through tests/golden/*.json (DESIGN.md section 3)."""

import json

import numpy as np
import torch

from conftest import GOLDEN
from nexus_training.geometry import cell_centres, morton_encode, octree_levels, quantize_mesh, quantize_points
from nexus_training.losses import edge_interval, face_interval, pairwise_edge_interval


def load(name):
    return json.loads((GOLDEN / f"{name}.json").read_text())


def test_quantization_cells_and_centres_exact():
    g = load("quantization")
    pts = np.array(g["points"], dtype=np.float32)
    for case in g["cases"]:
        d = case["depth"]
        cells = quantize_points(pts, d)
        assert np.array_equal(cells, np.array(case["cells"], dtype=np.int64)), d
        assert np.array_equal(cell_centres(cells, d), np.array(case["centres"], dtype=np.float32)), d


def test_octree_cells_morton_map_faces_levels_exact():
    g = load("octree")
    cells, morton, vmap, faces = quantize_mesh(np.array(g["points"], np.float32), np.array(g["faces"]), g["depth"])
    assert np.array_equal(cells, np.array(g["cells"]))
    assert np.array_equal(morton, np.array(g["morton"], dtype=np.uint64))
    assert np.array_equal(morton_encode(cells), morton)
    assert np.array_equal(vmap, np.array(g["vertex_map"]))
    assert np.array_equal(faces, np.array(g["quantized_faces"]).reshape(-1, 3))
    assert octree_levels(cells, g["depth"]) == g["levels"]


def test_morton_is_x_major_by_hand():
    # x bit is the most significant of each triple: (1,0,0) -> 0b100, (0,1,0) -> 0b010, (1,1,1) at bit 1 -> 0b111000
    codes = morton_encode(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 2, 2]]))
    assert codes.tolist() == [4, 2, 1, 56]


def _close(got, want, tol):
    want = np.asarray(want, dtype=np.float64)
    return np.all(np.abs(np.asarray(got, np.float64) - want) <= tol["absolute"] + tol["relative"] * np.abs(want))


def test_intervals_within_tolerance():
    g = load("intervals")
    z = torch.tensor(g["embeddings"], dtype=torch.float32)
    tol = g["tolerance"]
    e = np.array(g["edges"])
    u, v = e[:, 0].astype(int), e[:, 1].astype(int)
    assert _close(edge_interval(z[u], z[v]).numpy(), e[:, 2], tol)
    assert _close(pairwise_edge_interval(z[None])[0][u, v].numpy(), e[:, 2], tol)
    f = np.array(g["faces"])
    a, b, c = (f[:, i].astype(int) for i in range(3))
    assert _close(face_interval(z[a], z[b], z[c]).numpy(), f[:, 3], tol)
    # symmetric in u, v, w
    assert _close(face_interval(z[c], z[a], z[b]).numpy(), f[:, 3], tol)
