//! `nexus topology roundtrip` and `generate` end to end, with tract running
//! the engine's test bundle (`engine/tests/data/bundle`, random weights from
//! `engine/tests/make_test_model.py`). The weights are random, so these
//! tests check the JSON contract, value ranges, the written mesh and the
//! error lines, not the quality of the topology.

use crate::common::{fails_with, fixture, ok_json};
use std::path::{Path, PathBuf};

use serde_json::Value;

fn rock() -> PathBuf {
    fixture("rock.ply")
}

fn test_bundle() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../engine/tests/data/bundle")
}

const SCORE_KEYS: [&str; 6] = [
    "edge_precision",
    "edge_recall",
    "edge_f1",
    "face_precision",
    "face_recall",
    "face_f1",
];

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

fn sorted(names: &[&str]) -> Vec<String> {
    let mut k: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    k.sort();
    k
}

fn check_scores(v: &Value) {
    for k in SCORE_KEYS {
        let x = v[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} is not a number: {v}"));
        assert!((0.0..=1.0).contains(&x), "{k} = {x}");
    }
    for kind in ["edge", "face"] {
        let (p, r, f1) = (
            v[format!("{kind}_precision")].as_f64().unwrap(),
            v[format!("{kind}_recall")].as_f64().unwrap(),
            v[format!("{kind}_f1")].as_f64().unwrap(),
        );
        let want = if p + r > 0.0 {
            2.0 * p * r / (p + r)
        } else {
            0.0
        };
        assert!((f1 - want).abs() < 1e-9, "{kind} F1 {f1} vs {want}");
    }
}

#[test]
fn roundtrip_prints_the_six_scores() {
    let bundle = test_bundle();
    let v = ok_json(&[
        "topology",
        "roundtrip",
        rock().to_str().unwrap(),
        "--json",
        "--bundle",
        bundle.to_str().unwrap(),
    ]);
    assert_eq!(keys(&v), sorted(&SCORE_KEYS));
    check_scores(&v);
}

#[test]
fn generate_writes_the_mesh_it_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("generated.ply");
    let bundle = test_bundle();
    let rock = rock();
    let args = [
        "topology",
        "generate",
        rock.to_str().unwrap(),
        "--steps",
        "3",
        "--seed",
        "5",
        "--samples",
        "2000",
        "--json",
        "--bundle",
        bundle.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    let v = ok_json(&args);
    let mut want = SCORE_KEYS.to_vec();
    want.extend([
        "cd",
        "hd",
        "faces",
        "true_faces",
        "topology_source",
        "non_manifold_share",
        "boundary_share",
    ]);
    assert_eq!(keys(&v), sorted(&want));
    check_scores(&v);
    for share in ["non_manifold_share", "boundary_share"] {
        let share = v[share].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{v}");
    }
    let faces = v["faces"].as_u64().unwrap();
    if faces > 0 {
        let (cd, hd) = (v["cd"].as_f64().unwrap(), v["hd"].as_f64().unwrap());
        // Both meshes are normalized into [-1, 1]^3 first.
        assert!(
            cd >= 0.0 && hd >= cd / 2.0 && hd <= 2.0 * 3f64.sqrt(),
            "{v}"
        );
    } else {
        assert!(v["cd"].is_null() && v["hd"].is_null());
    }
    let info = ok_json(&["info", out.to_str().unwrap()]);
    assert_eq!(info["faces"].as_u64(), Some(faces));
    assert_eq!(
        info["vertices"].as_u64(),
        Some(19),
        "rock.ply keeps its 19 cells"
    );
    if faces > 0 {
        let edges = info["edges"].as_f64().unwrap();
        let boundary = info["boundary_edges"].as_f64().unwrap();
        assert_eq!(v["boundary_share"].as_f64(), Some(boundary / edges), "{v}");
    }
    assert_eq!(v["true_faces"].as_u64(), Some(34), "rock.ply's 34 faces");
    assert_eq!(ok_json(&args), v, "same seed, same report");
    // the test bundle has the latent pair alone
    assert_eq!(v["topology_source"], "latent", "{v}");
    fails_with(
        &[&args[..], &["--topology", "predictor"]].concat(),
        "has no topology predictor",
    );
    fails_with(&[&args[..], &["--topology", "guess"]].concat(), "guess");
}

#[test]
fn a_cap_of_two_faces_per_edge_writes_an_edge_manifold_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("capped.ply");
    let rock = rock();
    // the shipped bundle: the random test weights may decode no face at all
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let generate = |extra: &[&str]| {
        let mut args = vec![
            "topology",
            "generate",
            rock.to_str().unwrap(),
            "--samples",
            "2000",
        ];
        args.extend(["--json", "--bundle", shipped.to_str().unwrap()]);
        args.extend(extra);
        ok_json(&args)
    };
    let capped = generate(&["--faces-per-edge", "2", "-o", out.to_str().unwrap()]);
    let free = generate(&[]);
    // the shipped bundle's default is its predictor, as in `nexus generate`
    assert_eq!(free["topology_source"], "predictor", "{free}");
    let latent = generate(&["--topology", "latent"]);
    assert_eq!(latent["topology_source"], "latent", "{latent}");
    check_scores(&capped);
    assert_eq!(capped["non_manifold_share"].as_f64(), Some(0.0), "{capped}");
    let faces = capped["faces"].as_u64().unwrap();
    assert!(faces > 0 && faces <= free["faces"].as_u64().unwrap());
    let info = ok_json(&["info", out.to_str().unwrap()]);
    assert_eq!(info["non_manifold_edges"].as_u64(), Some(0), "{info}");
    assert_eq!(info["faces"].as_u64(), Some(faces));
    let rt = ["topology", "roundtrip", rock.to_str().unwrap(), "--json"];
    let rt_capped = ok_json(&[&rt[..], &["--faces-per-edge", "2"]].concat());
    check_scores(&rt_capped);
    // the surface decoding: edge-manifold too, and the written mesh is what
    // it reports
    let surface_out = dir.path().join("surface.ply");
    let surface = generate(&["--decode", "surface", "-o", surface_out.to_str().unwrap()]);
    check_scores(&surface);
    assert_eq!(
        surface["non_manifold_share"].as_f64(),
        Some(0.0),
        "{surface}"
    );
    let info = ok_json(&["info", surface_out.to_str().unwrap()]);
    assert_eq!(info["non_manifold_edges"].as_u64(), Some(0), "{info}");
    assert_eq!(info["faces"], surface["faces"]);
}

#[test]
fn a_minimum_face_probability_keeps_the_default_faces_and_refuses_bad_values() {
    let rock = rock();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let rt = |extra: &[&str]| {
        let mut args = vec!["topology", "roundtrip", rock.to_str().unwrap(), "--json"];
        args.extend(["--bundle", shipped.to_str().unwrap()]);
        args.extend(extra);
        ok_json(&args)
    };
    let plain = rt(&[]);
    let probable = rt(&["--min-face-probability", "0.0625"]);
    check_scores(&probable);
    // every face of the paper's rule has a probability above 1/16, so none is lost
    for key in ["edge_recall", "face_recall"] {
        let (a, b) = (
            plain[key].as_f64().unwrap(),
            probable[key].as_f64().unwrap(),
        );
        assert!(b >= a, "{key}: {b} < {a}");
    }
    check_scores(&rt(&[
        "--min-face-probability",
        "0.0625",
        "--faces-per-edge",
        "2",
    ]));
    for bad in ["0", "1.5", "NaN"] {
        let args = ["topology", "roundtrip", rock.to_str().unwrap()];
        let args = [&args[..], &["--min-face-probability", bad]].concat();
        fails_with(&args, "is not strictly between 0 and 1");
    }
}

#[test]
fn a_symmetric_round_trip_reports_scores_and_refuses_bad_counts() {
    let rock = rock();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let rt = |k: &str| {
        let args = ["topology", "roundtrip", rock.to_str().unwrap(), "--json"];
        let extra = ["--bundle", shipped.to_str().unwrap(), "--symmetries", k];
        ok_json(&[&args[..], &extra].concat())
    };
    let (one, eight) = (rt("1"), rt("8"));
    check_scores(&eight);
    // the shipped autoencoder errs differently on each image; pooled, it misses fewer faces
    let f1 = |v: &Value| v["face_f1"].as_f64().unwrap();
    assert!(f1(&eight) > f1(&one), "{eight} against {one}");
    for bad in ["0", "9"] {
        let args = [
            "topology",
            "roundtrip",
            rock.to_str().unwrap(),
            "--symmetries",
            bad,
        ];
        fails_with(&args, "symmetries is outside 1..=8");
    }
}

#[test]
fn pooled_topology_samples_report_scores_and_refuse_zero() {
    let rock = rock();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let (rock, shipped) = (rock.to_str().unwrap(), shipped.to_str().unwrap());
    let args = |k| {
        vec![
            "topology",
            "generate",
            rock,
            "--samples",
            "2000",
            "--json",
            "--bundle",
            shipped,
            "--topology",
            "latent",
            "--topology-samples",
            k,
        ]
    };
    let (one, four) = (ok_json(&args("1")), ok_json(&args("4")));
    check_scores(&four);
    assert_ne!(
        one["edge_f1"], four["edge_f1"],
        "four samples decode other edges"
    );
    fails_with(&args("0"), "0 topology samples is outside 1..=64");
}

fn copy_bundle(to: &Path) {
    for name in [
        "manifest.json",
        "topology_encoder.onnx",
        "topology_decoder.onnx",
        "topology_denoiser.onnx",
    ] {
        std::fs::copy(test_bundle().join(name), to.join(name)).unwrap();
    }
}

#[test]
fn bad_bundles_fail_with_one_clear_line() {
    let rock = rock();
    let rock = rock.to_str().unwrap();
    fails_with(
        &[
            "topology",
            "roundtrip",
            rock,
            "--bundle",
            "/nonexistent/bundle",
        ],
        "missing bundle file /nonexistent/bundle/manifest.json",
    );
    let dir = tempfile::tempdir().unwrap();
    let b = dir.path().to_str().unwrap();
    copy_bundle(dir.path());
    let decoder = dir.path().join("topology_decoder.onnx");
    let bytes = std::fs::read(&decoder).unwrap();
    std::fs::write(&decoder, &bytes[..bytes.len() / 2]).unwrap();
    fails_with(
        &["topology", "generate", rock, "--bundle", b],
        "sha256 mismatch for topology_decoder.onnx",
    );
    std::fs::remove_file(&decoder).unwrap();
    fails_with(
        &["topology", "roundtrip", rock, "--bundle", b],
        "topology_decoder.onnx",
    );
    // Truncated, with the manifest hash updated: tract refuses it.
    let truncated = &bytes[..bytes.len() / 2];
    std::fs::write(&decoder, truncated).unwrap();
    let manifest = dir.path().join("manifest.json");
    let mut m: Value = serde_json::from_slice(&std::fs::read(&manifest).unwrap()).unwrap();
    let old = m["models"]["topology_decoder"]["sha256"]
        .as_str()
        .unwrap()
        .to_string();
    m["models"]["topology_decoder"]["sha256"] = sha256_of(truncated).into();
    std::fs::write(&manifest, serde_json::to_vec(&m).unwrap()).unwrap();
    fails_with(
        &["topology", "roundtrip", rock, "--bundle", b],
        "model topology_decoder: invalid ONNX",
    );
    // A graph whose inputs are not the manifest's.
    std::fs::write(&decoder, &bytes).unwrap();
    m["models"]["topology_decoder"]["sha256"] = old.into();
    m["models"]["topology_decoder"]["inputs"][1]["name"] = "points".into();
    std::fs::write(&manifest, serde_json::to_vec(&m).unwrap()).unwrap();
    fails_with(
        &["topology", "roundtrip", rock, "--bundle", b],
        "model topology_decoder: ONNX inputs are",
    );
}

/// sha256 through the engine's public helper (itself checked against the
/// FIPS vector in the engine's unit tests).
fn sha256_of(bytes: &[u8]) -> String {
    nexus_engine::bundle::sha256_hex(bytes)
}
