"""Export of a topology predictor checkpoint into a generation bundle (`topology_predictor` of engine/contract.json).

    python -m nexus_training.predictor.export --checkpoint runs/predictor/ckpt.pt --data SHARDS \
        --bundle ../models/nexus-tiny [--out DIR] [--eval OUT/summary.json] [--note TEXT]

The graph takes the features of `features.mesh_features` (which nexus-core mirrors, tests/golden/
predictor_features.json) and gives the edge and face embeddings (V, ce + cf). The bundle gains the model, two
reference files (`topology_predictor.io.npz` and `.io2.npz`, from two val meshes at the pipeline's farthest point
vertices, with the raw vertices, points and normals the features were computed from, so that the engine's test
checks core's features and tract's run together), `dims.predictor_*`, the run under `training.topology.predictor`
and, with `--eval`, a `predictor_eval.py` summary under `metrics.topology_predictor`. The bundle's other models and
entries are kept as they are; without `--out` the bundle is updated in place.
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

from .. import contract
from ..data import MeshDataset
from ..bundle import ONNX_TOLERANCE, sha256, to_onnx, training_record
from . import features as feat
from .remesh import farthest_vertices
from .train import PredictorCollate, PredictorTrainConfig, load_predictor

NAME = "topology_predictor"
REFERENCE_VERTICES = (40, 150)  # the two reference files: the val meshes whose farthest point vertices are nearest
REFERENCE_POINTS = 2048  # surface samples kept in a reference file (the pipeline gives up to 8,192)


def reference_case(mesh: dict, cfg) -> dict:
    """The model inputs (contract names and dtypes) of one mesh at the pipeline's vertices, with the raw inputs of
    the features (`vertices`, `points`, `normals`)."""
    points = mesh["points"][:REFERENCE_POINTS]
    vertices = farthest_vertices(points[:, :3], max(3, len(mesh["faces"]) // 2))
    m = {"positions": vertices, "points": points, "faces": np.zeros((0, 3), np.int64)}
    m["features"] = feat.mesh_features(vertices, points, cfg.neighbours, cfg.surface)
    b = PredictorCollate(PredictorTrainConfig(), 0)([m])
    inputs = {"positions": b["positions"].numpy().astype(np.float32), "neighbours": b["neighbours"].numpy(),
              "neighbour_mask": b["neighbour_mask"].numpy().astype(bool),
              "scale": b["scale"].numpy().astype(np.float32), "pair": b["pair"].numpy().astype(np.float32),
              "surface": b["surface"].numpy().astype(np.float32), "colour": b["colour"].numpy().astype(np.int64)}
    return inputs | {"vertices": vertices, "points": points[:, :3].copy(), "normals": points[:, 3:].copy()}


def export_predictor(model, cases: list[dict], out: Path) -> tuple[dict, dict]:
    """Writes out/topology_predictor.onnx and one reference file per case; returns (manifest entry, checks)."""
    in_names, out_names, axes = contract.spec(NAME)
    proto = to_onnx(model, NAME, tuple(torch.from_numpy(cases[0][k]) for k in in_names))
    path = out / f"{NAME}.onnx"
    onnx.save_model(proto, str(path), save_as_external_data=False)
    from onnx.reference import ReferenceEvaluator

    evaluator, worst, ios = ReferenceEvaluator(str(path)), 0.0, []
    for i, case in enumerate(cases):
        for n in in_names:
            if str(case[n].dtype) != contract.dtype(NAME, n):
                raise AssertionError(f"{NAME}.{n} is {case[n].dtype}, the contract says {contract.dtype(NAME, n)}")
        with torch.no_grad():
            want = model(*(torch.from_numpy(case[k]) for k in in_names)).numpy().astype(np.float32)
        got = evaluator.run(None, {k: case[k] for k in in_names})[0]
        if not np.allclose(got, want, atol=ONNX_TOLERANCE, rtol=ONNX_TOLERANCE):
            raise AssertionError(f"{NAME}: the ONNX graph differs from torch by {np.max(np.abs(got - want))}")
        worst = max(worst, float(np.max(np.abs(got - want))))
        io_path = out / (f"{NAME}.io.npz" if i == 0 else f"{NAME}.io{i + 1}.npz")
        np.savez(io_path, **case, **{out_names[0]: want})
        ios.append(io_path)
    first = cases[0] | {out_names[0]: np.zeros((len(cases[0]["positions"]), 1), np.float32)}
    spec = lambda names: [{"name": n, "shape": [axes.get(n, {}).get(j, d) for j, d in enumerate(first[n].shape)],  # noqa: E731
                           "dtype": contract.dtype(NAME, n)} for n in names]
    outputs = spec(out_names)
    outputs[0]["shape"][1] = model.cfg.edge_width + model.cfg.face_width
    entry = {"file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size, "io": ios[0].name,
             "io_sha256": sha256(ios[0]), "io_extra": {p.name: sha256(p) for p in ios[1:]},
             "inputs": spec(in_names), "outputs": outputs}
    return entry, {"onnx_reference_max_abs": worst}


def add_to_bundle(checkpoint, data, bundle, out=None, evaluation: dict | None = None, note: str | None = None,
                  recipe: str | None = None) -> dict:
    bundle = Path(bundle)
    out = Path(out) if out else bundle
    if out != bundle:
        shutil.copytree(bundle, out, dirs_exist_ok=True)
    manifest = json.loads((out / "manifest.json").read_text())
    model, ck = load_predictor(checkpoint)
    cfg = model.cfg
    ds = next(iter(ck.get("dataset", {}).values()), {})
    if ds.get("manifest_sha256") != manifest.get("dataset", {}).get("manifest_sha256"):
        raise SystemExit(f"{checkpoint} was trained on other data than the bundle's models (dataset manifest "
                         f"{ds.get('manifest_sha256')} against {manifest.get('dataset', {}).get('manifest_sha256')})")
    if cfg.depth != manifest["dims"]["depth"]:
        raise SystemExit(f"the predictor's depth {cfg.depth} is not the bundle's {manifest['dims']['depth']}")
    val = MeshDataset(data, "val", 4000, points=True).meshes
    chosen = [min(val, key=lambda m: (abs(len(m["faces"]) // 2 - v), m["id"])) for v in REFERENCE_VERTICES]
    cases = [reference_case(m, cfg) for m in chosen]
    entry, checks = export_predictor(model, cases, out)
    entry["reference_meshes"] = [m["id"] for m in chosen]
    manifest["models"][NAME] = entry
    manifest["dims"] |= {"predictor_edge_width": cfg.edge_width, "predictor_face_width": cfg.face_width,
                         "predictor_neighbours": cfg.neighbours, "predictor_surface": cfg.surface,
                         "predictor_width": cfg.width, "predictor_layers": cfg.layers}
    manifest.setdefault("checks", {})[NAME] = checks
    # beside the other topology models' runs (training.topology of a generation bundle, which assembling keeps)
    training = manifest.setdefault("training", {})
    (training.setdefault("topology", {}) if "vertex" in training else training)["predictor"] = training_record(ck)
    if evaluation is not None:
        manifest.setdefault("metrics", {})[NAME] = evaluation
    if note:  # after the notes of the bundle's other models
        manifest["note"] = "; ".join(n for n in (manifest.get("note"), note) if n)
    if recipe:  # the script that builds the whole bundle, this export its last step
        manifest["recipe"] = recipe
    manifest["exported_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="the predictor's checkpoint (predictor.train)")
    ap.add_argument("--data", required=True, help="shards; the reference meshes come from the val split")
    ap.add_argument("--bundle", required=True, help="the generation bundle that gains the predictor")
    ap.add_argument("--out", help="write the bundle here instead of updating --bundle in place")
    ap.add_argument("--eval", help="summary.json of scripts/predictor_eval.py, stored as metrics.topology_predictor")
    ap.add_argument("--note", help="free text appended to the manifest's note")
    ap.add_argument("--recipe", help="the script that built the whole bundle, recorded as the manifest's recipe")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    ev = json.loads(Path(a.eval).read_text()) if a.eval else None
    m = add_to_bundle(a.checkpoint, a.data, a.bundle, a.out, ev, a.note, a.recipe)
    print(json.dumps({"out": a.out or a.bundle, "model": m["models"][NAME]["bytes"], "checks": m["checks"][NAME]}))


if __name__ == "__main__":
    main()
