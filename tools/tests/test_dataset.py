import json

import pytest
from evaluation.dataset import face_bucket, load_items, spread


def test_face_buckets_at_their_edges():
    assert face_bucket(0) == "0-99"
    assert face_bucket(99) == "0-99"
    assert face_bucket(100) == "100-499"
    assert face_bucket(999) == "500-999"
    assert face_bucket(1000) == "1000-1999"
    assert face_bucket(1999) == "1000-1999"
    assert face_bucket(2000) == "2000-4999"
    assert face_bucket(19999) == "10000-19999"
    assert face_bucket(20000) == "20000+"
    with pytest.raises(ValueError):
        face_bucket(-1)


def test_spread_keeps_both_ends():
    assert spread(list(range(10)), 4) == [0, 3, 6, 9]
    assert spread(list(range(10)), 1) == [0]
    assert spread([1, 2], 5) == [1, 2]
    with pytest.raises(ValueError):
        spread([1, 2], 0)


def write_manifest(root, rows):
    (root / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def row(file, split, faces):
    return {"file": file, "split": split, "faces": faces, "verts": faces // 2, "pack": file.split("/")[1]}


def test_load_items_filters_split_and_faces_and_sorts(tmp_path):
    write_manifest(
        tmp_path,
        [
            row("val/b/Two.ply", "val", 300),
            row("train/a/Zero.ply", "train", 50),
            row("val/a/One.ply", "val", 1500),
            row("val/c/Big.ply", "val", 2001),
        ],
    )
    items = load_items(tmp_path, "val", max_faces=2000)
    assert [it.id for it in items] == ["val/a/One", "val/b/Two"]
    assert items[0].file == tmp_path / "meshes" / "val/a/One.ply"
    assert (items[0].faces, items[0].verts, items[0].pack) == (1500, 750, "a")
    assert len(load_items(tmp_path, "val")) == 3
    assert [it.id for it in load_items(tmp_path, "val", ids=["val/b/Two"])] == ["val/b/Two"]
    with pytest.raises(ValueError, match="val/c/Big"):
        load_items(tmp_path, "val", max_faces=2000, ids=["val/c/Big"])


def test_load_items_limit_spreads(tmp_path):
    write_manifest(tmp_path, [row(f"val/p/M{k}.ply", "val", 10 + k) for k in range(7)])
    assert [it.id for it in load_items(tmp_path, "val", limit=3)] == ["val/p/M0", "val/p/M3", "val/p/M6"]


def test_bad_manifests_say_where(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.jsonl"):
        load_items(tmp_path, "val")
    (tmp_path / "manifest.jsonl").write_text('{"file": "val/a/x.ply", "split": "val"}\n')
    with pytest.raises(ValueError, match=":1: bad row"):
        load_items(tmp_path, "val")
