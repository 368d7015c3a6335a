"""The pipeline-like training meshes (predictor/remesh.py): farthest point vertices and, as their faces, the dual of
their cells on the true surface."""

import numpy as np
from scipy.spatial import ConvexHull

from nexus_training.predictor.remesh import dual_faces, farthest_vertices, remeshed, sample_faces
from shardwriter import icosphere


def edge_face_counts(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]]), 1)
    return np.unique(e, axis=0, return_counts=True)[1]


def sphere_points(count, seed=0):
    p = np.random.default_rng(seed).standard_normal((count, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def test_farthest_vertices_spread_evenly_and_sit_on_cell_centres():
    p = sphere_points(3000) * 0.9
    v = farthest_vertices(p, 200)
    assert 190 <= len(v) <= 200  # cells hold at most one each at depth 9 here; merged duplicates only
    gap = np.sort(np.linalg.norm(v[:, None] - v[None], axis=-1), 1)[:, 1]
    assert gap.max() < 3 * gap.min()  # even: no vertex far from all others, none on top of another
    cells = (v + 1) / 2 * 512 - 0.5
    assert np.allclose(cells, np.round(cells), atol=1e-3)


def test_the_dual_of_a_sphere_is_nearly_its_closed_delaunay_triangulation():
    v, f = icosphere(3)
    verts = farthest_vertices(sphere_points(4000) * 0.9, 300)
    faces = dual_faces(verts, verts, v * 0.9, f, np.random.default_rng(0))
    counts = edge_face_counts(faces)
    assert counts.max() <= 2
    assert (counts == 1).mean() < 0.05  # closed but for a few holes
    V = len(verts)
    hull = np.sort(ConvexHull(verts).simplices, 1)
    hit = np.isin((faces[:, 0] * V + faces[:, 1]) * V + faces[:, 2], (hull[:, 0] * V + hull[:, 1]) * V + hull[:, 2])
    assert hit.mean() > 0.8 and abs(len(faces) - len(hull)) < 0.1 * len(hull)


def test_the_two_sides_of_a_thin_plate_are_not_joined():
    # a closed box 1.6 x 1.6 x 0.04: its two large sides are 0.04 apart, far below the spacing of its vertices
    corners = np.array([[x, y, z] for x in (-0.8, 0.8) for y in (-0.8, 0.8) for z in (-0.02, 0.02)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    rng = np.random.default_rng(1)
    p, n = sample_faces(corners, faces, 8000, rng)
    mesh = {"id": "val/plate", "positions": corners, "faces": faces,
            "points": np.concatenate([p, n], 1).astype(np.float32)}
    verts = farthest_vertices(p, 300)
    normals = n[np.linalg.norm(verts[:, None] - p[None], axis=-1).argmin(1)]
    dual = dual_faces(verts, normals, corners, faces, rng)
    z = verts[:, 2]
    top, bottom = z > 0.01, z < -0.01
    e = np.concatenate([dual[:, [0, 1]], dual[:, [1, 2]], dual[:, [0, 2]]])
    inner = (np.abs(verts[e, :2]).max(-1) < 0.6).all(1)  # away from the rim, where the sides do meet
    assert top.sum() > 100 and bottom.sum() > 100 and inner.sum() > 300
    assert not ((top[e[:, 0]] & bottom[e[:, 1]]) | (bottom[e[:, 0]] & top[e[:, 1]]))[inner].any()
    # `remeshed` makes faces / 2 vertices (here 6) from the mesh's own points
    assert len(remeshed(mesh, rng)["positions"]) == 6
