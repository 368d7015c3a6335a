"""Per-mesh rows to summaries: mean and median per metric, failures, buckets.

A row is one (mesh, method) pair. Its status is `ok` (metrics present),
`failed` (the method or the evaluation failed on that mesh; `error` says
why) or `unavailable` (the method could not run at all, e.g. the binary
lacks the subcommand). Failures are counted, never dropped: a method's
`meshes` is every mesh it was asked for, `failures` those without metrics,
and the metric means and medians are over its `ok` meshes.
"""

from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .dataset import bucket_order

METRICS: tuple[str, ...] = ("cd", "hd", "ecd", "nc", "verts", "faces")
CSV_COLUMNS: tuple[str, ...] = (
    "id",
    "pack",
    "bucket",
    "gt_faces",
    "gt_verts",
    "method",
    "status",
    *METRICS,
    "seconds",
    "error",
)
STATUSES = ("ok", "failed", "unavailable")

Row = dict[str, Any]


def check_row(row: Row) -> None:
    """Raises ValueError unless `row` is a complete row of one status."""
    status = row.get("status")
    if status not in STATUSES:
        raise ValueError(f"row {row.get('id')}/{row.get('method')}: bad status {status!r}")
    if status == "ok":
        for m in METRICS:
            v = row.get(m)
            if m == "nc" and v is None:
                continue  # undefined for a mesh with no two faces sharing an edge (`nexus eval`)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"row {row['id']}/{row['method']}: {m} = {v!r} is not a finite number")
    elif not row.get("error"):
        raise ValueError(f"row {row.get('id')}/{row.get('method')}: status {status} needs an error")


def stats(rows: Sequence[Row]) -> dict[str, Any]:
    """Counts, and mean and median of each metric (and of the wall time) over the ok rows."""
    ok = [r for r in rows if r["status"] == "ok"]
    out: dict[str, Any] = {
        "meshes": len(rows),
        "ok": len(ok),
        "failures": sum(r["status"] == "failed" for r in rows),
        "mean": {},
        "median": {},
    }
    for m in (*METRICS, "seconds"):
        values = [float(r[m]) for r in ok if r.get(m) is not None]
        out["mean"][m] = statistics.fmean(values) if values else None
        out["median"][m] = statistics.median(values) if values else None
    return out


def summarize(rows: Iterable[Row], methods: Sequence[str]) -> dict[str, Any]:
    """The summary of a run: per method overall and per face bucket.

    `common` repeats the overall figures on the meshes where every available
    method succeeded, so that the methods are compared on one set.
    """
    rows = list(rows)
    for r in rows:
        check_row(r)
    by_method = {m: [r for r in rows if r["method"] == m] for m in methods}
    unknown = {r["method"] for r in rows} - set(methods)
    if unknown:
        raise ValueError(f"rows of methods not asked for: {sorted(unknown)}")
    available = [m for m in methods if any(r["status"] != "unavailable" for r in by_method[m])]
    ok_ids = [{r["id"] for r in by_method[m] if r["status"] == "ok"} for m in available]
    common = set.intersection(*ok_ids) if ok_ids else set()
    summary: dict[str, Any] = {"methods": {}, "common_meshes": len(common)}
    for m in methods:
        mrows = by_method[m]
        if m not in available:
            reason = mrows[0]["error"] if mrows else "not run"
            summary["methods"][m] = {"status": "unavailable", "reason": reason}
            continue
        buckets = sorted({r["bucket"] for r in mrows}, key=bucket_order)
        summary["methods"][m] = {
            "status": "ok",
            "overall": stats(mrows),
            "common": stats([r for r in mrows if r["id"] in common]),
            "buckets": {b: stats([r for r in mrows if r["bucket"] == b]) for b in buckets},
        }
    gt = {}
    for r in rows:
        gt.setdefault(r["id"], r)
    gt_rows = [
        {"status": "ok", "bucket": r["bucket"], "faces": r["gt_faces"], "verts": r["gt_verts"]} for r in gt.values()
    ]
    summary["ground_truth"] = {
        "meshes": len(gt_rows),
        "mean_verts": statistics.fmean(r["verts"] for r in gt_rows) if gt_rows else None,
        "mean_faces": statistics.fmean(r["faces"] for r in gt_rows) if gt_rows else None,
        "buckets": {
            b: sum(r["bucket"] == b for r in gt_rows) for b in sorted({r["bucket"] for r in gt_rows}, key=bucket_order)
        },
    }
    return summary


def write_csv(path: Path, rows: Iterable[Row]) -> None:
    """One line per (mesh, method); metrics empty where there are none."""
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})


def read_csv(path: Path) -> list[Row]:
    """The rows of `write_csv`, with numbers parsed back."""
    rows = []
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            row: Row = dict(r)
            for k in ("gt_faces", "gt_verts", "verts", "faces"):
                row[k] = int(float(row[k])) if row[k] != "" else None
            for k in ("cd", "hd", "ecd", "nc", "seconds"):
                row[k] = float(row[k]) if row[k] != "" else None
            rows.append(row)
    return rows


def _fmt(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _cells(s: dict[str, Any]) -> list[str]:
    cells = []
    for m, digits in (("cd", 4), ("hd", 4), ("ecd", 4), ("nc", 3), ("verts", 0), ("faces", 0), ("seconds", 2)):
        cells.append(f"{_fmt(s['mean'][m], digits)} ({_fmt(s['median'][m], digits)})")
    return cells


HEADER = "| CD | HD | ECD | NC | #V | #F | s |"


def markdown(summary: dict[str, Any], methods: Sequence[str]) -> str:
    """Tables of the summary: overall, on the common meshes, per bucket.

    Each cell is `mean (median)`; `fail` counts the meshes without metrics;
    `s` is the method's wall time per mesh.
    """
    gt = summary["ground_truth"]
    lines = [
        (
            f"Meshes: {gt['meshes']} (ground truth: mean #V {_fmt(gt['mean_verts'], 1)},"
            f" mean #F {_fmt(gt['mean_faces'], 1)}). Each cell is mean (median) over the"
            " meshes where the method succeeded; fail counts the others; s is the method's"
            " wall time per mesh in seconds."
        ),
        "",
        "| method | meshes | fail " + HEADER,
        "|---|---|---" + "|---" * 7 + "|",
    ]
    unavailable = []
    for m in methods:
        s = summary["methods"][m]
        if s["status"] == "unavailable":
            unavailable.append(f"- `{m}`: unavailable ({s['reason']})")
            continue
        o = s["overall"]
        lines.append(f"| {m} | {o['meshes']} | {o['failures']} | " + " | ".join(_cells(o)) + " |")
    available = [m for m in methods if summary["methods"][m]["status"] == "ok"]
    if len(available) > 1 and summary["common_meshes"] == 0:
        lines += ["", "No mesh has results from every method."]
    elif len(available) > 1:
        lines += [
            "",
            f"On the {summary['common_meshes']} meshes where every method succeeded:",
            "",
            "| method " + HEADER,
            "|---" + "|---" * 7 + "|",
        ]
        for m in available:
            lines.append(f"| {m} | " + " | ".join(_cells(summary["methods"][m]["common"])) + " |")
    if available:
        lines += [
            "",
            "By ground-truth face count:",
            "",
            "| faces | method | meshes | fail " + HEADER,
            "|---|---|---|---" + "|---" * 7 + "|",
        ]
        for b in gt["buckets"]:
            for m in available:
                s = summary["methods"][m]["buckets"].get(b)
                if s is None:
                    continue
                lines.append(f"| {b} | {m} | {s['meshes']} | {s['failures']} | " + " | ".join(_cells(s)) + " |")
    if unavailable:
        lines += ["", *unavailable]
    return "\n".join(lines) + "\n"


def stage_seconds(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean seconds of `nexus generate --json` reports: bundle load, total, and each stage."""
    if not reports:
        return {"meshes": 0}
    stages = sorted({k for r in reports for k in r.get("stage_s", {})})
    out: dict[str, Any] = {"meshes": len(reports)}
    for key in ("load_s", "total_s"):
        out[key] = statistics.fmean(r[key] for r in reports)
    out["stage_s"] = {k: statistics.fmean(r["stage_s"].get(k, 0.0) for r in reports) for k in stages}
    return out


def stage_line(t: dict[str, Any]) -> str:
    """One Markdown line of `stage_seconds`."""
    if not t["meshes"]:
        return "Time of `ours`: no mesh succeeded."
    stages = ", ".join(f"{k} {v:.3f} s" for k, v in t["stage_s"].items())
    return (
        f"Time of `ours` per mesh (mean over {t['meshes']}, from `nexus generate --json`): bundle load"
        f" {t['load_s']:.3f} s, then {t['total_s'] - t['load_s']:.3f} s ({stages})."
    )
