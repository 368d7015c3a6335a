"""Evaluation of vertex checkpoints on val: full coarse-to-fine sampling, quality against steps per level,
and the achieved-versus-asked face budget.

    python -m nexus_training.vertex.eval --checkpoint runs/vertex-teacher/ckpt.pt --steps 1,2,4,8 \
        --checkpoint runs/vertex-student/ckpt.pt --steps 1,2,4 --data SHARDS --meshes 48 \
        --budgets 0.25,0.5,1,2,4 --out eval.json

Per mesh: P points (the first P surface samples of the shard) and the FPS queries, the face budget = the
mesh's own face count (quantized), seed = the mesh's index. Metrics (`sample.vertex_metrics`):
vertex Chamfer to the true vertices (core's definition, normalized frame), count ratio generated/true,
shares of generated vertices on / within one cell (Chebyshev) of a true vertex, and the recall within one
cell. `--budgets` asks the last checkpoint (at its first steps value) for factor x the own face count and
reports the vertices obtained against the asked F / 2 (a mesh has about F/2 vertices).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from ..data import MeshDataset
from ..geometry import child_distances, morton_encode, quantize_points
from ..run import bucket_of
from .data import collate_samples, condition_inputs, near_cloud, validation_samples
from .sample import SELECTIONS, generate_cells, vertex_metrics
from .train import flow_loss, load_vertex

KEYS = ("vertex_cd", "count_ratio", "exact_share", "within_one_cell", "recall_within_one_cell")


def aggregate(rows: list[dict]) -> dict:
    out = {k: float(np.mean([r[k] for r in rows])) for k in KEYS} | {"meshes": len(rows)}
    out["count_ratio_median"] = float(np.median([r["count_ratio"] for r in rows]))
    out["truncated"] = int(sum(r["truncated"] for r in rows))
    return out


def summarize(rows: list[dict]) -> dict:
    s = aggregate(rows)
    buckets: dict[str, list[dict]] = {}
    for r in rows:
        buckets.setdefault(bucket_of(r["faces"]), []).append(r)
    order = sorted(buckets, key=lambda name: int(name.lstrip(">=").split("-")[0]))
    s["buckets"] = {b: aggregate(buckets[b]) for b in order}
    s["level_s"] = [float(x) for x in np.mean([r["level_s"] for r in rows], axis=0)]
    s["seconds_per_mesh"] = float(np.mean([sum(r["level_s"]) for r in rows]))
    return s


@torch.no_grad()
def condition_sensitivity(model, meshes: list[dict], t: float = 0.9, batch: int = 8) -> dict:
    """Teacher-forced x0 MSE at time t on one fixed level per val mesh, with each mesh's own condition and
    with the condition of the next mesh in the batch: equal values mean the condition is not used."""
    samples = validation_samples(meshes, model.cfg, 512)
    groups = {"1-3": (1, 2, 3), "4-6": (4, 5, 6), "7-9": (7, 8, 9)}
    out = {}
    for name, levels in groups.items():
        sums = {"own": 0.0, "shuffled": 0.0}
        count = 0
        for i in range(0, len(samples), batch):
            chunk = [s for s in samples[i:i + batch] if s["level"] in levels]
            if len(chunk) < 2:
                continue
            b = collate_samples(chunk)
            # the previous mesh's points, queries and the `near` distances to its cloud
            other = collate_samples([s | {"points": o["points"], "queries": o["queries"],
                                          "near": child_distances(s["parent_cells"], s["level"], o["near_cloud"])}
                                     for s, o in zip(chunk, chunk[-1:] + chunk[:-1])])
            g = torch.Generator().manual_seed(i)
            e = torch.randn(b["bits"].shape, generator=g)
            tt = torch.full((len(chunk),), t)
            for key, bb in (("own", b), ("shuffled", other)):
                sums[key] += float(flow_loss(model, bb, b["bits"], e, tt)) * len(chunk)
            count += len(chunk)
        out[name] = {k: v / max(count, 1) for k, v in sums.items()} | {"samples": count}
    return out


def run_mesh(model, mesh: dict, index: int, steps: int, faces: float, selection: str = "threshold") -> dict:
    cfg = model.cfg
    pts, qs = condition_inputs(mesh["points"], cfg.points, cfg.condition_tokens, None)
    cloud = near_cloud(mesh["points"], cfg, pts, None)
    cap = max(2048, 4 * len(mesh["cells"]))
    t0 = time.perf_counter()
    times = []

    def tick():
        nonlocal t0
        now = time.perf_counter()
        times.append(now - t0)
        t0 = now

    cells, counts = generate_cells(model, pts, qs, faces, steps, cfg.depth, seed=index, max_tokens=cap,
                                   on_level=tick, selection=selection, near_cloud=cloud)
    truncated = len(counts) < cfg.depth
    times += [0.0] * (cfg.depth - len(times))
    return vertex_metrics(cells, mesh["cells"], cfg.depth) | {"faces": len(mesh["faces"]), "asked_faces": faces,
                                                              "truncated": truncated, "level_s": times}


@torch.no_grad()
def evaluate(checkpoints: list[tuple[str, list[int]]], data, meshes: int, budgets: list[float],
             threads: int = 1, log=print, selection: str = "threshold") -> dict:
    torch.set_num_threads(threads)
    val = MeshDataset(data, "val", points=True, limit=meshes)
    result: dict = {"meshes": [m["id"] for m in val.meshes], "selection": selection, "models": {}, "baselines": {}}
    # scale of the figures: the quantized surface samples themselves (P of them, deduplicated) as "vertices"
    rows = []
    for m in val.meshes:
        q = quantize_points(m["points"][:, :3], m["depth"])
        cells = q[np.unique(morton_encode(q), return_index=True)[1]]
        rows.append(vertex_metrics(cells, m["cells"], m["depth"]) | {"faces": len(m["faces"]), "truncated": False})
    result["baselines"]["surface_points"] = aggregate(rows) | {"note": "all P0 shard surface samples, quantized"}
    log(json.dumps({"baseline": result["baselines"]["surface_points"]}))
    model = None
    for path, steps_list in checkpoints:
        model, ck = load_vertex(path)
        label = f"{ck.get('stage', 'model')}@{ck['step']}" + ("" if selection == "threshold" else f"/{selection}")
        entry = {"checkpoint": str(path), "stage": ck.get("stage"), "train_steps": ck["step"], "selection": selection,
                 "by_steps": {},
                 "condition_sensitivity": condition_sensitivity(model, val.meshes)}
        log(json.dumps({"model": label, "condition_sensitivity": entry["condition_sensitivity"]}))
        for steps in steps_list:
            rows = [run_mesh(model, m, i, steps, float(len(m["faces"])), selection) for i, m in enumerate(val.meshes)]
            entry["by_steps"][str(steps)] = summarize(rows)
            log(json.dumps({"model": label, "steps": steps} | {k: round(v, 4) if isinstance(v, float) else v
                                                               for k, v in aggregate(rows).items()}))
        result["models"][label] = entry
    if budgets and model is not None:
        path, steps_list = checkpoints[-1]
        curve = []
        for factor in budgets:
            rows = [run_mesh(model, m, i, steps_list[0], factor * len(m["faces"]), selection) for i, m in enumerate(val.meshes)]
            ratio = [r["vertices"] / (r["asked_faces"] / 2) for r in rows]
            point = {"factor": factor, "steps": steps_list[0],
                     "asked_faces_median": float(np.median([r["asked_faces"] for r in rows])),
                     "vertices_median": float(np.median([r["vertices"] for r in rows])),
                     "achieved_over_asked_median": float(np.median(ratio)),
                     "achieved_over_true_median": float(np.median([r["count_ratio"] for r in rows])),
                     "vertex_cd": float(np.mean([r["vertex_cd"] for r in rows]))}
            curve.append(point)
            log(json.dumps({"budget": point}))
        result["budget"] = {"checkpoint": str(path), "selection": selection, "curve": curve,
                            "note": "asked = factor x the mesh's own face count; achieved/asked = vertices / (F/2)"}
    return result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", action="append", required=True)
    ap.add_argument("--steps", action="append", required=True, help="comma list per --checkpoint, e.g. 1,2,4,8")
    ap.add_argument("--data", required=True)
    ap.add_argument("--meshes", type=int, default=48, help="the first N val meshes")
    ap.add_argument("--budgets", default="", help="face budget factors for the last checkpoint, e.g. 0.25,1,4")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--selection", default="threshold", choices=SELECTIONS,
                    help="children kept per level: bits > 0 (threshold), or the expected count of the likeliest, "
                         "at most faces / 2 (budget)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    if len(a.steps) != len(a.checkpoint):
        raise SystemExit("give one --steps list per --checkpoint")
    cks = [(c, list(dict.fromkeys(int(s) for s in st.split(",")))) for c, st in zip(a.checkpoint, a.steps)]  # no repeats
    budgets = [float(x) for x in a.budgets.split(",") if x]
    res = evaluate(cks, a.data, a.meshes, budgets, a.threads, selection=a.selection)
    Path(a.out).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
