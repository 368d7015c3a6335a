"""The topology predictor: its features rotate with the mesh, its edge interval keeps far pairs apart, it learns
the faces of the test meshes, and its runs resume."""

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from nexus_training.predictor import features as feat
from nexus_training.predictor.model import PredictorConfig, TopologyPredictor
from nexus_training.losses import edge_interval
from nexus_training.run import lr_at
from nexus_training.predictor.train import (PredictorCollate, PredictorTrainConfig, embeddings, main, predictor_loss,
                                            validate)
from shardwriter import icosphere


def sphere_mesh(subdivisions=2, points=600, seed=0):
    v, f = icosphere(subdivisions)
    rng = np.random.default_rng(seed)
    v = (v * (1 + 0.05 * rng.random((len(v), 1)))).astype(np.float32)  # no ties between neighbour distances
    p = rng.standard_normal((points, 3)).astype(np.float32)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return {"id": "val/sphere", "positions": v, "faces": f, "points": np.concatenate([p, p], 1)}


def random_rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return (q if np.linalg.det(q) > 0 else -q).astype(np.float32)


def test_nearest_breaks_distance_ties_by_index_as_core_will():
    # a 6 x 6 x 6 grid of cell centres: every vertex has several neighbours at exactly the same distance
    g = (np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3) * 2 + 1) / 512.0 - 1
    x = torch.from_numpy(np.random.default_rng(0).permutation(g).astype(np.float32))
    dist, idx = feat.nearest(x, x, 16)
    X = x.double().numpy()
    d = np.sqrt(((X[:, None] - X[None]) ** 2).sum(-1))
    want = np.lexsort((np.broadcast_to(np.arange(len(X)), d.shape), d), axis=1)[:, :16]
    assert np.array_equal(idx.numpy(), want)
    assert np.allclose(dist.numpy(), np.take_along_axis(d, want, 1), atol=1e-6)


def test_features_do_not_change_when_the_mesh_moves():
    m = sphere_mesh()
    f = feat.mesh_features(m["positions"], m["points"])
    r = random_rotation(np.random.default_rng(3))
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-5) and np.linalg.det(r) > 0
    shift = np.array([0.3, -0.2, 0.1], np.float32)
    points = np.concatenate([m["points"][:, :3] @ r.T + shift, m["points"][:, 3:] @ r.T], 1)
    moved = feat.mesh_features(m["positions"] @ r.T + shift, points)
    assert np.array_equal(moved["neighbours"], f["neighbours"])
    for key in ("pair", "surface", "scale"):
        assert np.allclose(moved[key], f[key], atol=1e-4), key
    # the neighbours are the vertex itself, then nearer before farther
    d = np.linalg.norm(m["positions"][f["neighbours"]] - m["positions"][:, None], axis=-1)
    assert (f["neighbours"][:, 0] == np.arange(len(d))).all() and (np.diff(d, axis=1) >= -1e-6).all()
    # the frame's third axis is the normal: on the unit sphere a neighbour's offset is below the tangent plane
    assert (f["pair"][:, 1:, 2] <= 1e-4).mean() > 0.95


def test_neighbours_have_different_colours_so_their_intervals_start_equal():
    torch.manual_seed(0)
    m = sphere_mesh()
    f = feat.mesh_features(m["positions"], m["points"])
    c, nb, mask = f["colour"], f["neighbours"], f["neighbour_mask"]
    assert ((c[nb[:, 1:]] != c[:, None]) | ~mask[:, 1:]).all() and c.max() < feat.COLOURS
    m["features"] = f
    model = TopologyPredictor(PredictorConfig(width=32, layers=1))
    ze, _ = embeddings(model, m)
    a = float(model.log_colour.detach().exp()[0])
    assert torch.allclose(ze[:, :feat.COLOURS], a * F.one_hot(torch.tensor(c), feat.COLOURS).float())


def test_tiny_meshes_repeat_the_vertex_itself_and_mask_it():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    pts = np.concatenate([v, np.tile([[0, 0, 1]], (3, 1))], 1).astype(np.float32)
    f = feat.mesh_features(v, pts)
    assert f["neighbour_mask"].sum(1).tolist() == [3, 3, 3]
    assert (f["neighbours"][:, 3:] == np.arange(3)[:, None]).all()
    assert np.isfinite(f["pair"]).all() and np.isfinite(f["surface"]).all()


def test_the_edge_time_part_ends_with_the_scaled_positions():
    """So the edge interval subtracts gain^2 |x_u - x_v|^2: far pairs are kept apart whatever the network says."""
    torch.manual_seed(0)
    model = TopologyPredictor(PredictorConfig(width=32, layers=1, edge_width=72, face_width=72))
    m = sphere_mesh(1)
    m["features"] = feat.mesh_features(m["positions"], m["points"], 16, 16)
    ze, zf = embeddings(model, m)
    assert ze.shape == (len(m["positions"]), 72) and zf.shape == (len(m["positions"]), 72)
    gain = float(model.log_gain.detach().exp())
    x = torch.tensor(m["positions"]) / m["features"]["spacing"]  # in mesh spacings
    assert torch.allclose(ze[:, -3:], gain * x, atol=1e-5)
    i, j = torch.triu_indices(len(ze), len(ze), 1)
    rest = ze.clone()
    rest[:, -3:] = 0
    dx = ((x[i] - x[j]) ** 2).sum(-1)
    assert torch.allclose(edge_interval(ze[i], ze[j]), edge_interval(rest[i], rest[j]) - gain ** 2 * dx, atol=1e-4)


def test_the_predictor_learns_the_faces_of_a_sphere():
    torch.manual_seed(0)
    m = sphere_mesh(1)
    cfg = PredictorConfig(width=48, layers=2)
    m["features"] = feat.mesh_features(m["positions"], m["points"], cfg.neighbours, cfg.surface)
    model = TopologyPredictor(cfg)
    t = PredictorTrainConfig()
    collate = PredictorCollate(t, 0)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(300):
        loss, parts = predictor_loss(model, collate([m]), t.face_weight, t.logit_clip)
        first = first or parts["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert parts["loss"] < 0.3 * first
    val = validate(model, [m])
    assert val["cap2"]["face_f1"] > 0.8, val


def test_a_run_writes_its_learning_curve_and_resumes(shards, tmp_path):
    out = tmp_path / "run"
    small = ["--set", "model.width=32", "--set", "model.layers=1", "--set", "model.edge_width=72",
             "--set", "model.face_width=72", "--set", "train.val_every=3", "--set", "train.threads=1",
             "--set", "train.log_every=1"]
    # a 5-step schedule stopped at step 3, then resumed: its rates are those of one run
    main(["--data", str(shards), "--out", str(out), "--steps", "5", "--stop-at", "3"] + small)
    assert torch.load(out / "ckpt.pt", weights_only=False)["step"] == 3
    main(["--data", str(shards), "--out", str(out), "--resume"])
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["event"] for r in rows if r.get("event") in ("stopped", "done")] == ["stopped", "done"]
    t = PredictorTrainConfig(**torch.load(out / "ckpt.pt", weights_only=False)["config"]["train"])
    lrs = {r["step"]: r["lr"] for r in rows if "lr" in r}
    assert lrs == {s: pytest.approx(lr_at(s, t)) for s in lrs} and max(lrs) == 5
    starts = [r for r in rows if r.get("event") == "start"]
    assert [s["resume"] for s in starts] == [False, True]
    assert starts[1]["config"]["model"]["width"] == 32  # the checkpoint's config, not the defaults
    vals = [r for r in rows if "val" in r and "step" in r and r.get("event") is None]
    assert vals and "face_f1" in vals[0]["val"]["cap2"]
    done = rows[-1]
    assert done["event"] == "done" and done["step"] == 5
    seconds = [r["seconds"] for r in rows if "seconds" in r and r.get("event") is None]
    assert seconds == sorted(seconds)
    ck = torch.load(out / "ckpt.pt", weights_only=False)
    assert ck["step"] == 5 and ck["dataset"]
    best = torch.load(out / "best.pt", weights_only=False)  # the best by val cap-2 face F1
    assert best["step"] in (3, 5) and best["best_face_f1"] == max(v["val"]["cap2"]["face_f1"] for v in vals)


def test_thinned_points_are_a_subset_between_the_least_and_all():
    from nexus_training.predictor.train import thin_points

    rng = np.random.default_rng(0)
    meshes = [{"points": rng.standard_normal((500, 6)).astype(np.float32)} for _ in range(40)]
    originals = [m["points"].copy() for m in meshes]
    thin_points(meshes, 100, seed=0)
    counts = [len(m["points"]) for m in meshes]
    assert min(counts) >= 100 and max(counts) <= 500 and len(set(counts)) > 10, counts
    for m, full in zip(meshes, originals):
        rows = {r.tobytes() for r in full}
        assert all(r.tobytes() in rows for r in m["points"])
    few = [{"points": originals[0][:50]}]
    thin_points(few, 100, seed=0)
    assert len(few[0]["points"]) == 50  # fewer than the least: kept whole


def test_the_export_adds_the_predictor_to_a_bundle_under_the_contract(shards, tmp_path):
    from nexus_training import contract
    from nexus_training.predictor.export import NAME, add_to_bundle

    out = tmp_path / "run"
    small = ["--set", "model.width=32", "--set", "model.layers=1", "--set", "model.edge_width=72",
             "--set", "model.face_width=72", "--set", "train.threads=1"]
    main(["--data", str(shards), "--out", str(out), "--steps", "1"] + small)
    ck = torch.load(out / "ckpt.pt", weights_only=False)
    dataset = next(iter(ck["dataset"].values()))
    bundle = tmp_path / "bundle"
    bundle.mkdir()
    manifest = {"format": "nexus-bundle-v1", "name": "t", "dims": {"depth": 9}, "models": {},
                "dataset": {"manifest_sha256": dataset["manifest_sha256"]}}
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    m = add_to_bundle(out / "ckpt.pt", shards, bundle)
    entry = m["models"][NAME]
    inputs, outputs = contract.names(NAME)
    assert [t["name"] for t in entry["inputs"]] == inputs and [t["name"] for t in entry["outputs"]] == outputs
    assert {t["name"]: t["dtype"] for t in entry["inputs"]}["neighbour_mask"] == "bool"
    assert entry["outputs"][0]["shape"] == ["V", 72 + 72]
    assert m["dims"]["predictor_neighbours"] == 16 and m["dims"]["predictor_edge_width"] == 72
    assert m["training"]["predictor"]["steps"] == 1
    for name in [entry["io"], *entry["io_extra"]]:
        io = np.load(bundle / name)
        v = len(io["vertices"])
        assert io["embeddings"].shape == (v, 144) and io["neighbours"].shape == (v, 16)
        assert io["points"].shape == io["normals"].shape
    # a checkpoint of other data than the bundle's is refused
    manifest["dataset"]["manifest_sha256"] = "0" * 64
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(SystemExit, match="other data"):
        add_to_bundle(out / "ckpt.pt", shards, bundle)
