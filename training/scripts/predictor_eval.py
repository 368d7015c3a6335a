"""The topology predictor given the true vertices, decoded by the Rust CLI, scored on the mesh a user gets.

    python scripts/predictor_eval.py --checkpoint runs/predictor/ckpt.pt --shards SHARDS --data ../../shared/data \
        --out /tmp/pred-eval [--decode surface|cap2|threshold] [--meshes 96]

With --shipped instead of --checkpoint, the shipped stage (`nexus topology generate`, the bundle's denoiser) is
scored the same way, for the comparison. For each val mesh of SHARDS (its quantized vertices and its surface samples with normals): the predictor's
embeddings go to OUT/npz/ with the shard's surface samples (the surface decoding's evidence, as `nexus generate` reads
the input points; `--evidence-scale 0` for the embeddings alone), `nexus topology decode` decodes and orients them
(`--decode surface`, or `--faces-per-edge 2`,
or the paper's threshold) into OUT/pred/<id>.obj, and `nexus eval` compares OUT/pred with the original meshes
(CD, HD, ECD, NC at 50,000 samples). Face and edge F1 are against the quantized true faces (the vertex sets are the
same), with the share of non-manifold and boundary edges and #F against the true #F. Prints one JSON summary (means
over meshes, F1 micro-averaged) and writes OUT/summary.json and OUT/table.jsonl.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nexus_training.data import MeshDataset  # noqa: E402
from nexus_training.losses import _keys, unique_edges  # noqa: E402
from nexus_training.predictor.remesh import dual_faces, farthest_vertices  # noqa: E402
from nexus_training.predictor.train import attach_features, embeddings, load_predictor  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DECODES = {"surface": ["--decode", "surface"], "cap2": ["--decode", "threshold", "--faces-per-edge", "2"],
           "threshold": ["--decode", "threshold"]}


def edge_stats(faces: np.ndarray) -> tuple[float, float]:
    """(share of edges with more than two faces, share with exactly one)."""
    if len(faces) == 0:
        return 0.0, 0.0
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]]), 1)
    _, count = np.unique(e, axis=0, return_counts=True)
    return float((count > 2).mean()), float((count == 1).mean())


def read_obj_faces(path: Path) -> np.ndarray:
    """The 0-based faces of an OBJ that `nexus` wrote (triangles, `f a b c`)."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("f ")]
    return np.asarray([[int(c.split("/")[0]) - 1 for c in r] for r in rows], np.int64).reshape(-1, 3)


def f1(tp: int, pred: int, true: int) -> float:
    return 2 * tp / (pred + true) if pred + true else 1.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", help="the predictor's checkpoint")
    ap.add_argument("--shipped", action="store_true",
                    help="score the shipped topology stage instead (`nexus topology generate` of each mesh)")
    ap.add_argument("--remeshed-target", action="store_true",
                    help="with --vertices farthest: score the predictor's training target for those vertices "
                         "(remesh.dual_faces of the true mesh) instead of a model")
    ap.add_argument("--shards", required=True)
    ap.add_argument("--data", required=True, help="the dataset folder (its meshes/ holds the originals)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--decode", choices=sorted(DECODES), default="surface")
    ap.add_argument("--min-face-probability", type=float)
    ap.add_argument("--vertices", choices=("true", "farthest"), default="true",
                    help="the mesh's own vertices, or faces / 2 of its surface samples by farthest point sampling "
                         "(the pipeline's default; F1 is then not measured)")
    ap.add_argument("--evidence-scale", type=float, help="`--evidence-scale` of the surface decoding (0: no points)")
    ap.add_argument("--min-learned-probability", type=float,
                    help="`--min-learned-probability` of the surface decoding (1: the evidence alone)")
    ap.add_argument("--meshes", type=int, default=96)
    ap.add_argument("--max-vertices", type=int, default=4000)
    ap.add_argument("--nexus", default=str(REPO / "target" / "release" / "nexus"))
    args = ap.parse_args(argv)
    if args.shipped + args.remeshed_target + (args.checkpoint is not None) != 1:
        raise SystemExit("give one of --checkpoint, --shipped and --remeshed-target")
    if args.remeshed_target and args.vertices != "farthest":
        raise SystemExit("--remeshed-target needs --vertices farthest")
    if args.shipped and args.vertices == "farthest":
        raise SystemExit("--vertices farthest needs --checkpoint (the shipped stage reads the mesh's own vertices)")
    torch.set_num_threads(1)
    out = Path(args.out)
    ds = MeshDataset(args.shards, "val", args.max_vertices, limit=args.meshes, points=True)
    if args.vertices == "farthest":
        for m in ds.meshes:
            truth = m["positions"], m["faces"]
            m["positions"] = farthest_vertices(m["points"][:, :3], max(3, len(m["faces"]) // 2))
            if args.remeshed_target:
                near = np.linalg.norm(m["positions"][:, None] - m["points"][None, :, :3], axis=-1).argmin(1)
                m["target"] = dual_faces(m["positions"], m["points"][near, 3:], *truth, np.random.default_rng(0))
            # the true faces index the true vertices: kept as a count only
            m["true_faces"], m["faces"] = len(m["faces"]), np.zeros((0, 3), np.int64)
    if args.shipped or args.remeshed_target:
        model, ck = None, {}
    else:
        model, ck = load_predictor(args.checkpoint)
        attach_features(ds.meshes, model.cfg)
    rows = []
    totals = {"edge_tp": 0, "edge_pred": 0, "edge_true": 0, "face_tp": 0, "face_pred": 0, "face_true": 0}
    for m in ds.meshes:
        obj = out / "pred" / f"{m['id'].split('/', 1)[1]}.obj"
        obj.parent.mkdir(parents=True, exist_ok=True)
        if args.remeshed_target:
            lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in m["positions"]]
            lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in m["target"]]
            obj.write_text("\n".join(lines) + "\n")
            cmd = None
        elif args.shipped:
            # its OBJ holds the mesh's quantized vertices in the shard's (Morton) order
            source = sorted((Path(args.data) / "meshes").glob(m["id"] + ".*"))
            cmd = [args.nexus, "topology", "generate", str(source[0]), "-o", str(obj)] + DECODES[args.decode]
        else:
            ze, zf = embeddings(model, m)
            npz = out / "npz" / f"{m['id']}.npz"
            npz.parent.mkdir(parents=True, exist_ok=True)
            # the shard's surface samples: the surface decoding's evidence, as in `nexus generate`
            np.savez(npz, positions=m["positions"], edge=ze.numpy(), face=zf.numpy(),
                     points=m["points"][:, :3], normals=m["points"][:, 3:])
            cmd = [args.nexus, "topology", "decode", str(npz), "-o", str(obj), "--json"] + DECODES[args.decode]
        for flag, value in (("--min-face-probability", args.min_face_probability),
                            ("--evidence-scale", args.evidence_scale),
                            ("--min-learned-probability", args.min_learned_probability)):
            if value is not None and cmd is not None:
                cmd += [flag, str(value)]
        res = subprocess.run(cmd, capture_output=True, text=True) if cmd else None
        if res is not None and res.returncode != 0:
            rows.append({"id": m["id"], "error": res.stderr.strip()})
            continue
        if res is None:
            faces = m["target"]
        else:
            faces = read_obj_faces(obj) if args.shipped else np.asarray(json.loads(res.stdout)["faces"], np.int64)
        faces = faces.reshape(-1, 3)
        V = len(m["positions"])
        pe, te = unique_edges(faces), unique_edges(m["faces"])
        etp = int(np.isin(pe[:, 0] * V + pe[:, 1], te[:, 0] * V + te[:, 1]).sum())
        ftp = int(np.isin(_keys(faces, V), _keys(m["faces"], V)).sum())
        nm, bd = edge_stats(faces)
        row = {"id": m["id"], "vertices": V, "faces": len(faces), "true_faces": m.get("true_faces", len(m["faces"])),
               "face_f1": f1(ftp, len(faces), len(m["faces"])), "edge_f1": f1(etp, len(pe), len(te)),
               "non_manifold_share": nm, "boundary_share": bd}
        for k, v in (("edge_tp", etp), ("edge_pred", len(pe)), ("edge_true", len(te)), ("face_tp", ftp),
                     ("face_pred", len(faces)), ("face_true", row["true_faces"])):
            totals[k] += v
        if args.vertices == "farthest":  # other vertices than the mesh's: no shared index to score faces by
            row["face_f1"] = row["edge_f1"] = None
        rows.append(row)
    res = subprocess.run([args.nexus, "eval", str(out / "pred"), str(Path(args.data) / "meshes" / "val"), "--json"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"nexus eval failed: {res.stderr.strip()}")
    ev = json.loads(res.stdout)
    by_id = {r["path"]: r for r in ev.get("meshes", [])}
    for r in rows:
        e = by_id.get(r["id"].split("/", 1)[1])
        if e and "cd" in e:
            r |= {k: e[k] for k in ("cd", "hd", "ecd", "nc") if k in e}
    ok = [r for r in rows if "error" not in r]

    def mean(key):
        vals = [r[key] for r in ok if key in r]
        return float(np.mean(vals)) if vals else None

    summary = {"checkpoint": "shipped" if args.shipped else "remeshed target" if args.remeshed_target else str(args.checkpoint), "step": ck.get("step"), "train_seconds": ck.get("seconds"),
               "decode": args.decode, "meshes": len(rows), "failures": len(rows) - len(ok),
               "vertices": args.vertices,
               **({} if args.vertices == "farthest" else {
                   "face_f1": f1(totals["face_tp"], totals["face_pred"], totals["face_true"]),
                   "edge_f1": f1(totals["edge_tp"], totals["edge_pred"], totals["edge_true"])}),
               "faces_ratio": totals["face_pred"] / max(1, totals["face_true"]),
               **{k: mean(k) for k in ("cd", "hd", "ecd", "nc", "non_manifold_share", "boundary_share", "faces",
                                       "true_faces")}}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with open(out / "table.jsonl", "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
