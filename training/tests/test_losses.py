import math

import numpy as np
import pytest
import torch

from nexus_training.losses import (HARD_GRAPH, HARD_KNN, HARD_WEDGE, POSITIVE, RANDOM, balanced_bce,
                                   edge_interval, ensemble_embeddings, face_interval, flips, graph_triangles,
                                   sample_face_triplets, topology_counts, f1_from_counts, unique_edges)
from shardwriter import icosphere


def bce(x, y):
    return math.log1p(math.exp(-x)) if y else math.log1p(math.exp(x))


def test_balanced_bce_averages_group_means():
    logits = torch.tensor([2.0, 1.0, -1.0, -3.0, 0.5, -0.5])
    labels = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    # TP: 2, 1; TN: -1, -3; FP: 0.5; FN: -0.5
    groups = [[bce(2, 1), bce(1, 1)], [bce(-1, 0), bce(-3, 0)], [bce(0.5, 0)], [bce(-0.5, 1)]]
    want = sum(sum(g) / len(g) for g in groups) / 4
    assert abs(balanced_bce(logits, labels).item() - want) < 1e-6


def test_balanced_bce_skips_empty_groups_and_masked_entries():
    logits = torch.tensor([2.0, -1.0, 5.0])
    labels = torch.tensor([1.0, 0.0, 0.0])
    mask = torch.tensor([True, True, False])  # the FP entry is padding
    want = (bce(2, 1) + bce(-1, 0)) / 2
    assert abs(balanced_bce(logits, labels, mask).item() - want) < 1e-6


def test_balance_by_label_and_none():
    logits = torch.tensor([2.0, 1.0, -1.0, -3.0, 0.5, -0.5])
    labels = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    each = [bce(x, y) for x, y in zip(logits.tolist(), labels.tolist())]
    positives = [e for e, y in zip(each, labels.tolist()) if y]
    negatives = [e for e, y in zip(each, labels.tolist()) if not y]
    want = (sum(positives) / len(positives) + sum(negatives) / len(negatives)) / 2
    assert abs(balanced_bce(logits, labels, balance="label").item() - want) < 1e-6
    assert abs(balanced_bce(logits, labels, balance="none").item() - sum(each) / len(each)) < 1e-6
    with pytest.raises(ValueError, match="unknown balance"):
        balanced_bce(logits, labels, balance="focal")


def test_graph_triangles_of_a_fan_include_the_non_face():
    # square 0-1-2-3 split by diagonal 0-2, plus the face (0,1,3)? no: faces (0,1,2), (0,2,3), (0,3,1) make
    # a closed fan whose edge graph has triangle (1,2,3)? edges 1-2, 2-3, 1-3: yes, and it is not a face.
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]])
    tri = {tuple(t) for t in graph_triangles(faces, 4).tolist()}
    assert tri == {(0, 1, 2), (0, 2, 3), (0, 1, 3), (1, 2, 3)}


def test_face_triplets_have_all_positives_and_hard_negatives():
    v, f = icosphere(1)
    rng = np.random.default_rng(0)
    tri, labels, kinds = sample_face_triplets(f, v, rng)
    keys = {tuple(sorted(t)) for t in f.tolist()}
    got = {tuple(t) for t, lbl in zip(tri.tolist(), labels) if lbl == 1}
    assert got == keys  # every face exactly once, labelled 1
    assert len(set(map(tuple, tri.tolist()))) == len(tri)  # no duplicates
    assert (kinds == HARD_KNN).sum() > 0 and (kinds == RANDOM).sum() > 0
    assert np.all(labels[kinds == POSITIVE] == 1)
    # the icosphere has no non-face graph triangle; a fan does
    fan = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]])
    tri, labels, kinds = sample_face_triplets(fan, np.eye(4, 3, dtype=np.float32), rng)
    hard = [tuple(t) for t, k in zip(tri.tolist(), kinds) if k == HARD_GRAPH]
    assert hard == [(1, 2, 3)] and labels[kinds == HARD_GRAPH].tolist() == [0.0]


def test_nearby_triplets_are_made_of_nearest_neighbours():
    v, f = icosphere(2)
    tri, _, kinds = sample_face_triplets(f, v, np.random.default_rng(1), knn=8)
    d = ((v[:, None] - v[None]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    near = [set(np.argsort(row)[:8].tolist()) for row in d]  # brute force, independent of the sampler
    knn = tri[kinds == HARD_KNN]
    assert len(knn) > 0
    for a, b, c in knn.tolist():
        # some vertex of the triplet (the centre) has the other two among its 8 nearest
        assert any({y, z} <= near[x] for x, y, z in ((a, b, c), (b, a, c), (c, a, b)))


def test_flips_are_the_other_split_of_each_quad():
    v, f = icosphere(2)
    edges = {tuple(e) for e in unique_edges(f).tolist()}
    faces = {tuple(sorted(t)) for t in f.tolist()}
    flip = {tuple(t) for t in np.sort(flips(f), 1).tolist()}
    # a closed manifold: every edge has two faces, each giving two flipped triangles (shared by neighbours)
    assert len(flip) > len(edges)
    for a, b, c in flip:
        pairs = [(a, b) in edges, (b, c) in edges, (a, c) in edges]
        assert sum(pairs) == 2 and (a, b, c) not in faces
    # by hand: the quad 0-1-2-3 split by 0-2 flips to the split by 1-3
    assert sorted(map(tuple, np.sort(flips(np.array([[0, 1, 2], [0, 2, 3]])), 1).tolist())) == [(0, 1, 3), (1, 2, 3)]


def test_wedge_triplets_have_two_true_edges_and_are_labelled():
    v, f = icosphere(2)
    edges = {tuple(e) for e in unique_edges(f).tolist()}
    faces = {tuple(sorted(t)) for t in f.tolist()}
    tri, labels, kinds = sample_face_triplets(f, v, np.random.default_rng(2), wedge_per_vertex=3)
    wedge = tri[kinds == HARD_WEDGE]
    assert len(wedge) > len(v)  # 3 per vertex, less the faces and repeats among them
    for t, lbl in zip(tri.tolist(), labels):
        assert lbl == (tuple(t) in faces)
    for a, b, c in wedge.tolist():
        pairs = [(a, b) in edges, (b, c) in edges, (a, c) in edges]
        assert sum(pairs) >= 2 and (a, b, c) not in faces  # a face drawn as a wedge stays a positive
    # without wedges the sampler draws the same triplets as before the option existed
    plain = sample_face_triplets(f, v, np.random.default_rng(3))
    zero = sample_face_triplets(f, v, np.random.default_rng(3), wedge_per_vertex=0)
    assert all(np.array_equal(x, y) for x, y in zip(plain, zero)) and not (plain[2] == HARD_WEDGE).any()


def test_topology_counts_on_a_hand_built_embedding():
    # 3 vertices, all pairs space-like (edges), face space-like -> one face predicted, matching the truth
    ze = torch.tensor([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])  # t = 0: every pair is space-like
    zf = torch.tensor([[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # As^2 = 1 > 0
    c = topology_counts(ze, zf, np.array([[0, 1, 2]]))
    assert c == {"edge_tp": 3, "edge_fp": 0, "edge_fn": 0, "face_tp": 1, "face_fp": 0, "face_fn": 0}
    assert f1_from_counts(c)["face_f1"] == 1.0
    # a time-like face embedding rejects the face: recall 0
    zf_t = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    c = topology_counts(ze, zf_t, np.array([[0, 1, 2]]))
    assert (c["face_tp"], c["face_fn"]) == (0, 1)


def test_an_ensemble_averages_the_edge_intervals_and_keeps_one_sample_as_it_is():
    g = torch.Generator().manual_seed(0)
    zs = [torch.randn(9, 6, generator=g, dtype=torch.float64) for _ in range(3)]
    pooled = ensemble_embeddings(zs)
    assert pooled.shape == (9, 18)
    i, j = torch.triu_indices(9, 9, 1)
    mean = sum(edge_interval(z[i], z[j]) for z in zs) / 3
    assert torch.allclose(edge_interval(pooled[i], pooled[j]), mean)
    four = ensemble_embeddings([zs[0]] * 4)
    u, v, w = torch.tensor([0, 3, 4]), torch.tensor([1, 5, 7]), torch.tensor([2, 8, 6])
    assert torch.allclose(face_interval(four[u], four[v], four[w]), face_interval(zs[0][u], zs[0][v], zs[0][w]))
    assert torch.allclose(edge_interval(four[i], four[j]), edge_interval(zs[0][i], zs[0][j]))
    assert ensemble_embeddings(zs[:1]) is zs[0]


def test_flow_loss_adds_the_frozen_decoders_topology_loss():
    from nexus_training.config import AutoencoderConfig, DenoiserConfig, TrainConfig
    from nexus_training.data import MeshCollate
    from nexus_training.models.autoencoder import TopologyAutoencoder
    from nexus_training.models.denoiser import TopologyDenoiser
    from nexus_training.latent.train import _stack_x0, flow_loss
    torch.manual_seed(0)
    ae = TopologyAutoencoder(AutoencoderConfig(width=24, heads=2, encoder_blocks=1, decoder_layers=1, edge_width=8,
                                               face_width=8, latent=4))
    for p in ae.parameters():
        p.requires_grad_(False)
    dn = TopologyDenoiser(DenoiserConfig(width=24, heads=2, layers=1, latent=4))
    v, f = icosphere(1)
    meshes = [{"id": "ico", "positions": (v * 0.5).astype(np.float32), "faces": f, "x0": torch.randn(len(v), 4)}]
    batch = _stack_x0(meshes, topology=MeshCollate(seed=0))
    torch.manual_seed(1)
    plain, _ = flow_loss(dn, batch, 2.0, ae, TrainConfig())
    torch.manual_seed(1)
    total, parts = flow_loss(dn, batch, 2.0, ae, TrainConfig(decoder_weight=0.5, face_weight=2.0))
    assert parts["flow"] == pytest.approx(plain.item())
    assert parts["edge"] > 0 and parts["face"] > 0
    assert total.item() == pytest.approx(plain.item() + 0.5 * (parts["edge"] + 2.0 * parts["face"]), rel=1e-5)
    total.backward()
    assert all(p.grad is None for p in ae.parameters())
    assert dn.out.weight.grad is not None and torch.isfinite(dn.out.weight.grad).all()


def test_the_collate_labels_graph_triangles_and_the_faces_of_non_manifold_edges():
    from nexus_training.data import MeshCollate
    from nexus_training.losses import CROWDED, crowded_faces
    positions = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0], [0, 0, 0.5]], np.float32)
    fan = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]])  # its edge graph has the non-face (1, 2, 3)
    batch = MeshCollate(seed=0)([{"id": "fan", "positions": positions, "faces": fan}])
    graph = batch["triplet_mask"] & (batch["triplet_kinds"] == HARD_GRAPH)
    assert batch["triplets"][graph].tolist() == [[1, 2, 3]]
    assert batch["triplet_labels"][graph].tolist() == [0.0]
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0], [1, 1, 1]], np.float32) / 2
    faces = np.array([[0, 1, 2], [0, 1, 3], [1, 0, 4], [2, 3, 5]])  # three faces on the edge (0, 1)
    assert crowded_faces(faces).tolist() == [True, True, True, False]
    batch = MeshCollate(seed=0)([{"id": "book", "positions": positions, "faces": faces}])
    crowded = batch["triplet_mask"] & (batch["triplet_kinds"] == CROWDED)
    assert sorted(batch["triplets"][crowded].tolist()) == [[0, 1, 2], [0, 1, 3], [0, 1, 4]]
    assert batch["triplet_labels"][crowded].tolist() == [1.0, 1.0, 1.0]


