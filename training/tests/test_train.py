"""Topology training options end to end on the tiny test shards: a frozen encoder, augmentation, the gap probe."""

import json

import numpy as np
import torch

from topology_runs import run_topology as _run


def test_a_frozen_encoder_keeps_the_latents_while_the_decoder_trains(shards, tmp_path):
    torch.manual_seed(0)
    before = _run(shards, tmp_path / "ae", "autoencoder", 2)
    after = _run(shards, tmp_path / "ae", "autoencoder", 6, ["train.freeze_encoder=true", "train.augment=cube48"],
                 ["--resume"])
    assert after["step"] == 6 and after["config"]["train"]["augment"] == "cube48"
    enc = [k for k in before["model"] if k.startswith("encoder.")]
    dec = [k for k in before["model"] if k.startswith("decoder.")]
    assert enc and all(torch.equal(before["model"][k], after["model"][k]) for k in enc)
    assert any(not torch.equal(before["model"][k], after["model"][k]) for k in dec)


def test_the_augmented_denoiser_trains_on_every_symmetric_copy(shards, tmp_path):
    ae = _run(shards, tmp_path / "ae", "autoencoder", 2, ["train.augment=yaw8"])
    dn = _run(shards, tmp_path / "dn", "denoiser", 2, ["train.augment=yaw8", "train.decoder_weight=0.5"],
              ["--autoencoder", str(tmp_path / "ae" / "ckpt.pt")])
    rows = [json.loads(line) for line in (tmp_path / "dn" / "log.jsonl").read_text().splitlines()]
    start = next(r for r in rows if r.get("event") == "start")
    augmented = next(r for r in rows if r.get("event") == "augmented")
    assert augmented["train_samples"] == 8 * start["train_meshes"] > 0
    assert dn["step"] == 2 and rows[-1]["event"] == "done" and "face_f1" in rows[-1]["val"]
    assert ae["config"]["train"]["augment"] == "yaw8"


def test_the_gap_probe_reports_train_and_val(shards, tmp_path, capsys):
    from scripts.topology_probe import main as probe

    _run(shards, tmp_path / "ae", "autoencoder", 2)
    _run(shards, tmp_path / "dn", "denoiser", 2, args=["--autoencoder", str(tmp_path / "ae" / "ckpt.pt")])
    capsys.readouterr()
    probe(["gap", "--autoencoder", str(tmp_path / "ae" / "ckpt.pt"), "--denoiser", str(tmp_path / "dn" / "ckpt.pt"),
           "--data", str(shards), "--steps", "1"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["split"], r["of"]) for r in rows] == [("train", "roundtrip"), ("train", "generation"),
                                                      ("val", "roundtrip"), ("val", "generation")]
    assert [r["meshes"] for r in rows] == [6, 6, 3, 3] and all(0 <= r["face_f1"] <= 1 for r in rows)
    for pool in ("embeddings", "latents"):
        probe(["capped", "--denoiser", str(tmp_path / "dn" / "ckpt.pt"), "--data", str(shards), "--steps", "1",
               "--samples", "1,2", "--pool", pool])
        rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert [(r["samples"], r["decode"]) for r in rows] == [(1, "threshold"), (1, "capped"), (2, "threshold"),
                                                                (2, "capped")]
        assert all(0 <= r["face_f1"] <= 1 and 0 <= r["edge_f1"] <= 1 for r in rows)


def test_the_candidates_probe_accounts_for_every_missed_face(shards, tmp_path, capsys):
    from nexus_training.data import MeshDataset
    from scripts.topology_probe import main as probe

    _run(shards, tmp_path / "ae", "autoencoder", 2)
    capsys.readouterr()
    probe(["candidates", "--autoencoder", str(tmp_path / "ae" / "ckpt.pt"), "--data", str(shards), "--caps", "2",
           "--min-face-probability", "0.0625"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    decoded = [r for r in rows if "face_f1" in r]
    assert [(r["faces_per_edge"], r["min_face_probability"]) for r in decoded] == [
        (None, None), (None, 0.0625), (2, None), (2, 0.0625)]
    ceiling = next(r for r in rows if "face_f1_ceiling" in r)
    assert ceiling["faces_per_edge"] == 2 and ceiling["true_faces_beyond_cap"] >= 0
    assert all(r["face_f1"] <= ceiling["face_f1_ceiling"] for r in decoded if r["faces_per_edge"] == 2)
    errors = rows[-1]
    assert (errors["faces_per_edge"], errors["min_face_probability"]) == (2, 0.0625)
    missed = errors["missed"]
    # every true face the decoding misses has exactly one reason
    faces = sum(len(m["faces"]) for m in MeshDataset(str(shards), "val").meshes)
    lost = missed["edge_below_p"] + missed["probability_below_p"] + missed["capped"]
    assert abs(lost - (1 - decoded[3]["face_recall"]) * faces) < 0.5
    assert missed["capped_by_a_false_face"] <= missed["capped"]
    assert errors["false_quad_diagonals"] <= errors["false_faces_by_true_edges"][2]
    probe(["candidates", "--autoencoder", str(tmp_path / "ae" / "ckpt.pt"), "--data", str(shards), "--caps", "2",
           "--symmetries", "2"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {r["of"] for r in rows} == {"roundtrip, 2 symmetries"} and all(0 <= r["face_f1"] <= 1 for r in rows[:2])
    probe(["candidates", "--autoencoder", str(tmp_path / "ae" / "ckpt.pt"), "--data", str(shards), "--caps", "2",
           "--split", "train", "--meshes", "3"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    # three train meshes spaced through the six: their faces, not the val meshes', are the ones counted
    train = MeshDataset(str(shards), "train").meshes[::2]
    assert {r["of"] for r in rows} == {"roundtrip, train meshes"}
    assert next(r for r in rows if "true_faces" in r)["true_faces"] == sum(len(m["faces"]) for m in train)


def test_symmetric_embeddings_pool_the_decodings_of_each_image(shards, tmp_path):
    import pytest

    from nexus_training.data import MeshCollate, MeshDataset, symmetry_matrices
    from nexus_training.losses import edge_logits
    from nexus_training.latent.train import decoded_embeddings, load_autoencoder, symmetric_batch

    _run(shards, tmp_path / "ae", "autoencoder", 2, ["train.augment=yaw8"])
    ae, _ = load_autoencoder(tmp_path / "ae" / "ckpt.pt")
    batch = MeshCollate(triplets=False)([MeshDataset(str(shards), "val").meshes[0]])
    plain = decoded_embeddings(ae, batch)
    assert all(torch.equal(a, b) for a, b in zip(decoded_embeddings(ae, batch, symmetries=1), plain))
    image = symmetric_batch(batch, symmetry_matrices("yaw8")[1])
    assert not torch.equal(image["positions"], batch["positions"])
    second = decoded_embeddings(ae, image)
    ze, _ = decoded_embeddings(ae, batch, symmetries=2)
    # the pooled edge interval is the mean of the two images' (the decoder sees each image's positions)
    want = (edge_logits(plain[0][None], "spacetime")[0] + edge_logits(second[0][None], "spacetime")[0]) / 2
    torch.testing.assert_close(edge_logits(ze[None], "spacetime")[0], want, atol=1e-4, rtol=1e-4)
    for bad in (0, 9):
        with pytest.raises(ValueError, match="symmetries is outside 1..=8"):
            decoded_embeddings(ae, batch, symmetries=bad)


def test_faces_beyond_cap_is_the_fewest_faces_to_drop():
    from scripts.topology_probe import faces_beyond_cap

    fan = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [1, 0, 5]])  # four faces on the edge 0-1
    assert [faces_beyond_cap(fan, cap) for cap in (1, 2, 3, 4)] == [3, 2, 1, 0]
    # three over-full edges in a chain, 0-1 and 1-4 sharing [0, 1, 4], 1-4 and 4-6 sharing [1, 4, 6]: one face
    # can mend two edges, not all three
    chain = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [1, 4, 5], [1, 4, 6], [4, 6, 7], [4, 6, 8]])
    assert faces_beyond_cap(chain, 2) == 2
    assert faces_beyond_cap(chain, 2, exact_up_to=0) == 1  # beyond the exact search: a lower bound
    assert faces_beyond_cap(np.array([[0, 1, 2], [1, 2, 3]]), 1) == 1
    assert faces_beyond_cap(np.zeros((0, 3), int), 2) == 0


def test_checkpoints_with_deleted_options_off_still_load_and_on_say_so():
    import pytest
    from nexus_training.config import DELETED_TRAIN_KEYS, SIZES, from_dict, get_config, to_dict
    d = to_dict(get_config(sorted(SIZES)[0]))
    d["train"].update(DELETED_TRAIN_KEYS)  # as an older checkpoint recorded them: off
    assert from_dict(d).train == get_config(sorted(SIZES)[0]).train
    d["train"]["graph_negative_weight"] = 0.5
    with pytest.raises(ValueError, match="graph_negative_weight"):
        from_dict(d)


def test_configs_and_checkpoints_with_deleted_model_options_off_still_load_and_on_say_so(tmp_path):
    import pytest
    from nexus_training.config import DELETED_MODEL_KEYS, RunConfig, from_dict, to_dict
    from nexus_training.models.autoencoder import TopologyAutoencoder
    from nexus_training.models.denoiser import TopologyDenoiser
    from nexus_training.latent.train import load_autoencoder, load_denoiser
    assert DELETED_MODEL_KEYS == {"autoencoder": {"decoder_fourier": 0}, "denoiser": {"fourier": 0}}
    cfg = RunConfig()
    cfg.autoencoder.__dict__.update(width=24, heads=2, encoder_blocks=1, decoder_layers=1, edge_width=8, face_width=8,
                                    latent=4)
    cfg.denoiser.__dict__.update(width=24, heads=2, layers=1, latent=4)
    old = to_dict(cfg)
    old["autoencoder"]["decoder_fourier"] = 0  # as a checkpoint or bundle manifest of before the deletion recorded it
    old["denoiser"]["fourier"] = 0
    assert from_dict(old) == cfg
    ae, dn = TopologyAutoencoder(cfg.autoencoder), TopologyDenoiser(cfg.denoiser)
    torch.save({"config": old, "model": ae.state_dict()}, tmp_path / "ae.pt")
    torch.save({"config": old, "model": dn.state_dict()}, tmp_path / "dn.pt")
    assert load_autoencoder(tmp_path / "ae.pt")[0].cfg == cfg.autoencoder
    assert load_denoiser(tmp_path / "dn.pt")[0].cfg == cfg.denoiser
    for section, key in (("autoencoder", "decoder_fourier"), ("denoiser", "fourier")):
        used = json.loads(json.dumps(old))
        used[section][key] = 3
        with pytest.raises(ValueError, match=f"{section}.{key}"):
            from_dict(used)
        path = tmp_path / f"{section}-used.pt"
        torch.save({"config": used, "model": (ae if section == "autoencoder" else dn).state_dict()}, path)
        with pytest.raises(ValueError, match=f"{section}.{key}"):
            (load_autoencoder if section == "autoencoder" else load_denoiser)(path)
