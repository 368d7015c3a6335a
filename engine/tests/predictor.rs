//! The shipped bundle's topology predictor against PyTorch, on its two
//! reference files (`topology_predictor.io.npz` and `.io2.npz`, written by
//! `nexus_training.predictor.export` from two val meshes at the pipeline's
//! farthest point vertices): core's features of the file's raw vertices,
//! points and normals are the features Python computed (integers exactly),
//! and tract's run gives PyTorch's embeddings.

mod common;

use std::path::{Path, PathBuf};

use common::Array;
use nexus_core::topology::features::predictor_features;
use nexus_engine::{Bundle, TopologyPredictor};

/// Floats agree within `TOLERANCE * (1 + |reference|)`.
const TOLERANCE: f32 = 1e-4;

fn bundle_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny")
}

fn rows(a: &Array) -> Vec<[f32; 3]> {
    a.f32s()
        .chunks_exact(3)
        .map(|r| [r[0], r[1], r[2]])
        .collect()
}

fn assert_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= TOLERANCE * (1.0 + w.abs()),
            "{what}[{i}] = {g}, PyTorch {w}"
        );
    }
}

fn ints(a: &Array) -> Vec<i64> {
    match a {
        Array::I64(_, v) => v.clone(),
        _ => panic!("expected an int64 array"),
    }
}

#[test]
fn features_and_embeddings_match_pytorch_on_both_reference_files() {
    let dir = bundle_dir();
    let bundle = Bundle::from_dir(&dir).unwrap();
    let dims = &bundle.manifest().dims;
    let (k, m) = (
        dims.predictor_neighbours.unwrap(),
        dims.predictor_surface.unwrap(),
    );
    let predictor = TopologyPredictor::from_bundle(&bundle).unwrap().unwrap();
    let mut sizes = Vec::new();
    for suffix in ["io", "io2"] {
        let io = common::read_npz(&dir.join(format!("topology_predictor.{suffix}.npz")));
        let (vertices, points, normals) = (
            rows(&io["vertices"]),
            rows(&io["points"]),
            rows(&io["normals"]),
        );
        let f = predictor_features(&vertices, &points, &normals, k, m).unwrap();
        let neighbours: Vec<i64> = f.neighbours.iter().map(|&i| i64::from(i)).collect();
        assert_eq!(neighbours, ints(&io["neighbours"]), "{suffix} neighbours");
        let colour: Vec<i64> = f.colour.iter().map(|&c| i64::from(c)).collect();
        assert_eq!(colour, ints(&io["colour"]), "{suffix} colour");
        match &io["neighbour_mask"] {
            Array::Bool(_, mask) => assert_eq!(&f.neighbour_mask, mask, "{suffix} mask"),
            _ => panic!("the mask is not bool"),
        }
        for (name, got) in [
            ("positions", &f.positions),
            ("scale", &f.scale),
            ("pair", &f.pair),
            ("surface", &f.surface),
        ] {
            assert_close(&format!("{suffix} {name}"), got, io[name].f32s());
        }
        let e = predictor
            .embeddings(&vertices, &points, &normals, &mut || true)
            .unwrap();
        let want = io["embeddings"].f32s();
        let width = e.edge_width + e.face_width;
        let got: Vec<f32> = e
            .edge
            .chunks_exact(e.edge_width)
            .zip(e.face.chunks_exact(e.face_width))
            .flat_map(|(a, b)| a.iter().chain(b).copied())
            .collect();
        assert_eq!(io["embeddings"].shape(), [vertices.len(), width]);
        assert_close(&format!("{suffix} embeddings"), &got, want);
        sizes.push(vertices.len());
    }
    assert_ne!(sizes[0], sizes[1], "two vertex counts through one plan");
}

#[test]
fn a_bundle_without_the_predictor_dims_is_refused_by_name() {
    let dir = bundle_dir();
    let mut files = std::collections::BTreeMap::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        files.insert(name, std::fs::read(&path).unwrap());
    }
    let mut manifest: serde_json::Value = serde_json::from_slice(&files["manifest.json"]).unwrap();
    manifest["dims"]
        .as_object_mut()
        .unwrap()
        .remove("predictor_surface");
    files.insert(
        "manifest.json".into(),
        serde_json::to_vec(&manifest).unwrap(),
    );
    let err = TopologyPredictor::from_bundle(&Bundle::from_files(files).unwrap()).unwrap_err();
    assert!(
        err.to_string().contains("no dims.predictor_surface"),
        "{err}"
    );
}
