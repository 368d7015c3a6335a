#!/usr/bin/env python3
"""Evaluate mesh generators on a data split, after the paper's protocol.

For every mesh of the split (at most --max-faces faces): the ground truth is
normalized (bounding-box centre at the origin, longest side spanning
[-1, 1]) into OUT/gt/, and `nexus sample` draws the input point cloud with
normals into OUT/points/. Each method turns those points into a mesh at the
true face count (OUT/<method>/), `nexus eval` compares the folder with
OUT/gt/ (set mode), and the run writes:

  OUT/table.csv      one row per (mesh, method): status, CD, HD, ECD, NC, #V, #F, seconds, error
  OUT/summary.json   per method: mean and median of each metric, failures, overall and per face bucket
  OUT/summary.md     the same as Markdown tables
  OUT/run.json       the command, versions and the list of files used
  OUT/renders/*.png  input points, each method, ground truth, side by side

Methods: `ours` (`nexus generate`; reported unavailable when the binary
lacks the subcommand), `poisson` (screened Poisson, density-trimmed) and
`bpa` (ball pivoting), the last two with open3d and QEM decimation.

    python tools/eval_set.py --data ../shared/data --split val --out /work/eval-val
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

# open3d's OpenMP loops: one thread unless the caller says otherwise.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402

from evaluation import baselines, dataset, summary  # noqa: E402
from evaluation.geometry import BALL_RADIUS_FACTORS, normalize  # noqa: E402
from evaluation.nexus_cli import Nexus, NexusError  # noqa: E402
from evaluation.render import Panel, render_row  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
# `topology` is the topology stage alone, given each mesh's true (quantized)
# vertices: `nexus topology generate`, not a method a user would pick.
ALL_METHODS = ("ours", "poisson", "bpa", "topology")


def default_nexus() -> Path:
    target = os.environ.get("CARGO_TARGET_DIR") or str(REPO / "target")
    return Path(target) / "release" / "nexus"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, required=True, help="data folder with manifest.jsonl and meshes/")
    p.add_argument("--split", default="val")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    p.add_argument("--methods", default=",".join(ALL_METHODS), help=f"comma-separated, of {ALL_METHODS}")
    p.add_argument("--max-faces", type=int, default=2000, help="skip meshes with more faces (default 2000)")
    p.add_argument("--limit", type=int, help="evaluate N meshes spread over the sorted list")
    p.add_argument("--ids", help="comma-separated mesh ids (path under meshes/ without extension)")
    p.add_argument("--points", type=int, default=2048, help="input points per mesh (default 2048)")
    p.add_argument("--seed", type=int, default=0, help="seed of sampling and generation")
    p.add_argument("--samples", type=int, default=50_000, help="surface samples per mesh in `nexus eval`")
    p.add_argument(
        "--poisson-trim",
        type=float,
        default=baselines.POISSON_DENSITY_QUANTILE,
        help=f"trim Poisson vertices below this density quantile (default {baselines.POISSON_DENSITY_QUANTILE})",
    )
    p.add_argument("--nexus", type=Path, default=default_nexus(), help="the nexus binary")
    p.add_argument("--bundle", type=Path, help="model bundle of `nexus generate` (default: its own)")
    p.add_argument("--selection", choices=("threshold", "budget"), help="`nexus generate --selection` (default: the bundle's)")
    p.add_argument("--faces-per-edge", type=int, help="`--faces-per-edge` of ours and topology (default: no cap)")
    p.add_argument("--min-face-probability", type=float,
                   help="`--min-face-probability` of ours and topology (default: the paper's rule)")
    p.add_argument("--decode", choices=("surface", "threshold"),
                   help="`--decode` of ours and topology (default: nexus's, the surface)")
    p.add_argument("--evidence-scale", type=float,
                   help="`--evidence-scale` of ours and topology (the surface decoding; 0: no input points)")
    p.add_argument("--min-learned-probability", type=float,
                   help="`--min-learned-probability` of ours and topology (the surface decoding; 1: the points alone)")
    p.add_argument("--topology", choices=("predictor", "latent"),
                   help="`nexus generate --topology` of ours (default: the bundle's, the predictor where it has one)")
    p.add_argument("--vertices", choices=("farthest", "learned"),
                   help="`nexus generate --vertices` of ours (default: its own, farthest)")
    p.add_argument("--cover", type=float,
                   help="`nexus generate --cover` of ours, with `--vertices learned` (default: off)")
    p.add_argument("--topology-samples", type=int,
                   help="`--topology-samples` of ours and topology (default: the bundle's)")
    p.add_argument("--topology-steps", type=int,
                   help="flow steps of the topology latents in ours and topology (default: the bundle's)")
    p.add_argument("--timeout", type=float, default=600.0, help="seconds per `nexus generate`")
    p.add_argument("--renders", type=int, default=4, help="render N meshes spread over face counts")
    p.add_argument("--render-ids", help="comma-separated ids to render instead")
    p.add_argument(
        "--reuse",
        action="store_true",
        help="keep inputs and successful outputs of an earlier run in OUT (failures are retried)",
    )
    args = p.parse_args(argv)
    args.methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in args.methods if m not in ALL_METHODS]
    if bad or not args.methods:
        p.error(f"--methods: unknown {bad}; choose from {ALL_METHODS}")
    for name in ("points", "samples", "max_faces"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1")
    if not 0.0 <= args.poisson_trim < 1.0:
        p.error(f"--poisson-trim must be in [0, 1), got {args.poisson_trim}")
    for name in ("ids", "render_ids"):
        value = getattr(args, name)
        setattr(args, name, [s.strip() for s in value.split(",") if s.strip()] if value else None)
    return args


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    mesh = o3d.io.read_triangle_mesh(str(path))
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    if len(v) == 0:
        raise ValueError(f"{path}: no vertices (unreadable or empty)")
    return v, f


def write_mesh(path: Path, positions: np.ndarray, faces: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(positions, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(faces, dtype=np.int32)),
    )
    if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False, compressed=False):
        raise OSError(f"could not write {path}")


def prepare_inputs(args: argparse.Namespace, nexus: Nexus, items: list[dataset.Item]) -> dict[str, int]:
    """Normalized ground truth in OUT/gt, points in OUT/points; true face counts."""
    true_faces = {}
    for k, item in enumerate(items, 1):
        gt = args.out / "gt" / f"{item.id}.ply"
        pts = args.out / "points" / f"{item.id}.ply"
        if not (args.reuse and gt.is_file()):
            v, f = read_mesh(item.file)
            write_mesh(gt, normalize(v), f)
        faces = len(read_mesh(gt)[1])
        if faces != item.faces:
            log(f"note: {item.id} has {faces} faces in its file, {item.faces} in the manifest; using {faces}")
        true_faces[item.id] = faces
        if not (args.reuse and pts.is_file()):
            pts.parent.mkdir(parents=True, exist_ok=True)
            try:
                nexus.sample(gt, pts, args.points, args.seed)
            except NexusError as e:
                raise NexusError(f"sampling the input points of {item.id}: {e}") from e
        if k % 20 == 0 or k == len(items):
            log(f"inputs: {k}/{len(items)}")
    return true_faces


def run_method(
    method: str, args: argparse.Namespace, nexus: Nexus, items: list[dataset.Item], true_faces: dict[str, int]
) -> dict[str, dict[str, Any]]:
    """Generates every mesh; per id `{"seconds", "error"}` (error None when it worked)."""
    out_dir, log_dir = args.out / method, args.out / "logs" / method
    if not args.reuse:
        shutil.rmtree(out_dir, ignore_errors=True)
        shutil.rmtree(log_dir, ignore_errors=True)
    results = {}
    for k, item in enumerate(items, 1):
        out, log_file = out_dir / f"{item.id}.ply", log_dir / f"{item.id}.json"
        if args.reuse and log_file.is_file() and out.is_file():
            record = json.loads(log_file.read_text())
            if record.get("error") is None:
                results[item.id] = record
                continue
        out.parent.mkdir(parents=True, exist_ok=True)
        points = args.out / "points" / f"{item.id}.ply"
        faces = true_faces[item.id]
        record: dict[str, Any] = {"seconds": None, "error": None}
        start = time.perf_counter()
        try:
            # the options ours and topology share (`--name value` of both commands)
            shared = dict(bundle=args.bundle, faces_per_edge=args.faces_per_edge,
                          topology_samples=args.topology_samples, min_face_probability=args.min_face_probability,
                          decode=args.decode, evidence_scale=args.evidence_scale,
                          min_learned_probability=args.min_learned_probability)
            if method == "ours":
                record["report"] = nexus.generate(points, out, faces, args.seed, selection=args.selection,
                                                   topology_steps=args.topology_steps, vertices=args.vertices,
                                                   topology=args.topology,
                                                   cover=args.cover, **shared)
            elif method == "topology":
                gt = args.out / "gt" / f"{item.id}.ply"
                record["report"] = nexus.topology_generate(gt, out, args.seed, steps=args.topology_steps, **shared)
            else:
                pc = o3d.io.read_point_cloud(str(points))
                if not pc.has_normals() or len(pc.points) == 0:
                    raise ValueError(f"{points} has no points with normals")
                if method == "poisson":
                    mesh = baselines.poisson(pc, faces, args.poisson_trim)
                else:
                    mesh = baselines.ball_pivoting(pc, faces)
                if len(mesh.triangles) == 0:
                    raise RuntimeError("the reconstruction has no faces")
                write_mesh(out, np.asarray(mesh.vertices), np.asarray(mesh.triangles))
            record["seconds"] = time.perf_counter() - start
        except (NexusError, RuntimeError, ValueError, OSError) as e:
            record["error"] = f"{type(e).__name__}: {e}" if not isinstance(e, NexusError) else str(e)
            out.unlink(missing_ok=True)
        log_file.parent.mkdir(parents=True, exist_ok=True)
        log_file.write_text(json.dumps(record))
        results[item.id] = record
        status = "ok" if record["error"] is None else f"FAILED: {record['error']}"
        log(f"{method} {k}/{len(items)} {item.id}: {status}")
    return results


def method_rows(
    method: str,
    args: argparse.Namespace,
    nexus: Nexus,
    items: list[dataset.Item],
    true_faces: dict[str, int],
) -> list[summary.Row]:
    base = [
        {
            "id": it.id,
            "pack": it.pack,
            "bucket": dataset.face_bucket(true_faces[it.id]),
            "gt_faces": true_faces[it.id],
            "gt_verts": it.verts,
            "method": method,
        }
        for it in items
    ]
    if method == "ours" and not nexus.has_subcommand("generate"):
        reason = f"{nexus.binary} has no `generate` subcommand"
        log(f"ours: unavailable ({reason})")
        return [{**b, "status": "unavailable", "error": reason} for b in base]
    generated = run_method(method, args, nexus, items, true_faces)
    evals: dict[str, dict[str, Any]] = {}
    eval_error = None
    if any(g["error"] is None for g in generated.values()):
        log(f"{method}: nexus eval (set mode, {args.samples} samples per mesh)")
        try:
            evals = nexus.eval_set(args.out / method, args.out / "gt", args.samples, args.seed)
        except NexusError as e:
            eval_error = f"nexus eval: {e}"
    rows = []
    for b in base:
        g = generated[b["id"]]
        row = {**b, "seconds": g["seconds"]}
        e = evals.get(b["id"])
        if g["error"] is not None:
            row.update(status="failed", error=g["error"])
        elif e is None:
            row.update(status="failed", error=eval_error or "nexus eval returned no row for it")
        elif "error" in e:
            row.update(status="failed", error=f"nexus eval: {e['error']}")
        else:
            row.update(status="ok", **{m: e[m] for m in summary.METRICS})
        rows.append(row)
    return rows


def render_ids(args: argparse.Namespace, items: list[dataset.Item], true_faces: dict[str, int]) -> list[str]:
    if args.render_ids is not None:
        return args.render_ids
    if args.renders <= 0:
        return []
    by_faces = sorted(items, key=lambda it: (true_faces[it.id], it.id))
    return [it.id for it in dataset.spread(by_faces, args.renders)]


def renders(args: argparse.Namespace, ids: list[str], rows: list[summary.Row]) -> list[Path]:
    status = {(r["id"], r["method"]): r for r in rows}
    written = []
    for mesh_id in ids:
        pts = o3d.io.read_point_cloud(str(args.out / "points" / f"{mesh_id}.ply"))
        panels = [Panel(f"input ({len(pts.points)} points)", np.asarray(pts.points))]
        for m in args.methods:
            r = status.get((mesh_id, m))
            if r is None or r["status"] != "ok":
                panels.append(Panel(m, note=r["status"] if r else "not run"))
                continue
            v, f = read_mesh(args.out / m / f"{mesh_id}.ply")
            panels.append(Panel(f"{m} ({len(f)} F, CD {r['cd']:.3f})", v, f))
        v, f = read_mesh(args.out / "gt" / f"{mesh_id}.ply")
        panels.append(Panel(f"ground truth ({len(f)} F)", v, f))
        path = args.out / "renders" / (mesh_id.replace("/", "__") + ".png")
        render_row(panels, path, title=mesh_id)
        written.append(path)
    return written


def method_reports(args: argparse.Namespace, method: str) -> list[dict[str, Any]]:
    """The `--json` reports of a method's successful meshes, from OUT/logs/METHOD."""
    reports = []
    for log_file in sorted((args.out / "logs" / method).rglob("*.json")):
        record = json.loads(log_file.read_text())
        if record.get("error") is None and "report" in record:
            reports.append(record["report"])
    return reports


def topology_scores(args: argparse.Namespace) -> dict[str, Any]:
    """Means over the meshes of the `topology` method's scores: F1, the shares of non-manifold and boundary
    edges, and #F over the true #F."""
    reports = method_reports(args, "topology")
    keys = ("edge_f1", "face_precision", "face_recall", "face_f1", "non_manifold_share", "boundary_share")
    mean = lambda values: float(np.mean(values)) if reports else None  # noqa: E731
    return {
        "meshes": len(reports),
        **{k: mean([r[k] for r in reports]) for k in keys},
        "faces_over_true": mean([r["faces"] / r["true_faces"] for r in reports]),
        "source": reports[0].get("topology_source") if reports else None,
    }


def git_commit() -> str | None:
    try:
        return subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        nexus = Nexus(args.nexus, timeout_s=args.timeout)
        items = dataset.load_items(args.data, args.split, args.max_faces, args.limit, args.ids)
    except (FileNotFoundError, ValueError) as e:
        log(f"error: {e}")
        return 2
    if not items:
        log(f"error: no meshes in split {args.split!r} with at most {args.max_faces} faces")
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    log(f"{len(items)} meshes of {args.split!r} (at most {args.max_faces} faces), methods {args.methods}")
    try:
        true_faces = prepare_inputs(args, nexus, items)
    except (NexusError, ValueError, OSError) as e:
        log(f"error: {e}")
        return 1
    rows: list[summary.Row] = []
    for method in args.methods:
        rows += method_rows(method, args, nexus, items, true_faces)
    summary.write_csv(args.out / "table.csv", rows)
    result = summary.summarize(rows, args.methods)
    if "topology" in args.methods:
        result["topology_given_true_vertices"] = topology_scores(args)
    table = summary.markdown(result, args.methods)
    if "topology" in args.methods:
        t = result["topology_given_true_vertices"]
        table += "\n\nTopology given the true vertices (mean over meshes): " + ", ".join(
            f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in t.items()
        ) + "\n"
    if "ours" in args.methods:
        result["ours_seconds"] = summary.stage_seconds(method_reports(args, "ours"))
        table += "\n" + summary.stage_line(result["ours_seconds"]) + "\n"
    (args.out / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    (args.out / "summary.md").write_text(table)
    run = {
        "command": [sys.executable, *sys.argv] if argv is None else ["eval_set.py", *argv],
        "git_commit": git_commit(),
        "nexus": str(nexus.binary),
        "nexus_version": nexus.version(),
        "open3d": o3d.__version__,
        "python": platform.python_version(),
        "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "baselines": {
            "poisson_depth": baselines.POISSON_DEPTH,
            "poisson_density_quantile": args.poisson_trim,
            "ball_radius_factors": list(BALL_RADIUS_FACTORS),
        },
        "files": [str(it.file) for it in items],
    }
    (args.out / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    for path in renders(args, render_ids(args, items, true_faces), rows):
        log(f"render: {path}")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
