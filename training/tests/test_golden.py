"""Parity with nexus-core through tests/golden/*.json (DESIGN.md section 3)."""

import json

import numpy as np
import pytest
import torch

from conftest import GOLDEN
from nexus_training.data import symmetry_matrices
from nexus_training.geometry import cell_centres, morton_encode, octree_levels, quantize_mesh, quantize_points
from nexus_training.losses import (
    decode_topology,
    edge_interval,
    ensemble_embeddings,
    f1_from_counts,
    face_interval,
    pairwise_edge_interval,
    triangles_of,
)
from nexus_training.vertex.sample import nearest_distances, vertex_metrics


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


def test_decoding_matches_core_exactly():
    g = load("decoding")
    ze = torch.tensor(g["edge_embeddings"], dtype=torch.float32)
    zf = torch.tensor(g["face_embeddings"], dtype=torch.float32)
    n = len(ze)
    # the file's margin: no interval within 1e-3 of the threshold, so float order cannot flip a set
    upper = torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
    logits = pairwise_edge_interval(ze[None])[0]
    assert logits[upper].abs().min() >= 1e-3
    tri = triangles_of((logits > 0) & upper)
    assert face_interval(zf[tri[:, 0]], zf[tri[:, 1]], zf[tri[:, 2]]).abs().min() >= 1e-3

    edges, faces = decode_topology(ze, zf)
    assert sorted(map(tuple, edges.tolist())) == sorted(map(tuple, g["edges"]))
    assert sorted(map(tuple, faces.tolist())) == sorted(map(tuple, g["faces"]))
    assert len(g["faces"]) < len(tri), "some triangles are rejected"
    # and the greedy order of the cap is not up to rounding: its scores are apart
    f = faces.long()
    ls = torch.nn.functional.logsigmoid
    score = ls(face_interval(zf[f[:, 0]], zf[f[:, 1]], zf[f[:, 2]]).double())
    for a, b in ((0, 1), (1, 2), (0, 2)):
        score = score + ls(logits[f[:, a], f[:, b]].double())
    assert torch.diff(torch.sort(score).values).min() >= 1e-4
    _, capped = decode_topology(ze, zf, faces_per_edge=2)
    assert sorted(map(tuple, capped.tolist())) == sorted(map(tuple, g["faces_capped"]))
    assert len(g["faces_capped"]) < len(g["faces"]), "the cap removes faces"
    # by probability: faces whose edge is missed come back, with that edge
    edges_p, faces_p = decode_topology(ze, zf, min_face_probability=1 / 16)
    assert sorted(map(tuple, edges_p.tolist())) == sorted(map(tuple, g["edges_probable"]))
    assert sorted(map(tuple, faces_p.tolist())) == sorted(map(tuple, g["faces_probable"]))
    assert set(map(tuple, g["faces"])) < set(map(tuple, g["faces_probable"]))
    for bad in (0.0, 1.0, float("nan")):
        with pytest.raises(ValueError, match="strictly between 0 and 1"):
            decode_topology(ze, zf, min_face_probability=bad)


def test_yaw_symmetries_match_core_exactly():
    g = load("symmetries")
    p = np.asarray(g["points"], np.float32)
    mats = symmetry_matrices("yaw8")
    assert len(mats) == len(g["images"]) == 8
    for m, want in zip(mats, g["images"]):
        np.testing.assert_array_equal(p @ m.T, np.asarray(want, np.float32))


def test_predictor_features_match_core():
    """nexus-core's topology::features mirrors mesh_features, which the model was trained on: the same inputs give
    the same neighbours, mask and colours exactly, and the same floats within the file's tolerance."""
    from nexus_training.predictor.features import mesh_features

    g = load("predictor_features")
    tol = g["tolerance"]
    ties = 0
    for case in g["cases"]:
        x = np.asarray(case["input"]["positions"], np.float32)
        pts = np.concatenate([np.asarray(case["input"][k], np.float32).reshape(-1, 3) for k in ("points", "normals")],
                             1)
        f = mesh_features(x, pts, case["neighbours"], case["surface"])
        want = case["features"]
        name = case["name"]
        for key in ("neighbours", "neighbour_mask", "colour"):
            assert np.array_equal(f[key], np.asarray(want[key], f[key].dtype)), (name, key)
        got = dict(f, positions=(x / f["spacing"]).astype(np.float32))  # the model reads positions in spacings
        for key in ("positions", "scale", "pair", "surface", "spacing"):
            w = np.asarray(want[key], np.float32)
            assert np.shape(got[key]) == w.shape, (name, key)
            assert _close(got[key], w, tol), (name, key, np.abs(np.asarray(got[key], np.float64) - w).max())
        # the main case pins the tie order: exactly equal distances among the first neighbours
        d = np.linalg.norm(x.astype(np.float64)[f["neighbours"]] - x.astype(np.float64)[:, None], axis=-1)
        ties += int(((np.diff(d[:, 1:], axis=1) == 0) & f["neighbour_mask"][:, 2:]).sum())
    assert ties > 50, ties


def test_ensemble_pooling_matches_core():
    g = load("ensemble")
    tol = g["tolerance"]
    zs = [torch.tensor(z, dtype=torch.float32) for z in g["samples"]]
    assert len(zs) > 1
    pooled = ensemble_embeddings(zs)
    assert pooled.shape == np.shape(g["pooled"])
    assert _close(pooled.numpy(), g["pooled"], tol)
    assert _close(ensemble_embeddings(zs[:1]).numpy(), g["pooled_one"], tol)


def test_topology_scores_match_core_on_every_empty_set():
    """f1_from_counts of core's counts gives core's `compare_topology` scores, empty predictions and truths included."""
    g = load("metrics")
    tol = g["tolerance"]
    names = set()
    for case in g["topology"]:
        got = f1_from_counts(case["counts"])
        assert set(got) == set(case["scores"]), case["name"]
        for key, want in case["scores"].items():
            assert _close(got[key], want, tol), (case["name"], key, got[key], want)
        names.add(case["name"])
    assert {"empty prediction", "empty truth", "both empty"} <= names


def test_chamfer_and_vertex_cd_match_core():
    g = load("metrics")
    tol = g["tolerance"]
    for case in g["chamfer"]:
        a, b = np.asarray(case["a"], np.float32), np.asarray(case["b"], np.float32)
        d_ab, d_ba = nearest_distances(a, b), nearest_distances(b, a)
        got = {"mean_ab": d_ab.mean(), "mean_ba": d_ba.mean(), "max_ab": d_ab.max(), "max_ba": d_ba.max(),
               "chamfer": (d_ab.mean() + d_ba.mean()) / 2, "hausdorff": max(d_ab.max(), d_ba.max())}
        for key, value in got.items():
            assert _close(value, case[key], tol), (case["name"], key, value, case[key])
    c = g["cells"]
    m = vertex_metrics(np.asarray(c["gen_cells"]), np.asarray(c["true_cells"]), c["depth"])
    assert _close(m["vertex_cd"], c["chamfer"], tol), (m["vertex_cd"], c["chamfer"])
