"""PyTorch checkpoints of a bundle's topology models, rebuilt from its ONNX files, to fine-tune a shipped bundle.

    python -m nexus_training.latent.import_bundle ../models/nexus-tiny --out runs/shipped
    python -m nexus_training.latent.train --stage denoiser --data SHARDS --out runs/shipped/denoiser \\
        --resume --autoencoder runs/shipped/autoencoder/ckpt.pt --steps 45000

A bundle ships ONNX files, not training checkpoints. The manifest records each run's full config,
so the modules are rebuilt from it; the legacy exporter names most initializers after their
parameter but stores Linear weights transposed under generated names (`onnx::MatMul_551`), and
merges equal ones. The map from graph input slot to parameter is therefore learnt from a probe: the
same modules, filled with distinct random values and exported the same way, give the same nodes,
whose initializers are then matched by value. Every parameter must be found, and the rebuilt
modules must reproduce the bundle's reference outputs (`<name>.io.npz`), or the import fails. The
checkpoints carry no optimizer state: `latent.train --resume` starts a fresh AdamW at the recorded step.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from .. import config as C
from ..bundle import to_onnx
from ..models.autoencoder import TopologyAutoencoder
from ..models.denoiser import TopologyDenoiser
from .export import SPECS, DecoderExport, DenoiserExport, EncoderExport

IMPORT_TOLERANCE = 1e-4  # rebuilt torch vs the bundle's io.npz, absolute + relative


class BundleImportError(ValueError):
    """A bundle whose ONNX files cannot be mapped back onto the recorded architecture."""


def _initializers(proto: onnx.ModelProto) -> dict[str, np.ndarray]:
    return {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}


def _nodes(proto: onnx.ModelProto) -> list[tuple[str, list[str | None]]]:
    """The graph's nodes as (op type, initializer name or None per input), with the Identity nodes through
    which the exporter aliases merged equal initializers (an untrained model's LayerNorm weights, say)
    resolved: node positions and slots, unlike names, are then the same in every export of a module."""
    inits = {i.name for i in proto.graph.initializer}
    alias = {n.output[0]: n.input[0] for n in proto.graph.node if n.op_type == "Identity" and n.input[0] in inits}
    out = []
    for node in proto.graph.node:
        if node.op_type == "Identity" and node.output[0] in alias:
            continue
        names = [alias.get(x, x) for x in node.input]
        out.append((node.op_type, [x if x in inits else None for x in names]))
    return out


def _probe_map(module: torch.nn.Module, name: str, args: tuple):
    """(probe graph, {(node, slot) of `_nodes`: (parameter name, transposed)}), from an export of `module`
    with distinct random values (which overwrite its parameters: the caller loads the real ones next)."""
    g = torch.Generator().manual_seed(12345)
    params = dict(module.named_parameters())
    drawn = {k: torch.randn(p.shape, generator=g) for k, p in params.items()}
    with torch.no_grad():
        for k, p in params.items():
            p.copy_(drawn[k])
    proto = to_onnx(module, name, args)
    values = _initializers(proto)
    mapping = {}
    slots = [(n, k, init) for n, (_, ins) in enumerate(_nodes(proto)) for k, init in enumerate(ins) if init]
    for n, k, init in slots:
        value = values[init]
        for pname, d in drawn.items():
            v = d.numpy()
            if v.shape == value.shape and np.array_equal(v, value):
                mapping[n, k] = (pname, False)
                break
            if v.ndim == 2 and v.T.shape == value.shape and np.array_equal(v.T, value):
                mapping[n, k] = (pname, True)
                break
    missing = set(params) - {p for p, _ in mapping.values()}
    if missing:
        raise BundleImportError(f"{name}: parameters with no initializer of their own in the export: "
                                f"{sorted(missing)}")
    return proto, mapping


def load_onnx_weights(module: torch.nn.Module, name: str, bundle: Path) -> float:
    """Fills `module` (an export wrapper) from bundle/name.onnx; returns max |torch - io.npz| of the result."""
    path = bundle / f"{name}.onnx"
    try:
        shipped = onnx.load(str(path))
        values = _initializers(shipped)
        ref = np.load(bundle / f"{name}.io.npz")
        in_names, out_names, _ = SPECS[name]
        args = tuple(torch.from_numpy(ref[k]) for k in in_names)
    except Exception as e:  # missing, truncated or not ONNX: protobuf, numpy, key and OS errors alike
        raise BundleImportError(f"{path}: cannot be read ({e})") from e
    probe, mapping = _probe_map(module, name, args)
    nodes = _nodes(shipped)
    if [op for op, _ in nodes] != [op for op, _ in _nodes(probe)]:
        raise BundleImportError(f"{path}: its graph is not the one the manifest's config exports")
    params = dict(module.named_parameters())
    with torch.no_grad():
        for (n, k), (pname, transposed) in mapping.items():
            init = nodes[n][1][k]
            if init is None:
                raise BundleImportError(f"{path}: node {n} has no initializer for {pname}")
            value = values[init].T if transposed else values[init]
            if value.shape != tuple(params[pname].shape):
                raise BundleImportError(f"{path}: {pname} needs {tuple(params[pname].shape)}, the file has "
                                        f"{value.shape}")
            params[pname].copy_(torch.from_numpy(np.array(value, dtype=np.float32)))
        module.eval()
        got = module(*args)
    got = got if isinstance(got, tuple) else (got,)
    err = 0.0
    for k, g in zip(out_names, got):
        want, g = ref[k], g.numpy()
        err = max(err, float(np.max(np.abs(g - want))))
        if not np.allclose(g, want, atol=IMPORT_TOLERANCE, rtol=IMPORT_TOLERANCE):
            raise BundleImportError(f"{name}: the rebuilt model differs from {name}.io.npz by {err:.3g} on {k}")
    return err


def _run_record(topology: dict, stage: str) -> dict:
    r = topology[stage]
    return {"stage": stage, "config": r["config"], "step": r["steps"], "seconds": r["seconds"],
            "hardware": r.get("hardware"), "seed": r.get("seed"), "world": r.get("world"), "val": None}


def import_bundle(bundle, out) -> dict:
    """Writes out/autoencoder/ckpt.pt (and out/denoiser/ckpt.pt when the bundle has a denoiser)."""
    bundle, out = Path(bundle), Path(out)
    try:
        man = json.loads((bundle / "manifest.json").read_text())
        topology = man["training"].get("topology", man["training"])  # full bundles nest it beside the vertex stage
        dims, ae_run = man["dims"], topology["autoencoder"]
    except (OSError, ValueError, KeyError, AttributeError) as e:
        raise BundleImportError(f"{bundle}: no readable topology manifest ({e!r})") from e
    cfg = C.from_dict(ae_run["config"])
    if cfg.autoencoder.interval != "spacetime":
        raise BundleImportError("the bundle does not record the Euclidean ablation's learned thresholds")
    scale = float(dims["latent_scale"])
    ae = TopologyAutoencoder(cfg.autoencoder)
    errors = {"topology_encoder": load_onnx_weights(EncoderExport(ae.encoder, scale), "topology_encoder", bundle),
              "topology_decoder": load_onnx_weights(DecoderExport(ae.decoder, scale), "topology_decoder", bundle)}
    written = {}
    dataset = {"bundle": man.get("dataset")}
    (out / "autoencoder").mkdir(parents=True, exist_ok=True)
    written["autoencoder"] = out / "autoencoder" / "ckpt.pt"
    torch.save(_run_record(topology, "autoencoder") | {"model": ae.state_dict(), "dataset": dataset},
               written["autoencoder"])
    if "denoiser" in topology and (bundle / "topology_denoiser.onnx").exists():
        dn_cfg = C.from_dict(topology["denoiser"]["config"])
        dn = TopologyDenoiser(dn_cfg.denoiser)
        errors["topology_denoiser"] = load_onnx_weights(DenoiserExport(dn), "topology_denoiser", bundle)
        (out / "denoiser").mkdir(parents=True, exist_ok=True)
        written["denoiser"] = out / "denoiser" / "ckpt.pt"
        torch.save(_run_record(topology, "denoiser") | {"model": dn.state_dict(), "dataset": dataset,
                                                        "latent_scale": scale,
                                                        "autoencoder_path": str(written["autoencoder"]),
                                                        "condition_path": None}, written["denoiser"])
    return {"checkpoints": {k: str(v) for k, v in written.items()}, "max_abs_vs_io": errors}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bundle", help="a bundle folder (manifest.json and the topology ONNX files)")
    ap.add_argument("--out", required=True, help="folder for autoencoder/ckpt.pt and denoiser/ckpt.pt")
    a = ap.parse_args(argv)
    try:
        print(json.dumps(import_bundle(a.bundle, a.out), indent=1))
    except BundleImportError as e:
        raise SystemExit(f"error: {e}") from e


if __name__ == "__main__":
    main()
