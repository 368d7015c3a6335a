"""ONNX export of the topology models plus reference io.npz files and the bundle manifest (issue-3 contract).

    python -m nexus_training.latent.export --autoencoder runs/ae/ckpt.pt [--denoiser runs/dn/ckpt.pt] \
        --data SHARDS --out /work/runs/topology-tiny

Graphs (`bundle.to_onnx`) have dynamic V / F axes. The exported latent space is the
denoiser's unit-scale space: the encoder export divides its mean by
`latent_scale` and the decoder export multiplies its input by it, so the
Rust side needs no constant (latent_scale = 1 without a denoiser).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from .. import config as C
from .. import contract
from ..bundle import BUNDLE_FORMAT, IO_TARGET_VERTICES, ONNX_TOLERANCE, sha256, to_onnx, training_record
from ..data import MeshDataset, face_centroids, incidence_matrices
from .sample import euler_sample
from .train import load_autoencoder, load_denoiser, validate_autoencoder


class EncoderExport(nn.Module):
    def __init__(self, encoder, latent_scale: float):
        super().__init__()
        self.encoder, self.latent_scale = encoder, latent_scale

    def forward(self, positions, face_centroids, vertex_from_face, face_from_vertex):
        mean, logvar = self.encoder(positions[None], face_centroids[None], vertex_from_face[None],
                                    face_from_vertex[None])
        return mean[0] / self.latent_scale, logvar[0] - 2.0 * math.log(self.latent_scale)  # (V,L) each


class DecoderExport(nn.Module):
    def __init__(self, decoder, latent_scale: float):
        super().__init__()
        self.decoder, self.latent_scale = decoder, latent_scale

    def forward(self, latents, positions):
        return self.decoder(latents[None] * self.latent_scale, positions[None])[0]  # (V, ce+cf)


class DenoiserExport(nn.Module):
    def __init__(self, denoiser):
        super().__init__()
        self.denoiser = denoiser

    def forward(self, latents, t, positions):
        return self.denoiser(latents[None], t, positions[None])[0]  # (V,L)


# (input names, output names, dynamic axes) of each model, from the bundle contract (engine/contract.json)
SPECS = {name: contract.spec(name) for name in ("topology_encoder", "topology_decoder", "topology_denoiser")}


def export_model(module: nn.Module, name: str, inputs: dict, out: Path) -> dict:
    """Writes out/name.onnx and out/name.io.npz; returns the manifest entry."""
    in_names, out_names, axes = SPECS[name]
    module.eval()
    args = tuple(torch.from_numpy(inputs[k]) for k in in_names)
    with torch.no_grad():
        res = module(*args)
    res = res if isinstance(res, tuple) else (res,)
    path = out / f"{name}.onnx"
    proto = to_onnx(module, name, args)
    onnx.save_model(proto, str(path), save_as_external_data=False)
    io_path = out / f"{name}.io.npz"
    arrays = {k: inputs[k] for k in in_names} | {k: r.numpy().astype(np.float32) for k, r in zip(out_names, res)}
    np.savez(io_path, **arrays)

    def shapes(names, dynamic):
        return [{"name": n, "shape": [dynamic.get(n, {}).get(i, d) for i, d in enumerate(arrays[n].shape)],
                 "dtype": "float32"} for n in names]

    return {"file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size, "io": io_path.name,
            "io_sha256": sha256(io_path), "inputs": shapes(in_names, axes), "outputs": shapes(out_names, axes)}


def check_with_reference(out: Path, name: str) -> float | None:
    """Max |onnx - torch| on the io.npz using onnx's reference evaluator (None if it is unavailable)."""
    try:
        from onnx.reference import ReferenceEvaluator
    except ImportError:
        return None
    sess = ReferenceEvaluator(str(out / f"{name}.onnx"))
    ref = np.load(out / f"{name}.io.npz")
    in_names, out_names, _ = SPECS[name]
    got = sess.run(None, {k: ref[k] for k in in_names})
    err = 0.0
    for k, g in zip(out_names, got):
        want = ref[k]
        err = max(err, float(np.max(np.abs(g - want))))
        if not np.allclose(g, want, atol=ONNX_TOLERANCE, rtol=ONNX_TOLERANCE):
            raise AssertionError(f"{name}.{k}: onnx reference differs from torch by {np.max(np.abs(g - want))}")
    return err


def check_with_onnxruntime(out: Path, name: str) -> float | None:
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    sess = ort.InferenceSession(str(out / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    ref = np.load(out / f"{name}.io.npz")
    in_names, out_names, _ = SPECS[name]
    got = sess.run(out_names, {k: ref[k] for k in in_names})
    return max(float(np.max(np.abs(g - ref[k]))) for k, g in zip(out_names, got))


def reference_mesh(meshes: list[dict]) -> dict:
    return min(meshes, key=lambda m: (abs(len(m["positions"]) - IO_TARGET_VERTICES), m["id"]))


def mesh_inputs(m: dict) -> dict:
    p, f = m["positions"].astype(np.float32), m["faces"]
    vf, fv = incidence_matrices(f, len(p))
    return {"positions": p, "face_centroids": face_centroids(p, f), "vertex_from_face": vf, "face_from_vertex": fv}


def export_bundle(autoencoder_ckpt, out, denoiser_ckpt=None, data=None, name=None, seed: int = 0,
                  val_split: str = "val", sample_steps: int | None = None, evaluate: bool = True,
                  note: str | None = None, samples: int = 1) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ae, ae_ck = load_autoencoder(autoencoder_ckpt, "cpu")
    cfg = C.from_dict(ae_ck["config"])
    dn, dn_ck, latent_scale = None, None, 1.0
    if denoiser_ckpt:
        dn, dn_ck = load_denoiser(denoiser_ckpt)
        if dn.cfg.condition:
            raise SystemExit(f"{denoiser_ckpt}: a point-cloud-conditioned topology denoiser has no bundle contract "
                             "yet (topology_denoiser takes x_t, t, positions)")
        latent_scale = float(dn_ck["latent_scale"])
    steps = sample_steps or cfg.train.sample_steps
    val = MeshDataset(data, val_split, cfg.train.val_max_vertices) if data else None
    if val is not None and len(val):
        m = reference_mesh(val.meshes)
    else:
        raise SystemExit("export needs --data with a val split to take the reference mesh from")
    enc_in = mesh_inputs(m)
    models = {}
    models["topology_encoder"] = export_model(EncoderExport(ae.encoder, latent_scale), "topology_encoder", enc_in, out)
    with torch.no_grad():
        lat = EncoderExport(ae.encoder, latent_scale)(*(torch.from_numpy(enc_in[k]) for k in SPECS["topology_encoder"][0]))[0]
    dec_in = {"latents": lat.numpy().astype(np.float32), "positions": enc_in["positions"]}
    models["topology_decoder"] = export_model(DecoderExport(ae.decoder, latent_scale), "topology_decoder", dec_in, out)
    if dn is not None:
        g = np.random.default_rng(seed)
        t = np.array([0.5], np.float32)
        x0 = dec_in["latents"]
        xt = (1 - t) * x0 + t * g.standard_normal(x0.shape).astype(np.float32)
        models["topology_denoiser"] = export_model(DenoiserExport(dn), "topology_denoiser",
                                                   {"latents": xt.astype(np.float32), "t": t,
                                                    "positions": enc_in["positions"]}, out)
    checks = {}
    for k in models:
        checks[k] = {"onnx_reference_max_abs": check_with_reference(out, k),
                     "onnxruntime_max_abs": check_with_onnxruntime(out, k)}
        models[k]["reference_mesh"] = m["id"]

    metrics = {"val": {}}
    if evaluate:
        metrics["val"]["roundtrip"] = validate_autoencoder(ae, val, "cpu")
        # the 8 yaw images of each mesh pooled (`nexus topology roundtrip --symmetries 8`)
        metrics["val"]["roundtrip_8_symmetries"] = validate_autoencoder(ae, val, "cpu", symmetries=8)
        if dn is not None:
            gen = torch.Generator().manual_seed(seed)
            fn = lambda b: [euler_sample(dn, b["positions"], b["vertex_mask"], steps, gen) * latent_scale  # noqa: E731
                            for _ in range(samples)]
            metrics["val"]["generation"] = validate_autoencoder(ae, val, "cpu", fn) | {"samples": samples}
        metrics["val"]["meshes"] = [x["id"] for x in val.meshes]
        metrics["val"]["max_vertices"] = cfg.train.val_max_vertices
    ds_info = next(iter(ae_ck.get("dataset", {}).values()), {})

    runs = {"autoencoder": training_record(ae_ck)}
    if dn_ck:
        runs["denoiser"] = training_record(dn_ck)
    a = cfg.autoencoder
    manifest = {
        "format": BUNDLE_FORMAT,
        "name": name or out.name,
        "dims": {"depth": a.depth, "latent": a.latent, "edge_width": a.edge_width,
                 "face_width": a.face_width if not a.shared else a.edge_width, "width": a.width,
                 "layers": a.decoder_layers, "encoder_blocks": a.encoder_blocks, "heads": a.heads,
                 "interval": a.interval, "shared": a.shared, "latent_scale": latent_scale,
                 "denoiser_width": dn.cfg.width if dn else None, "denoiser_layers": dn.cfg.layers if dn else None},
        "models": models,
        "checks": checks,
        "sampler": {"steps": steps, "sampler": "euler", "samples": samples,
                    "flow": "rectified, x_t = (1-t) x0 + t e, v = e - x0, t 1->0"},
        "dataset": {"dataset_json_sha256": ds_info.get("dataset_json_sha256"),
                    "manifest_sha256": ds_info.get("manifest_sha256"), "meshes": ds_info.get("meshes"),
                    "data_dir": ds_info.get("data_dir")},
        "training": runs | {"steps": sum(r["steps"] for r in runs.values()),
                            "seconds": round(sum(r["seconds"] for r in runs.values()), 1),
                            "hardware": ae_ck.get("hardware"), "seed": ae_ck.get("seed")},
        "metrics": metrics,
        "note": note,
        "exported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--autoencoder", required=True)
    ap.add_argument("--denoiser")
    ap.add_argument("--data", required=True, help="shards; the reference mesh and val metrics come from its val split")
    ap.add_argument("--out", required=True)
    ap.add_argument("--name")
    ap.add_argument("--steps", type=int, help="sampler steps (default: the config's sample_steps)")
    ap.add_argument("--samples", type=int, default=1,
                    help="topology samples pooled per decoding by default (the manifest's sampler.samples)")
    ap.add_argument("--no-eval", action="store_true", help="skip the val metrics")
    ap.add_argument("--note", help="free text stored in the manifest (e.g. how far training got)")
    a = ap.parse_args(argv)
    if not 1 <= a.samples <= 64:
        raise SystemExit(f"--samples {a.samples} is outside 1..64 (the engine's MAX_TOPOLOGY_SAMPLES)")
    m = export_bundle(a.autoencoder, a.out, a.denoiser, a.data, a.name, sample_steps=a.steps, evaluate=not a.no_eval,
                      note=a.note, samples=a.samples)
    size = sum(p.stat().st_size for p in Path(a.out).iterdir() if p.is_file())
    print(json.dumps({"out": a.out, "bytes": size, "checks": m["checks"],
                      "val": {k: {kk: v[kk] for kk in ("edge_f1", "face_f1")} for k, v in m["metrics"]["val"].items()
                              if isinstance(v, dict)}}, indent=1))


if __name__ == "__main__":
    main()
