"""Which meshes a run evaluates: the data manifest, filtered, and face buckets."""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

# Face-count buckets of the summary: [lo, hi) each.
BUCKET_EDGES: tuple[int, ...] = (0, 100, 500, 1000, 2000, 5000, 10000, 20000)


@dataclass(frozen=True)
class Item:
    """One ground-truth mesh of the manifest."""

    id: str  # path under meshes/ without the extension, e.g. val/pack/Name
    file: Path  # absolute path of the mesh file
    faces: int  # face count from the manifest
    verts: int
    pack: str


def face_bucket(faces: int) -> str:
    """The bucket label of a face count, e.g. 0-99, 100-499, ..., 20000+."""
    if faces < 0:
        raise ValueError(f"a face count cannot be negative: {faces}")
    for lo, hi in itertools.pairwise(BUCKET_EDGES):
        if lo <= faces < hi:
            return f"{lo}-{hi - 1}"
    return f"{BUCKET_EDGES[-1]}+"


def bucket_order(label: str) -> int:
    """Sort key of a bucket label (its lower edge)."""
    return int(label.split("-")[0].rstrip("+"))


def spread(seq: Sequence[T], n: int) -> list[T]:
    """`n` elements evenly spaced over `seq`, first and last included."""
    if n <= 0:
        raise ValueError(f"cannot pick {n} elements")
    if n >= len(seq):
        return list(seq)
    if n == 1:
        return [seq[0]]
    return [seq[round(k * (len(seq) - 1) / (n - 1))] for k in range(n)]


def load_items(
    data_root: Path,
    split: str,
    max_faces: int | None = None,
    limit: int | None = None,
    ids: list[str] | None = None,
) -> list[Item]:
    """Manifest rows of `split` with at most `max_faces` faces, sorted by id.

    `ids` keeps only those ids (each must exist); `limit` keeps N of them
    spread evenly over the sorted list, so that a small run still covers
    several packs.
    """
    manifest = data_root / "manifest.jsonl"
    if not manifest.is_file():
        raise FileNotFoundError(f"{manifest} not found (is --data the data folder?)")
    items = []
    with manifest.open() as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                if row["split"] != split:
                    continue
                file = row["file"]
                item = Item(
                    id=str(Path(file).with_suffix("")),
                    file=data_root / "meshes" / file,
                    faces=int(row["faces"]),
                    verts=int(row["verts"]),
                    pack=str(row.get("pack", "")),
                )
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
                raise ValueError(f"{manifest}:{n}: bad row ({e})") from e
            if max_faces is None or item.faces <= max_faces:
                items.append(item)
    items.sort(key=lambda it: it.id)
    if ids is not None:
        by_id = {it.id: it for it in items}
        missing = [i for i in ids if i not in by_id]
        if missing:
            raise ValueError(f"ids not in split {split!r} (after the face filter): {missing}")
        items = [by_id[i] for i in ids]
    if limit is not None:
        items = spread(items, limit)
    return items
