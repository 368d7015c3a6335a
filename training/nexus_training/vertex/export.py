"""ONNX export of the vertex stage and the assembly of the generation bundle `models/nexus-tiny`.

    python -m nexus_training.vertex.export --checkpoint runs/vertex-student/ckpt.pt --data SHARDS \
        --topology /work/runs/topology-tiny --out ../models/nexus-tiny [--eval eval.json]

Contract: `condition_encoder` points [P,6], queries [M,6] -> condition [M,C]; `vertex_denoiser`
bits [N,8], t [1], level [1] int64, parents [N,3], near [N,8], condition [M,C], faces [1] -> velocity [N,8]
(`near`: `geometry.child_distances` of the parents to the encoder's points, or to `dims.near_points` surface
samples when the checkpoint has them, in child cells).
No batch axis, float32 (level int64), opset 17, legacy exporter, single file, dynamic P, M, N.
Each model gets `<name>.io.npz` (and `<name>.io2.npz` at other sizes) from a val mesh, checked with
the onnx reference evaluator and onnxruntime when installed. The bundle holds the topology models
copied from `--topology` (files, manifest entries, dims, metrics) plus the two vertex models.

With `--vertex-bundle BUNDLE` instead of `--checkpoint`, the vertex models come from that generation bundle as
they are (files, entries, training record, evaluation): a retrained topology stage is shipped so.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from .. import contract
from ..bundle import BUNDLE_FORMAT, IO_TARGET_VERTICES, ONNX_TOLERANCE, sha256, to_onnx
from ..data import MeshDataset
from ..geometry import child_distances, level_tokens, node_centres
from .data import bits_of, condition_inputs, near_cloud
from .sample import SELECTIONS
from .train import load_vertex

ENCODER = "condition_encoder"
DENOISER = "vertex_denoiser"


class ConditionEncoderExport(nn.Module):
    def __init__(self, encoder):
        super().__init__()
        self.encoder = encoder

    def forward(self, points, queries):
        return self.encoder(points[None], queries[None])[0]  # (M,C)


class VertexDenoiserExport(nn.Module):
    def __init__(self, denoiser):
        super().__init__()
        self.denoiser = denoiser

    def forward(self, bits, t, level, parents, near, condition, faces):
        return self.denoiser(bits[None], t, level, parents[None], near[None], condition[None], faces)[0]  # (N,8)


# (input names, output names, dynamic axes) of each model, from the bundle contract (engine/contract.json)
SPECS = {name: contract.spec(name) for name in (ENCODER, DENOISER)}


def _run(module, name, inputs):
    with torch.no_grad():
        return module(*(torch.from_numpy(inputs[k]) for k in SPECS[name][0])).numpy().astype(np.float32)


def export_model(module: nn.Module, name: str, inputs: list[dict], out: Path) -> dict:
    """Writes out/name.onnx and one io file per input dict (`io.npz`, `io2.npz`, …); returns the manifest entry."""
    in_names, out_names, axes = SPECS[name]
    module.eval()
    proto = to_onnx(module, name, tuple(torch.from_numpy(inputs[0][k]) for k in in_names))
    path = out / f"{name}.onnx"
    onnx.save_model(proto, str(path), save_as_external_data=False)
    ios = []
    for i, inp in enumerate(inputs):
        arrays = dict(inp) | {out_names[0]: _run(module, name, inp)}  # inputs and any extra arrays
        io_path = out / (f"{name}.io.npz" if i == 0 else f"{name}.io{i + 1}.npz")
        np.savez(io_path, **arrays)
        ios.append(io_path)
    ref = np.load(ios[0])

    def shapes(names):
        return [{"name": n, "shape": [axes.get(n, {}).get(i, d) for i, d in enumerate(ref[n].shape)],
                 "dtype": "int64" if ref[n].dtype == np.int64 else "float32"} for n in names]

    return {"file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size, "io": ios[0].name,
            "io_sha256": sha256(ios[0]), "io_extra": {p.name: sha256(p) for p in ios[1:]},
            "inputs": shapes(in_names), "outputs": shapes(out_names)}


def check_model(out: Path, name: str, io_files: list[str]) -> dict:
    """Max |onnx - torch| over the io files with onnx's reference evaluator and onnxruntime (None if absent)."""
    from onnx.reference import ReferenceEvaluator

    in_names, out_names, _ = SPECS[name]
    ref_eval = ReferenceEvaluator(str(out / f"{name}.onnx"))
    try:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(out / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    except ImportError:
        sess = None
    res = {"onnx_reference_max_abs": 0.0, "onnxruntime_max_abs": None if sess is None else 0.0}
    for f in io_files:
        ref = np.load(out / f)
        feeds = {k: ref[k] for k in in_names}
        for key, runner in (("onnx_reference_max_abs", ref_eval), ("onnxruntime_max_abs", sess)):
            if runner is None:
                continue
            got = runner.run(None if runner is ref_eval else out_names, feeds)[0]
            want = ref[out_names[0]]
            if not np.allclose(got, want, atol=ONNX_TOLERANCE, rtol=ONNX_TOLERANCE):
                raise AssertionError(f"{name} {f}: {key} differs from torch by {np.max(np.abs(got - want))}")
            res[key] = max(res[key], float(np.max(np.abs(got - want))))
    return res


def reference_inputs(model, mesh: dict, cfg, seed: int = 0) -> tuple[list[dict], list[dict]]:
    """Encoder inputs at (P, M) and (P/2, M/2); denoiser inputs at level 3 and level D of the mesh, t = 0.5 / 0.8."""
    enc = []
    for p, m in ((cfg.points, cfg.condition_tokens), (cfg.points // 2, cfg.condition_tokens // 2)):
        pts, qs = condition_inputs(mesh["points"], p, m, None)
        enc.append({"points": pts, "queries": qs})
    cond = _run(ConditionEncoderExport(model.encoder), ENCODER, enc[0])
    cloud = near_cloud(mesh["points"], cfg, enc[0]["points"], None)
    rng = np.random.default_rng(seed)
    dn = []
    for level, t in ((min(3, cfg.depth), 0.5), (cfg.depth, 0.8)):
        parents, occ = level_tokens(mesh["cells"], cfg.depth, level)
        x0 = bits_of(occ)
        xt = (1 - t) * x0 + t * rng.standard_normal(x0.shape).astype(np.float32)
        dn.append({"bits": xt.astype(np.float32), "t": np.array([t], np.float32),
                   "level": np.array([level], np.int64), "parents": node_centres(parents, level - 1),
                   "near": child_distances(parents, level, cloud),
                   "condition": cond, "faces": np.array([len(mesh["faces"])], np.float32),
                   "near_points": cloud})  # not an input: lets Rust check `near`
    return enc, dn


def export_vertex(checkpoint, out, data, val_split: str = "val") -> tuple[dict, dict, dict]:
    """Exports both vertex models into `out`; returns (entries, checks, checkpoint)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model, ck = load_vertex(checkpoint)
    cfg = model.cfg
    val = MeshDataset(data, val_split, points=True)
    mesh = min(val.meshes, key=lambda m: (abs(len(m["positions"]) - IO_TARGET_VERTICES), m["id"]))
    enc_in, dn_in = reference_inputs(model, mesh, cfg)
    models = {ENCODER: export_model(ConditionEncoderExport(model.encoder), ENCODER, enc_in, out),
              DENOISER: export_model(VertexDenoiserExport(model.denoiser), DENOISER, dn_in, out)}
    checks = {}
    for name, entry in models.items():
        entry["reference_mesh"] = mesh["id"]
        checks[name] = check_model(out, name, [entry["io"], *entry["io_extra"]])
    return models, checks, ck


def training_info(ck: dict) -> dict:
    return {"stage": ck.get("stage"), "steps": ck["step"], "seconds": round(ck["seconds"], 1),
            "hardware": ck.get("hardware"), "seed": ck.get("seed"), "world": ck.get("world"),
            "target_steps": ck["config"]["train"]["steps"], "config": ck["config"], "val": ck.get("val")}


VERTEX_DIMS = ("points", "near_points", "condition_tokens", "condition_width", "vertex_width", "vertex_layers",
               "vertex_heads", "condition_encoder_layers")


def topology_part(topology: Path, out: Path) -> dict:
    """The topology half of the manifest of `topology` (a topology export or a whole generation bundle), its
    files copied into `out` (made empty first)."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    topo = json.loads((topology / "manifest.json").read_text())
    topo["models"] = {k: v for k, v in topo["models"].items() if k.startswith("topology_")}
    topo["training"] = topo["training"].get("topology", topo["training"])
    topo["checks"] = {k: v for k, v in topo.get("checks", {}).items() if k.startswith("topology_")}
    topo["metrics"] = {k: v for k, v in topo["metrics"].items() if k != "vertex"}
    for k in VERTEX_DIMS:
        topo["dims"].pop(k, None)
    topo["sampler"].pop("vertex", None)
    copy_files(topology, topo["models"], out)
    return topo


def copy_files(src: Path, models: dict, out: Path) -> None:
    for entry in models.values():
        for f in (entry["file"], entry.get("io"), *entry.get("io_extra", [])):
            if f:
                shutil.copy2(src / f, out / f)


def assemble_bundle(checkpoint, topology, out, data, evaluation: dict | None = None, note: str | None = None,
                    name: str | None = None, steps: int | None = None, selection: str = "threshold") -> dict:
    """`out` = the topology bundle's models and manifest entries + the exported vertex models."""
    out, topology = Path(out), Path(topology)
    topo = topology_part(topology, out)
    models, checks, ck = export_vertex(checkpoint, out, data)
    cfg = ck["config"]["vertex"]
    teacher = None
    if ck.get("stage") == "student":
        teacher = torch.load(ck["teacher_path"], map_location="cpu", weights_only=False)
    ds = next(iter(ck.get("dataset", {}).values()), {})
    vertex_ds = {"dataset_json_sha256": ds.get("dataset_json_sha256"), "manifest_sha256": ds.get("manifest_sha256"),
                 "meshes": ds.get("meshes"), "data_dir": ds.get("data_dir")}
    if steps is None:
        steps = ck["config"]["train"]["student_steps"] if ck.get("stage") == "student" else \
            ck["config"]["train"]["teacher_steps"]
    manifest = {
        "format": BUNDLE_FORMAT,
        "name": name or out.name,
        "dims": topo["dims"] | {"points": cfg["points"], "condition_tokens": cfg["condition_tokens"],
                                "condition_width": cfg["condition_width"], "vertex_width": cfg["width"],
                                "vertex_layers": cfg["layers"], "vertex_heads": cfg["heads"],
                                "condition_encoder_layers": cfg["encoder_layers"]}
                | ({"near_points": cfg["near_points"]} if cfg.get("near_points", 0) > 0 else {}),
        "models": topo["models"] | models,
        "checks": topo.get("checks", {}) | checks,
        "sampler": topo["sampler"] | {"vertex": {
            "steps": steps, "sampler": "euler", "model": ck.get("stage"), "selection": selection,
            "consistency": "every occupied parent keeps at least one child: no bit > 0 -> set the argmax",
            "selections": "threshold: bits > 0; budget: per level the round(sum p) likeliest children "
                          "(p = (bits + 1) / 2), at most faces / 2, and the decoder keeps the faces strongest "
                          "faces and 3 faces / 2 strongest edges",
            "faces": "face budget input: target face count of the final mesh (default: about 2x the vertices)",
            "queries": "farthest point sampling of the points' xyz, start index 0"}},
        "dataset": topo["dataset"],
        "training": {"topology": topo["training"],
                     "vertex": {"shipped": training_info(ck)}
                     | ({"teacher": training_info(teacher)} if teacher else {})},
        "metrics": topo["metrics"] | {"vertex": evaluation or {}},
        "note": note,
        "exported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if vertex_ds["manifest_sha256"] != topo["dataset"].get("manifest_sha256"):
        manifest["dataset_vertex"] = vertex_ds  # the vertex stage was trained on other shards: keep both
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def swap_topology(vertex_bundle, topology, out, note: str | None = None, name: str | None = None) -> dict:
    """`out` = the vertex models of the generation bundle `vertex_bundle` with their manifest entries, unchanged,
    + the topology models of `topology`: a retrained topology stage ships beside the vertex stage as it is."""
    out, topology, vertex_bundle = Path(out), Path(topology), Path(vertex_bundle)
    vb = json.loads((vertex_bundle / "manifest.json").read_text())
    if "vertex" not in vb.get("training", {}):
        raise SystemExit(f"{vertex_bundle}: not a generation bundle (no vertex stage in its manifest)")
    topo = topology_part(topology, out)
    vertex_models = {k: v for k, v in vb["models"].items() if not k.startswith("topology_")}
    copy_files(vertex_bundle, vertex_models, out)
    manifest = {
        "format": BUNDLE_FORMAT,
        "name": name or out.name,
        "dims": topo["dims"] | {k: vb["dims"][k] for k in VERTEX_DIMS if k in vb["dims"]},
        "models": topo["models"] | vertex_models,
        "checks": topo.get("checks", {}) | {k: v for k, v in vb.get("checks", {}).items() if k in vertex_models},
        "sampler": topo["sampler"] | {"vertex": vb["sampler"]["vertex"]},
        "dataset": topo["dataset"],
        "training": {"topology": topo["training"], "vertex": vb["training"]["vertex"]},
        "metrics": topo["metrics"] | {"vertex": vb["metrics"].get("vertex", {})},
        "note": note,
        "exported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    vertex_ds = vb.get("dataset_vertex", vb["dataset"])
    if vertex_ds.get("manifest_sha256") != topo["dataset"].get("manifest_sha256"):
        manifest["dataset_vertex"] = vertex_ds
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def merge_evaluations(evals: list[dict]) -> dict:
    """Several `vertex.eval` results (same val meshes) -> one: the union of the models, all budget curves."""
    out = {"meshes": evals[0]["meshes"], "models": {},
           "baselines": next((e["baselines"] for e in evals if e.get("baselines")), {})}
    for e in evals:
        if e["meshes"] != out["meshes"]:
            raise SystemExit("the evaluations were run on different val meshes")
        out["models"] |= e["models"]
        if "budget" in e:
            out.setdefault("budgets", []).append(e["budget"])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = ap.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="vertex checkpoint (student or teacher) to export")
    source.add_argument("--vertex-bundle", help="generation bundle whose vertex models are kept as they are (the "
                                                "--eval, --steps and --selection of its manifest with them)")
    ap.add_argument("--data", help="shards (with --checkpoint); the reference mesh comes from the val split")
    ap.add_argument("--topology", required=True,
                    help="bundle folder to take the topology models from (a topology export or a generation bundle)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--eval", action="append", default=[],
                    help="JSON written by `nexus_training.vertex.eval`, stored as metrics.vertex (repeat to merge)")
    ap.add_argument("--note", help="free text stored in the manifest (e.g. how far training got)")
    ap.add_argument("--name")
    ap.add_argument("--steps", type=int, help="sampler.vertex.steps (default: the config's student / teacher steps)")
    ap.add_argument("--selection", default="threshold", choices=SELECTIONS, help="sampler.vertex.selection")
    a = ap.parse_args(argv)
    if a.vertex_bundle:
        if a.eval or a.steps is not None or a.selection != "threshold":
            ap.error("--vertex-bundle keeps that bundle's evaluation, steps and selection: "
                     "drop --eval, --steps and --selection")
        m = swap_topology(a.vertex_bundle, a.topology, a.out, a.note, a.name)
    else:
        if not a.data:
            ap.error("--checkpoint needs --data")
        ev = merge_evaluations([json.loads(Path(p).read_text()) for p in a.eval]) if a.eval else None
        m = assemble_bundle(a.checkpoint, a.topology, a.out, a.data, ev, a.note, a.name, a.steps, a.selection)
    size = sum(p.stat().st_size for p in Path(a.out).iterdir() if p.is_file())
    print(json.dumps({"out": a.out, "bytes": size, "checks": m["checks"]}, indent=1))


if __name__ == "__main__":
    main()
