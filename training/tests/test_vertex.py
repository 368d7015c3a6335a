"""The vertex stage: octree tokens and FPS against independent references, the model's padding invariance,
the sampling loop and its consistency rule, a short training run with resume, and the ONNX export."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from nexus_training import config as C
from nexus_training.data import MeshDataset
from nexus_training.geometry import child_cells, child_distances, farthest_point_sampling, level_tokens, morton_encode, \
    octree_levels
from nexus_training.models.vertex import VertexModel
from nexus_training.vertex.data import VertexCollate, bits_of, collate_samples, level_token_counts, make_sample
from nexus_training.vertex.sample import consistent_occupancy, generate_cells, vertex_metrics

from conftest import GOLDEN

SMALL = C.VertexConfig(points=16, condition_tokens=8, condition_width=27, encoder_layers=1, width=24, heads=2,
                       layers=2, fourier=4)
REPO = Path(__file__).resolve().parents[2]


def _perturb_zero_init(model):
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))


def test_level_tokens_match_the_golden_octree():
    g = json.loads((GOLDEN / "octree.json").read_text())
    cells, depth = np.array(g["cells"], np.int64), g["depth"]
    for level in range(1, depth + 1):
        parents, occ = level_tokens(cells, depth, level)
        assert occ.tolist() == g["levels"][level - 1]
        codes = morton_encode(parents)
        assert (np.diff(codes.astype(np.float64)) > 0).all()  # Morton order
        # every parent is the ancestor of some cell, and the children rebuild the next level's nodes
        kids = child_cells(parents, occ)
        assert set(map(tuple, kids.tolist())) == set(map(tuple, (cells >> (depth - level)).tolist()))
    assert level_tokens(cells, depth, 1)[0].tolist() == [[0, 0, 0]]


def test_level_tokens_agree_with_octree_levels_on_random_cells():
    rng = np.random.default_rng(3)
    cells = np.unique(rng.integers(0, 512, (300, 3)), axis=0)
    levels = octree_levels(cells, 9)
    counts = level_token_counts(cells, 9)
    for d in range(1, 10):
        _, occ = level_tokens(cells, 9, d)
        assert occ.tolist() == levels[d - 1] and counts[d - 1] == len(occ)


def _golden(name):
    return json.loads((GOLDEN / f"{name}.json").read_text())


def test_child_distances_match_the_golden_file():
    g = _golden("child_distances")
    tol = g["tolerance"]
    zeros = 0
    for case in g["cases"]:
        want = np.asarray(case["distances"], np.float64)
        got = child_distances(np.asarray(case["parents"], np.int64), case["level"],
                              np.asarray(case["points"], np.float32), chunk=7)
        assert got.dtype == np.float32 and got.shape == want.shape, case["level"]
        err = np.abs(got.astype(np.float64) - want)
        assert np.all(err <= tol["absolute"] + tol["relative"] * np.abs(want)), (case["level"], err.max())
        zeros += int((want == 0).sum())
    assert zeros > 1  # children on a point: the float64 expansion near 0 is within the file's tolerance


def test_child_distances_against_brute_force():
    rng = np.random.default_rng(5)
    parents = np.unique(rng.integers(0, 16, (40, 3)), axis=0)  # nodes of level 4, children at level 5
    pts = rng.uniform(-1, 1, (300, 3)).astype(np.float32)
    got = child_distances(parents, 5, pts, chunk=7)
    for i, p in enumerate(parents):
        for k in range(8):
            c = ((2 * p + [(k >> 2) & 1, (k >> 1) & 1, k & 1]) + 0.5) / 32 * 2 - 1
            want = min(np.linalg.norm(c - q.astype(np.float64)) for q in pts) / (2 / 32)
            assert got[i, k] == pytest.approx(want, rel=1e-6)


def test_fps_hand_case_and_ties_to_the_lowest_index():
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0]], np.float32)
    # 0 first; 10 is farthest; then 3 (distance 3); then 1 and 2 tie at distance 1: the lower index
    assert farthest_point_sampling(line, 5).tolist() == [0, 4, 3, 1, 2]
    same = np.zeros((4, 3), np.float32)
    assert farthest_point_sampling(same, 4).tolist() == [0, 1, 2, 3]  # duplicates are never re-picked
    assert farthest_point_sampling(line, 9).tolist() == [0, 4, 3, 1, 2]  # count clamps to the points


def test_fps_matches_the_golden_file():
    """core `sample::farthest_point_sampling`: ties to the lowest index (a grid), duplicates last, count clamped."""
    cases = _golden("fps")["cases"]
    assert len(cases) == 3
    for case in cases:
        got = farthest_point_sampling(np.asarray(case["points"], np.float32), case["count"], case["start"])
        assert got.tolist() == case["indices"], case["name"]


def test_fps_matches_a_brute_force_reference():
    pts = np.random.default_rng(1).normal(size=(60, 3)).astype(np.float32)
    chosen = [0]
    while len(chosen) < 12:
        best, arg = -1.0, None
        for i in range(len(pts)):
            if i in chosen:
                continue
            d = min(float(np.sum((pts[i].astype(np.float64) - pts[j]) ** 2)) for j in chosen)
            if d > best:
                best, arg = d, i
        chosen.append(arg)
    assert farthest_point_sampling(pts, 12).tolist() == chosen


def test_denoiser_shapes_and_padding_invariance(shards):
    torch.manual_seed(0)
    ds = MeshDataset(shards, "train", points=True)
    model = VertexModel(SMALL).eval()
    _perturb_zero_init(model)
    a = make_sample(ds[0], 9, SMALL, 512, None)
    b = make_sample(ds[1], 9, SMALL, 512, None)
    big, small = (a, b) if len(a["bits"]) > len(b["bits"]) else (b, a)
    alone, padded = collate_samples([small]), collate_samples([small, big])
    n = len(small["bits"])
    assert padded["bits"].shape[1] > n
    t = torch.tensor([0.3, 0.7])
    with torch.no_grad():
        v1 = model(alone, alone["bits"], t[:1])
        v2 = model(padded, padded["bits"], t)
    assert v1.shape == (1, n, 8)
    assert torch.allclose(v1[0], v2[0, :n], atol=1e-5)


def test_samples_carry_the_true_bits_and_crop_to_a_window(shards):
    m = MeshDataset(shards, "train", points=True)[0]
    s = make_sample(m, 9, SMALL, 512, None)
    parents, occ = level_tokens(m["cells"], 9, 9)
    assert np.array_equal(s["bits"], bits_of(occ)) and s["faces"] == len(m["faces"])
    assert np.allclose(s["parents"], ((parents + 0.5) / 256) * 2 - 1)
    assert s["queries"].shape == (min(8, len(s["points"])), 6)
    cropped = make_sample(m, 9, SMALL, 5, np.random.default_rng(0))
    start = int(np.nonzero((s["parents"] == cropped["parents"][0]).all(1))[0][0])
    assert np.array_equal(cropped["bits"], s["bits"][start:start + 5])


def test_near_measures_to_the_near_cloud_when_one_is_set(shards):
    import dataclasses

    m = MeshDataset(shards, "train", points=True)[0]  # 16 surface samples
    sparse_cfg = dataclasses.replace(SMALL, points=4, condition_tokens=2)
    sparse = make_sample(m, 9, sparse_cfg, 512, None)
    assert np.array_equal(sparse["near_cloud"], sparse["points"][:, :3])  # near_points = 0: the P condition points
    dense_cfg = dataclasses.replace(sparse_cfg, near_points=16)
    dense = make_sample(m, 9, dense_cfg, 512, None)
    assert np.array_equal(dense["near_cloud"], m["points"][:, :3]) and np.array_equal(dense["points"], sparse["points"])
    assert np.array_equal(dense["near"], child_distances(level_tokens(m["cells"], 9, 9)[0], 9, m["points"][:, :3]))
    # all 16 samples contain the first 4 (the condition points): no child is farther from the larger cloud
    assert (dense["near"] <= sparse["near"]).all() and (dense["near"] < sparse["near"]).any()
    drawn = make_sample(m, 9, dataclasses.replace(sparse_cfg, near_points=8), 512, np.random.default_rng(1))["near_cloud"]
    rows = [tuple(r) for r in m["points"][:, :3]]
    assert len(drawn) == 8 and all(tuple(r) in rows for r in drawn)


def test_consistency_rule_keeps_the_largest_child():
    bits = torch.tensor([[-1.0, -0.5, -2, -3, -0.1, -4, -5, -6], [1.0, -1, 1, -1, -1, -1, -1, 0.5]])
    assert consistent_occupancy(bits).tolist() == [1 << 4, 1 | 4 | 128]


def test_selections_match_the_golden_file():
    """core `occupancy::Selection` on the file's analog bits (NaN as null), both readings, the budget at every cap."""
    g = _golden("selection")
    bits = torch.tensor(np.asarray(g["values"], np.float32))
    assert torch.isnan(bits).any() and (bits == 0).any()
    assert consistent_occupancy(bits).tolist() == g["threshold"]
    assert consistent_occupancy(bits, "threshold", 7).tolist() == g["threshold"]  # the cap is the budget's only
    assert len(g["budget"]) == 5
    for case in g["budget"]:
        got = consistent_occupancy(bits, "budget", case["max_nodes"])
        assert got.tolist() == case["occupancy"], case["max_nodes"]
    with pytest.raises(ValueError):
        consistent_occupancy(bits, "median")


def test_budget_selection_keeps_clean_bits_and_the_cap():
    rng = np.random.default_rng(0)
    bits = torch.from_numpy(rng.choice([-1.0, 1.0], size=(50, 8)).astype(np.float32))
    bits[:, 0] = 1.0  # every parent has a child, as in a real octree
    assert np.array_equal(consistent_occupancy(bits, "budget", 10**9), consistent_occupancy(bits))
    noisy = torch.from_numpy(rng.normal(size=(50, 8)).astype(np.float32))
    for cap in (0, 50, 120, 10**9):
        counts = np.unpackbits(consistent_occupancy(noisy, "budget", cap)).sum()
        p = ((noisy + 1) / 2).clamp(0, 1).sum().item()
        assert counts == max(50, min(cap, int(np.floor(p + 0.5))))


class OracleDenoiser(torch.nn.Module):
    """Velocity (x - x0) / t toward the true bits of the parents it is given: Euler then lands on x0 exactly."""

    def __init__(self, cells, depth):
        super().__init__()
        self.cells, self.depth = cells, depth

    def forward(self, bits, t, level, parents, near, condition, faces, mask=None):
        d = int(level[0])
        q = np.rint((parents[0].numpy() + 1) / 2 * 2 ** (d - 1) - 0.5).astype(np.int64)
        true_parents, occ = level_tokens(self.cells, self.depth, d)
        lookup = {tuple(p): o for p, o in zip(true_parents.tolist(), occ.tolist())}
        x0 = torch.from_numpy(bits_of(np.array([lookup.get(tuple(p), 0) for p in q.tolist()], np.uint8)))
        return (bits - x0[None]) / t[:, None, None]


def test_sampling_loop_rebuilds_the_octree_with_an_exact_velocity(shards):
    m = MeshDataset(shards, "train", points=True)[2]
    model = VertexModel(SMALL).eval()
    model.denoiser = OracleDenoiser(m["cells"], 9)
    cells, counts = generate_cells(model, m["points"], m["points"][:8], 100.0, 2, 9)
    assert cells.tolist() == m["cells"].tolist()  # same cells, Morton order
    assert counts[0] == 1 and len(counts) == 9
    met = vertex_metrics(cells, m["cells"], 9)
    assert met["vertex_cd"] == 0 and met["count_ratio"] == 1 and met["exact_share"] == 1


def test_vertex_metrics_by_hand():
    true = np.array([[0, 0, 0], [10, 0, 0]])
    gen = np.array([[1, 0, 0], [0, 0, 0], [0, 5, 0]])
    m = vertex_metrics(gen, true, 9)
    cell = 2 / 512
    # gen -> true: 1, 0, 5 cells; true -> gen: 0, 9 cells
    assert m["vertex_cd"] == pytest.approx((6 / 3 + 9 / 2) / 2 * cell, rel=1e-5)
    assert m["exact_share"] == pytest.approx(1 / 3) and m["within_one_cell"] == pytest.approx(2 / 3)
    assert m["recall_within_one_cell"] == pytest.approx(1 / 2) and m["count_ratio"] == 1.5


def _train(shards, out, stage, steps, extra=()):
    from nexus_training.vertex.train import main

    sets = ["vertex.points=16", "vertex.condition_tokens=8", "vertex.condition_width=27", "vertex.width=24",
            "vertex.heads=2", "vertex.layers=1", "vertex.fourier=4", "train.batch_size=2", "train.val_every=4",
            "train.ckpt_every=2", "train.log_every=1", "train.warmup=2", "train.teacher_steps=2"]
    args = ["--stage", stage, "--data", str(shards), "--out", str(out), "--steps", str(steps), *extra]
    main(args + [x for s in sets for x in ("--set", s)])
    return [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]


def test_teacher_and_student_train_resume_and_export(shards, tmp_path):
    from nexus_training.vertex.export import assemble_bundle

    torch.manual_seed(0)
    rows = _train(shards, tmp_path / "t", "teacher", 4)
    assert rows[-1]["event"] == "done" and rows[-1]["step"] == 4 and "bit_error" in rows[-1]["val"]
    rows = _train(shards, tmp_path / "t", "teacher", 6, ["--resume", "--set", "train.max_minutes=30"])
    assert rows[-1]["step"] == 6 and any(r.get("resume") for r in rows if r.get("event") == "start")
    # --set applies on top of the stored config of a resumed run
    assert [r for r in rows if r.get("event") == "start"][-1]["config"]["train"]["max_minutes"] == 30
    rows = _train(shards, tmp_path / "s", "student", 2, ["--teacher", str(tmp_path / "t" / "ckpt.pt")])
    assert rows[-1]["event"] == "done" and rows[-1]["val"]["steps"] == C.VertexTrainConfig().student_steps

    out = tmp_path / "bundle"
    # The shipped bundle as the source: only its topology models are taken.
    man = assemble_bundle(tmp_path / "s" / "ckpt.pt", REPO / "models" / "nexus-tiny", out, shards)
    shipped = json.loads((REPO / "models" / "nexus-tiny" / "manifest.json").read_text())
    topo = {k: v for k, v in shipped["models"].items() if k.startswith("topology_")}
    assert {"topology_encoder", "topology_decoder", "topology_denoiser", "topology_predictor"} == set(topo)
    assert set(man["models"]) == set(topo) | {"condition_encoder", "vertex_denoiser"}
    assert man["training"]["topology"] == shipped["training"]["topology"]
    for name, entry in topo.items():
        assert man["models"][name]["sha256"] == entry["sha256"] and (out / entry["file"]).is_file()
    assert man["dims"]["points"] == 16 and man["dims"]["condition_tokens"] == 8 and man["dims"]["depth"] == 9
    assert man["sampler"]["vertex"]["steps"] == C.VertexTrainConfig().student_steps
    assert man["training"]["vertex"]["shipped"]["stage"] == "student" and "teacher" in man["training"]["vertex"]
    dn = man["models"]["vertex_denoiser"]
    assert [i["name"] for i in dn["inputs"]] == ["bits", "t", "level", "parents", "near", "condition", "faces"]
    assert dn["inputs"][0]["shape"] == ["N", 8] and dn["inputs"][2]["dtype"] == "int64"
    assert man["models"]["condition_encoder"]["inputs"][0]["shape"] == ["P", 6]
    for name in ("condition_encoder", "vertex_denoiser"):
        assert man["checks"][name]["onnx_reference_max_abs"] < 1e-4
        a, b = np.load(out / f"{name}.io.npz"), np.load(out / f"{name}.io2.npz")
        key = "points" if name == "condition_encoder" else "bits"
        assert a[key].shape[0] != b[key].shape[0]  # two sizes through one graph


def test_collate_draws_levels_weighted_by_tokens(shards):
    ds = MeshDataset(shards, "train", points=True)
    col = VertexCollate(SMALL, C.VertexTrainConfig(level_uniform=0.0), seed=0)
    levels = [int(col([ds[0]])["level"][0]) for _ in range(200)]
    counts = level_token_counts(ds[0]["cells"], 9)
    # with no uniform share, level 1 (one token) is drawn about 1/sum(counts) of the time
    assert levels.count(1) < 200 * 3 / counts.sum() + 5
    assert max(set(levels), key=levels.count) >= 6


def test_evaluation_reports_every_figure(shards):
    from nexus_training.vertex.eval import evaluate

    torch.manual_seed(0)
    model = VertexModel(SMALL)
    _perturb_zero_init(model)
    ck = {"config": {"vertex": SMALL.__dict__, "train": C.VertexTrainConfig().__dict__}, "model": model.state_dict(),
          "step": 1, "seconds": 0.1, "stage": "teacher"}
    path = Path(shards) / "eval-model.pt"
    torch.save(ck, path)
    res = evaluate([(str(path), [1, 2])], shards, 3, [0.5, 2.0], log=lambda _: None)
    entry = res["models"]["teacher@1"]
    for steps in ("1", "2"):
        s = entry["by_steps"][steps]
        assert s["meshes"] == 3 and len(s["level_s"]) == 9 and s["buckets"]
        assert 0 <= s["within_one_cell"] <= 1 and s["vertex_cd"] >= 0
    sens = entry["condition_sensitivity"]
    assert all(np.isfinite(v["own"]) and np.isfinite(v["shuffled"]) for v in sens.values())
    assert [p["factor"] for p in res["budget"]["curve"]] == [0.5, 2.0]


def test_the_topology_denoiser_trains_on_the_point_cloud_condition_and_export_refuses_it(shards, tmp_path):
    from nexus_training.latent.export import export_bundle
    from topology_runs import run_topology

    torch.manual_seed(0)
    _train(shards, tmp_path / "v", "teacher", 2)
    run_topology(shards, tmp_path / "ae", "autoencoder", 2)
    ck = run_topology(shards, tmp_path / "dn", "denoiser", 2, args=[
        "--autoencoder", str(tmp_path / "ae" / "ckpt.pt"), "--condition", str(tmp_path / "v" / "ckpt.pt")])
    rows = [json.loads(line) for line in (tmp_path / "dn" / "log.jsonl").read_text().splitlines()]
    assert rows[-1]["event"] == "done" and "face_f1" in rows[-1]["val"]
    assert ck["config"]["denoiser"]["condition"] == 27 and ck["condition_path"].endswith("ckpt.pt")
    with pytest.raises(SystemExit, match="no bundle contract"):
        export_bundle(tmp_path / "ae" / "ckpt.pt", tmp_path / "bundle", tmp_path / "dn" / "ckpt.pt", shards)


def test_swap_topology_keeps_the_vertex_stage_byte_for_byte(tmp_path):
    from nexus_training.bundle import sha256
    from nexus_training.vertex.export import main

    shipped_dir = REPO / "models" / "nexus-tiny"
    shipped = json.loads((shipped_dir / "manifest.json").read_text())
    topology = tmp_path / "topology"  # a topology export: the shipped topology part, one file marked as new
    topology.mkdir()
    topo = {k: v for k, v in shipped.items() if k not in ("training", "metrics")}
    topo["models"] = {k: v for k, v in shipped["models"].items() if k.startswith("topology_")}
    topo |= {"training": shipped["training"]["topology"] | {"marker": 1},
             "metrics": {k: v for k, v in shipped["metrics"].items() if k != "vertex"}}
    for entry in topo["models"].values():
        for f in (entry["file"], entry["io"], *entry.get("io_extra", [])):
            (topology / f).write_bytes((shipped_dir / f).read_bytes())
    (topology / "manifest.json").write_text(json.dumps(topo))
    out = tmp_path / "bundle"
    main(["--vertex-bundle", str(shipped_dir), "--topology", str(topology), "--out", str(out), "--note", "swapped"])
    man = json.loads((out / "manifest.json").read_text())
    assert man["training"]["topology"]["marker"] == 1 and man["note"] == "swapped"
    assert man["training"]["vertex"] == shipped["training"]["vertex"]
    assert man["metrics"]["vertex"] == shipped["metrics"]["vertex"] and man["dims"] == shipped["dims"]
    assert man["sampler"] == shipped["sampler"] and set(man["models"]) == set(shipped["models"])
    for name, entry in man["models"].items():
        assert entry == shipped["models"][name] and sha256(out / entry["file"]) == entry["sha256"]
        for f in entry.get("io_extra", []):
            assert (out / f).read_bytes() == (shipped_dir / f).read_bytes()
    with pytest.raises(SystemExit, match="not a generation bundle"):
        main(["--vertex-bundle", str(topology), "--topology", str(topology), "--out", str(tmp_path / "x")])
