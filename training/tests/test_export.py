"""Export round trip: tiny random models -> ONNX (checker, dynamic V) -> io.npz equals torch; manifest fields."""

import json

import numpy as np
import onnx
import pytest
import torch

from nexus_training import config as C
from nexus_training.latent.export import export_bundle
from nexus_training.models.autoencoder import TopologyAutoencoder
from nexus_training.models.denoiser import TopologyDenoiser


@pytest.fixture(scope="module")
def bundle(shards, tmp_path_factory):
    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("bundle")
    cfg = C.get_config("tiny")
    cfg.autoencoder = C.AutoencoderConfig(width=24, heads=2, encoder_blocks=1, decoder_layers=1, edge_width=8,
                                          face_width=8, latent=4)
    cfg.denoiser = C.DenoiserConfig(width=24, heads=2, layers=1, latent=4)
    ae = TopologyAutoencoder(cfg.autoencoder)
    dn = TopologyDenoiser(cfg.denoiser)
    with torch.no_grad():
        for p in dn.parameters():
            p.add_(0.05 * torch.randn_like(p))  # leave the zero init so the output is not trivially 0
    base = {"config": C.to_dict(cfg), "step": 3, "seconds": 1.5, "hardware": "test", "seed": 0, "world": 1,
            "dataset": {"dataset.json": {"dataset_json_sha256": "ab", "manifest_sha256": "cd", "meshes": 9}}}
    torch.save(base | {"model": ae.state_dict()}, d / "ae.pt")
    torch.save(base | {"model": dn.state_dict(), "latent_scale": 2.0}, d / "dn.pt")
    man = export_bundle(d / "ae.pt", d / "out", d / "dn.pt", shards, evaluate=True, samples=2)
    return d / "out", man, ae, dn


def test_files_pass_the_checker_and_match_torch(bundle):
    out, man, ae, dn = bundle
    assert set(man["models"]) == {"topology_encoder", "topology_decoder", "topology_denoiser"}
    for name, entry in man["models"].items():
        model = onnx.load(str(out / entry["file"]))
        onnx.checker.check_model(model)
        assert model.opset_import[0].version == 17
        assert man["checks"][name]["onnx_reference_max_abs"] < 1e-4
    io = np.load(out / "topology_decoder.io.npz")
    with torch.no_grad():
        want = ae.decoder(torch.from_numpy(io["latents"])[None] * 2.0, torch.from_numpy(io["positions"])[None])[0]
    assert np.allclose(io["embeddings"], want.numpy(), atol=1e-5)
    io = np.load(out / "topology_denoiser.io.npz")
    with torch.no_grad():
        want = dn(torch.from_numpy(io["latents"])[None], torch.from_numpy(io["t"]),
                  torch.from_numpy(io["positions"])[None])[0]
    assert np.allclose(io["velocity"], want.numpy(), atol=1e-5)


def test_dynamic_vertex_axis(bundle):
    from onnx.reference import ReferenceEvaluator
    out, _, ae, _ = bundle
    sess = ReferenceEvaluator(str(out / "topology_decoder.onnx"))
    lat, pos = np.random.randn(11, 4).astype(np.float32), np.random.rand(11, 3).astype(np.float32) * 2 - 1
    got = sess.run(None, {"latents": lat, "positions": pos})[0]
    with torch.no_grad():
        want = ae.decoder(torch.from_numpy(lat)[None] * 2.0, torch.from_numpy(pos)[None])[0].numpy()
    assert got.shape == (11, 16) and np.allclose(got, want, atol=1e-4)


def test_manifest_records_dims_hashes_and_training(bundle):
    out, man, _, _ = bundle
    disk = json.loads((out / "manifest.json").read_text())
    assert disk["format"] == "nexus-bundle-v1"
    assert disk["dims"]["latent"] == 4 and disk["dims"]["edge_width"] == 8 and disk["dims"]["latent_scale"] == 2.0
    import hashlib
    for entry in disk["models"].values():
        assert entry["sha256"] == hashlib.sha256((out / entry["file"]).read_bytes()).hexdigest()
    assert disk["dataset"]["manifest_sha256"] == "cd"
    assert disk["training"]["steps"] == 6 and disk["training"]["hardware"] == "test"
    assert "edge_f1" in disk["metrics"]["val"]["roundtrip"]
    assert 0 <= disk["metrics"]["val"]["roundtrip_8_symmetries"]["face_f1"] <= 1
    assert disk["sampler"]["samples"] == 2 and disk["metrics"]["val"]["generation"]["samples"] == 2
    assert disk["models"]["topology_encoder"]["inputs"][2]["shape"] == ["V", "F"]


def test_import_rebuilds_the_exported_weights(bundle, tmp_path):
    from nexus_training.latent.import_bundle import import_bundle
    from nexus_training.latent.train import load_autoencoder, load_denoiser
    out, _, ae, dn = bundle
    res = import_bundle(out, tmp_path / "ck")
    assert set(res["checkpoints"]) == {"autoencoder", "denoiser"}
    ae2, _ = load_autoencoder(res["checkpoints"]["autoencoder"], "cpu")
    dn2, ck = load_denoiser(res["checkpoints"]["denoiser"])
    for name, p in ae.encoder.state_dict().items():
        assert torch.equal(p, ae2.encoder.state_dict()[name]), name
    for name, p in ae.decoder.state_dict().items():
        assert torch.equal(p, ae2.decoder.state_dict()[name]), name
    for name, p in dn.state_dict().items():
        assert torch.equal(p, dn2.state_dict()[name]), name
    assert ck["latent_scale"] == 2.0 and ck["step"] == 3 and "optimizer" not in ck


def test_import_reads_the_shipped_bundle_whose_manifest_records_deleted_options_off(tmp_path):
    from pathlib import Path

    from nexus_training.latent.import_bundle import import_bundle
    from nexus_training.latent.train import load_autoencoder, load_denoiser
    shipped = Path(__file__).resolve().parents[2] / "models" / "nexus-tiny"
    recorded = json.loads((shipped / "manifest.json").read_text())["training"]["topology"]["denoiser"]["config"]
    assert recorded["autoencoder"]["decoder_fourier"] == 0 and recorded["denoiser"]["fourier"] == 0
    res = import_bundle(shipped, tmp_path / "ck")
    assert set(res["checkpoints"]) == {"autoencoder", "denoiser"}
    ae, _ = load_autoencoder(res["checkpoints"]["autoencoder"], "cpu")
    dn, _ = load_denoiser(res["checkpoints"]["denoiser"])
    assert ae.cfg.width == dn.cfg.width == 96 and not hasattr(dn.cfg, "fourier")


def test_import_refuses_a_truncated_file(bundle, tmp_path):
    import shutil

    from nexus_training.latent.import_bundle import BundleImportError, import_bundle
    out, _, _, _ = bundle
    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    data = (broken / "topology_decoder.onnx").read_bytes()
    (broken / "topology_decoder.onnx").write_bytes(data[: len(data) // 2])
    with pytest.raises(BundleImportError, match="topology_decoder"):
        import_bundle(broken, tmp_path / "ck")
