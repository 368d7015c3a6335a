//! `nexus prepare` end to end: shards read back with the safetensors crate.

use crate::common::{fails_with, fixture, nexus, s};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nexus_core::morton::morton_encode;
use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use serde_json::Value;
use sha2::{Digest, Sha256};

fn prepare(args: &[&str]) -> String {
    let mut all = vec!["prepare"];
    all.extend_from_slice(args);
    let out = nexus(&all);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "nexus {all:?} failed: {stderr}");
    stderr
}

const CUBE: &str = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n\
v -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n\
f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

/// A triangle a millionth of the bounding box: one cell at depth 9.
const TINY: &str = "v 0 0 0\nv 0.000001 0 0\nv 0 0.000001 0\nv 1 1 1\nf 1 2 3\n";

/// broken.ply, cube.obj, rocks/rock.ply, tiny.obj (and an ignored notes.txt).
fn build_folder(dir: &Path) {
    std::fs::create_dir_all(dir.join("rocks")).unwrap();
    std::fs::copy(fixture("rock.ply"), dir.join("rocks/rock.ply")).unwrap();
    std::fs::write(dir.join("cube.obj"), CUBE).unwrap();
    std::fs::write(dir.join("tiny.obj"), TINY).unwrap();
    std::fs::write(
        dir.join("broken.ply"),
        "ply\nformat nonsense 9\nend_header\n",
    )
    .unwrap();
    std::fs::write(dir.join("notes.txt"), "not a mesh").unwrap();
}

fn jsonl(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn sha256_file(path: &Path) -> String {
    Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A shard's tensors, decoded.
struct Shard {
    cells: Vec<[i32; 3]>,
    positions: Vec<[f32; 3]>,
    faces: Vec<[i32; 3]>,
    vertex_offsets: Vec<i64>,
    face_offsets: Vec<i64>,
    points: Vec<f32>,
    normals: Vec<f32>,
    points_shape: Vec<usize>,
    metadata: BTreeMap<String, String>,
}

fn tensor<const N: usize>(t: &SafeTensors, name: &str, dtype: Dtype) -> (Vec<[u8; N]>, Vec<usize>) {
    let v = t.tensor(name).unwrap();
    assert_eq!(v.dtype(), dtype, "{name}");
    let words = v
        .data()
        .chunks_exact(N)
        .map(|c| c.try_into().unwrap())
        .collect();
    (words, v.shape().to_vec())
}

fn triples<T: Copy>(flat: Vec<T>, shape: &[usize]) -> Vec<[T; 3]> {
    assert_eq!(shape.len(), 2);
    assert_eq!(shape[1], 3);
    assert_eq!(flat.len(), shape[0] * 3);
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn read_shard(path: &Path) -> Shard {
    let bytes = std::fs::read(path).unwrap();
    let t = SafeTensors::deserialize(&bytes).unwrap();
    let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
    let metadata = meta.metadata().clone().unwrap().into_iter().collect();
    let i32s = |name| {
        let (w, shape) = tensor::<4>(&t, name, Dtype::I32);
        triples(w.into_iter().map(i32::from_le_bytes).collect(), &shape)
    };
    let f32s = |name| {
        let (w, shape) = tensor::<4>(&t, name, Dtype::F32);
        (
            w.into_iter().map(f32::from_le_bytes).collect::<Vec<_>>(),
            shape,
        )
    };
    let i64s = |name| {
        let (w, shape) = tensor::<8>(&t, name, Dtype::I64);
        assert_eq!(shape.len(), 1);
        w.into_iter().map(i64::from_le_bytes).collect::<Vec<_>>()
    };
    let (positions, pshape) = f32s("positions");
    let (points, points_shape) = f32s("points");
    let (normals, nshape) = f32s("normals");
    assert_eq!(points_shape, nshape);
    Shard {
        cells: i32s("cells"),
        positions: triples(positions, &pshape),
        faces: i32s("faces"),
        vertex_offsets: i64s("vertex_offsets"),
        face_offsets: i64s("face_offsets"),
        points,
        normals,
        points_shape,
        metadata,
    }
}

/// Checks every invariant of the layout; returns the ids.
fn check_shard(shard: &Shard, depth: u32, points: usize) -> Vec<String> {
    assert_eq!(shard.metadata["format"], "nexus-shard-v1");
    assert_eq!(shard.metadata["depth"], depth.to_string());
    assert_eq!(shard.metadata["points"], points.to_string());
    let ids: Vec<String> = serde_json::from_str(&shard.metadata["ids"]).unwrap();
    let m = ids.len();
    assert_eq!(shard.vertex_offsets.len(), m + 1);
    assert_eq!(shard.face_offsets.len(), m + 1);
    assert_eq!(shard.vertex_offsets[0], 0);
    assert_eq!(shard.face_offsets[0], 0);
    assert_eq!(shard.vertex_offsets[m] as usize, shard.cells.len());
    assert_eq!(shard.face_offsets[m] as usize, shard.faces.len());
    assert_eq!(shard.positions.len(), shard.cells.len());
    assert_eq!(shard.points_shape, vec![m, points, 3]);
    let side = 1i64 << depth;
    for mesh in 0..m {
        let (v0, v1) = (shard.vertex_offsets[mesh], shard.vertex_offsets[mesh + 1]);
        let (f0, f1) = (shard.face_offsets[mesh], shard.face_offsets[mesh + 1]);
        assert!(v0 < v1 && f0 < f1, "mesh {mesh} is empty");
        let cells = &shard.cells[v0 as usize..v1 as usize];
        for c in cells {
            assert!(c.iter().all(|&x| 0 <= x && (x as i64) < side), "{c:?}");
        }
        let codes: Vec<u64> = cells
            .iter()
            .map(|c| morton_encode(c.map(|x| x as u32)))
            .collect();
        assert!(codes.windows(2).all(|w| w[0] < w[1]), "not Morton-sorted");
        for (c, p) in cells.iter().zip(&shard.positions[v0 as usize..v1 as usize]) {
            for a in 0..3 {
                let expected = ((c[a] as f64 + 0.5) / side as f64 * 2.0 - 1.0) as f32;
                assert_eq!(p[a], expected);
            }
        }
        let vcount = (v1 - v0) as i32;
        let mut seen = BTreeSet::new();
        for f in &shard.faces[f0 as usize..f1 as usize] {
            assert!(f.iter().all(|&i| 0 <= i && i < vcount), "{f:?} of {vcount}");
            assert!(
                f[0] != f[1] && f[1] != f[2] && f[0] != f[2],
                "degenerate {f:?}"
            );
            let mut key = *f;
            key.sort();
            assert!(seen.insert(key), "duplicate {f:?}");
        }
        let start = mesh * points * 3;
        for k in 0..points {
            let p = &shard.points[start + 3 * k..start + 3 * k + 3];
            let n = &shard.normals[start + 3 * k..start + 3 * k + 3];
            assert!(
                p.iter().all(|x| x.abs() <= 1.0 + 1e-5),
                "{p:?} outside [-1, 1]"
            );
            let len = n.iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!((len - 1.0).abs() < 1e-4, "normal {n:?}");
        }
    }
    ids
}

#[test]
fn folder_to_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = tmp.path().join("out");
    build_folder(&data);
    let stderr = prepare(&[s(&data), "-o", s(&out), "--points", "32", "--threads", "2"]);
    assert!(stderr.contains("skipped broken.ply"), "{stderr}");
    assert!(stderr.contains("skipped tiny.obj"), "{stderr}");
    assert!(stderr.contains("prepared 2 meshes (train 2)"), "{stderr}");

    let shard = read_shard(&out.join("train-00000.safetensors"));
    assert!(!out.join("train-00001.safetensors").exists());
    let ids = check_shard(&shard, 9, 32);
    assert_eq!(ids, ["cube", "rocks/rock"]);

    // The cube's corners are the grid's corners: {0, 511}^3 in Morton order.
    let cube: Vec<[i32; 3]> = shard.cells[..8].to_vec();
    let mut expected: Vec<[i32; 3]> = (0..8)
        .map(|i| [i & 1, (i >> 1) & 1, (i >> 2) & 1].map(|b| b * 511))
        .collect();
    expected.sort_by_key(|c| morton_encode(c.map(|x| x as u32)));
    assert_eq!(cube, expected);
    assert_eq!(shard.vertex_offsets[1], 8);
    assert_eq!(shard.face_offsets[1], 12);

    let rows = jsonl(&out.join("manifest.jsonl"));
    assert_eq!(rows.len(), 2);
    let rock = nexus_formats::read_mesh_file(&fixture("rock.ply")).unwrap();
    for (index, (row, source)) in rows.iter().zip(["cube.obj", "rocks/rock.ply"]).enumerate() {
        assert_eq!(row["id"], ids[index]);
        assert_eq!(row["source"], source);
        assert_eq!(row["sha256"], sha256_file(&data.join(source)));
        assert_eq!(row["split"], "train");
        assert_eq!(row["shard"], "train-00000.safetensors");
        assert_eq!(row["index"], index);
        let v = shard.vertex_offsets[index + 1] - shard.vertex_offsets[index];
        let f = shard.face_offsets[index + 1] - shard.face_offsets[index];
        assert_eq!(row["vertices"], v);
        assert_eq!(row["faces"], f);
    }
    assert_eq!(rows[0]["source_vertices"], 8);
    assert_eq!(rows[0]["source_faces"], 12);
    assert_eq!(rows[1]["source_vertices"], rock.positions.len());
    assert_eq!(rows[1]["source_faces"], rock.faces.len());

    let skipped = jsonl(&out.join("skipped.jsonl"));
    let sources: Vec<&str> = skipped
        .iter()
        .map(|r| r["source"].as_str().unwrap())
        .collect();
    assert_eq!(sources, ["broken.ply", "tiny.obj"]);
    assert!(skipped[1]["reason"].as_str().unwrap().contains("no faces"));

    let dataset: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(dataset["format"], "nexus-dataset-v1");
    assert_eq!(dataset["depth"], 9);
    assert_eq!(dataset["points"], 32);
    assert_eq!(dataset["max_faces"], Value::Null);
    assert_eq!(dataset["meshes"], 2);
    assert_eq!(dataset["skipped"], 2);
    assert_eq!(
        dataset["manifest_sha256"],
        sha256_file(&out.join("manifest.jsonl"))
    );
    let shards = dataset["shards"].as_object().unwrap();
    assert_eq!(shards.len(), 1);
    assert_eq!(
        shards["train-00000.safetensors"],
        sha256_file(&out.join("train-00000.safetensors"))
    );
}

#[test]
fn max_faces_split_and_shard_size() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = tmp.path().join("out");
    build_folder(&data);
    // The cube has 12 faces, the rock 34: only the cube stays.
    let stderr = prepare(&[
        s(&data),
        "-o",
        s(&out),
        "--max-faces",
        "20",
        "--split",
        "val",
        "--depth",
        "6",
        "--points",
        "8",
        "--meshes-per-shard",
        "1",
    ]);
    assert!(stderr.contains("more than --max-faces 20"), "{stderr}");
    let ids = check_shard(&read_shard(&out.join("val-00000.safetensors")), 6, 8);
    assert_eq!(ids, ["cube"]);
    assert!(!out.join("val-00001.safetensors").exists());
    let rows = jsonl(&out.join("manifest.jsonl"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["split"], "val");
    let skipped = jsonl(&out.join("skipped.jsonl"));
    assert_eq!(skipped.len(), 3);
    assert_eq!(skipped[1]["source"], "rocks/rock.ply");
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn output_does_not_depend_on_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    build_folder(&data);
    // Extra copies so that several meshes are in flight at once.
    for k in 0..4 {
        std::fs::write(data.join(format!("cube{k}.obj")), CUBE).unwrap();
    }
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let common = ["--points", "16", "--meshes-per-shard", "2"];
    prepare(&[&[s(&data), "-o", s(&a), "--threads", "1"], &common[..]].concat());
    prepare(&[&[s(&data), "-o", s(&b), "--threads", "3"], &common[..]].concat());
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    assert_eq!(
        fa.len(),
        3 + 3,
        "3 shards of 6 meshes, manifest, skipped, dataset"
    );
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{name} differs");
    }
}

#[test]
fn shards_cover_every_mesh_once() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    build_folder(&data);
    for k in 0..3 {
        std::fs::write(data.join(format!("cube{k}.obj")), CUBE).unwrap();
    }
    let (full, split) = (tmp.path().join("full"), tmp.path().join("split"));
    prepare(&[s(&data), "-o", s(&full), "--points", "8"]);
    for k in ["0/2", "1/2"] {
        prepare(&[s(&data), "-o", s(&split), "--points", "8", "--shard", k]);
    }
    assert!(split.join("train-k0of2-00000.safetensors").exists());
    assert!(split.join("train-k1of2-00000.safetensors").exists());
    assert!(split.join("dataset-k1of2.json").exists());
    assert!(split.join("skipped-k0of2.jsonl").exists());
    let strip = |mut row: Value| {
        let o = row.as_object_mut().unwrap();
        o.remove("shard");
        o.remove("index");
        (o["id"].as_str().unwrap().to_string(), row)
    };
    let expected: BTreeMap<String, Value> = jsonl(&full.join("manifest.jsonl"))
        .into_iter()
        .map(strip)
        .collect();
    assert_eq!(expected.len(), 5, "cube, cube0..2, rocks/rock");
    let mut got = BTreeMap::new();
    for k in ["k0of2", "k1of2"] {
        for row in jsonl(&split.join(format!("manifest-{k}.jsonl"))) {
            let shard = row["shard"].as_str().unwrap().to_string();
            assert!(shard.starts_with(&format!("train-{k}-")), "{shard}");
            let (id, row) = strip(row);
            assert!(got.insert(id.clone(), row).is_none(), "{id} twice");
        }
    }
    assert_eq!(got, expected);
    // Same id, same seed: the points do not depend on the sharding.
    let whole = read_shard(&full.join("train-00000.safetensors"));
    let part = read_shard(&split.join("train-k0of2-00000.safetensors"));
    let ids: Vec<String> = serde_json::from_str(&part.metadata["ids"]).unwrap();
    let all: Vec<String> = serde_json::from_str(&whole.metadata["ids"]).unwrap();
    let at = all.iter().position(|i| *i == ids[0]).unwrap();
    assert_eq!(part.points[..24], whole.points[at * 24..at * 24 + 24]);
}

#[test]
fn rejects_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    build_folder(&data);
    let out = tmp.path().join("out");
    let (d, o) = (s(&data), s(&out));
    let missing = tmp.path().join("missing");
    fails_with(&["prepare", s(&missing), "-o", o], "is not a folder");
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails_with(&["prepare", s(&empty), "-o", o], "no meshes found");
    fails_with(
        &["prepare", d, "-o", o, "--shard", "2/2"],
        "K must be below N",
    );
    fails_with(
        &["prepare", d, "-o", o, "--shard", "0/0"],
        "N must be at least 1",
    );
    fails_with(&["prepare", d, "-o", o, "--shard", "one/2"], "is not K/N");
    fails_with(&["prepare", d, "-o", o, "--depth", "0"], "depth");
    fails_with(&["prepare", d, "-o", o, "--depth", "17"], "depth");
    fails_with(&["prepare", d, "-o", o, "--threads", "0"], "--threads");
    fails_with(
        &["prepare", d, "-o", o, "--meshes-per-shard", "0"],
        "--meshes-per-shard",
    );
    // no shard without points (issue 28: written silently before), none past the limit
    fails_with(
        &["prepare", d, "-o", o, "--points", "0"],
        "--points 0 is outside",
    );
    fails_with(
        &["prepare", d, "-o", o, "--points", "2000000"],
        "--points 2000000 is outside",
    );
    assert!(!out.exists(), "refused before anything is written");
    let bad = tmp.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("manifest.jsonl"), "{\"file\": 3}\n").unwrap();
    fails_with(&["prepare", s(&bad), "-o", o], "manifest.jsonl line 1");
    // A row names a file inside meshes/ only.
    std::fs::create_dir(bad.join("meshes")).unwrap();
    std::fs::write(bad.join("outside.obj"), CUBE).unwrap();
    for file in ["../outside.obj", "/etc/passwd"] {
        std::fs::write(
            bad.join("manifest.jsonl"),
            format!("{{\"file\": \"{file}\", \"split\": \"train\"}}\n"),
        )
        .unwrap();
        fails_with(&["prepare", s(&bad), "-o", o], "not a relative path");
    }
    assert!(!out.exists(), "nothing is written on bad input");
}

/// A folder linked into itself is walked once, not 2^40 times.
#[cfg(unix)]
#[test]
fn folder_link_loops_are_not_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    build_folder(&data);
    std::os::unix::fs::symlink(".", data.join("l1")).unwrap();
    std::os::unix::fs::symlink(".", data.join("rocks/l2")).unwrap();
    let out = tmp.path().join("out");
    let stderr = prepare(&[s(&data), "-o", s(&out), "--points", "32"]);
    assert!(stderr.contains("prepared 2 meshes (train 2)"), "{stderr}");
    assert_eq!(jsonl(&out.join("manifest.jsonl")).len(), 2);
}

/// The real dataset, which CI has: this test fails, not skips, without it.
#[test]
fn real_dataset_val() {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    assert!(
        data.join("manifest.jsonl").is_file(),
        "{} is missing: the dataset must be next to the workspace",
        data.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    prepare(&[
        s(&data),
        "-o",
        s(&out),
        "--split",
        "val",
        "--points",
        "64",
        "--limit",
        "3",
    ]);
    let shard = read_shard(&out.join("val-00000.safetensors"));
    let ids = check_shard(&shard, 9, 64);
    // The first three val rows of the dataset manifest, with their counts.
    let source: Vec<Value> = jsonl(&data.join("manifest.jsonl"))
        .into_iter()
        .filter(|r| r["split"] == "val")
        .take(3)
        .collect();
    let rows = jsonl(&out.join("manifest.jsonl"));
    assert_eq!(rows.len(), 3);
    for ((row, src), id) in rows.iter().zip(&source).zip(&ids) {
        let file = src["file"].as_str().unwrap();
        assert_eq!(row["id"], file.strip_suffix(".ply").unwrap());
        assert_eq!(&row["id"], id);
        assert_eq!(row["source"], format!("meshes/{file}"));
        assert_eq!(row["sha256"], sha256_file(&data.join("meshes").join(file)));
        assert_eq!(row["split"], "val");
        assert_eq!(row["source_faces"], src["faces"]);
        assert_eq!(row["source_vertices"], src["verts"]);
        assert!(row["vertices"].as_u64() <= src["verts"].as_u64());
        assert!(row["faces"].as_u64() <= src["faces"].as_u64());
    }
}
