//! `nexus generate` and `nexus vertices` on the shipped bundle
//! (`models/nexus-tiny`), run by tract: the JSON contract, the written mesh
//! and the error lines. Quality is measured by the set evaluation
//! (docs/evaluation.md), not here.

use std::process::Command;

use crate::common::{fails_with, fixture, nexus, ok_json, s};

#[test]
fn generate_without_input_writes_out_glb_from_the_sample() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nexus"))
        .args(["generate", "--json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let glb = dir.path().join("out.glb");
    let info = ok_json(&["info", s(&glb)]);
    assert_eq!(info["faces"], j["faces"]);
    assert!(j["faces"].as_u64().unwrap() > 0, "{j}");
    assert_eq!(j["vertices_per_level"].as_array().unwrap().len(), 9);
    // farthest point sampling, the default, is one step; the models take a level each
    assert_eq!(j["vertex_source"], "farthest");
    assert_eq!(j["level_s"].as_array().unwrap().len(), 1);
    for stage in ["condition", "vertices", "topology", "decode", "orient"] {
        assert!(j["stage_s"][stage].as_f64().unwrap() >= 0.0, "{stage}: {j}");
    }
    let learned = ok_json(&["generate", "--vertices", "learned", "-o", s(&glb), "--json"]);
    assert_eq!(learned["vertex_source"], "learned");
    assert_eq!(learned["level_s"].as_array().unwrap().len(), 9);
    fails_with(
        &["generate", "--cover", "2", "-o", s(&glb)],
        "farthest point sampling leaves none",
    );
    fails_with(
        &["generate", "--vertices", "octree", "-o", s(&glb)],
        "unknown vertex source",
    );
}

#[test]
fn generate_from_a_mesh_and_from_its_point_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let quick = ["--json"];
    let out = dir.path().join("rock.obj");
    let rock = fixture("rock.ply");
    let mut args = vec!["generate", s(&rock), "-o", s(&out), "--faces", "200"];
    args.extend(quick);
    let j = ok_json(&args);
    assert_eq!(j["face_budget"], 200);
    let manifest: serde_json::Value = serde_json::from_slice(
        &std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/nexus-tiny/manifest.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let dims = &manifest["dims"];
    let wanted = dims.get("near_points").unwrap_or(&dims["points"]);
    assert_eq!(&j["points"], wanted, "the bundle's point count by default");
    assert_eq!(ok_json(&["info", s(&out)])["faces"], j["faces"]);

    let cloud = dir.path().join("cloud.ply");
    let sampled = nexus(&["sample", s(&rock), "-n", "3000", "-o", s(&cloud)]);
    assert!(sampled.status.success());
    let mut args = vec!["generate", s(&cloud), "-o", s(&out)];
    args.extend(quick);
    let j = ok_json(&args);
    assert_eq!(j["points"], 3000);
    // The same input and seed give the same mesh.
    let again = ok_json(&args);
    assert_eq!(j["faces"], again["faces"]);
    assert_eq!(j["vertices"], again["vertices"]);
    // the default, the surface decoding: an edge-manifold mesh within the
    // budget
    let info = ok_json(&["info", s(&out)]);
    assert_eq!(info["faces"], j["faces"]);
    assert_eq!(info["non_manifold_edges"], 0, "{info}");
    assert!(j["faces"].as_u64().unwrap() <= j["face_budget"].as_u64().unwrap());
    args.extend(["--decode", "threshold"]);
    let threshold = ok_json(&args);
    assert_eq!(ok_json(&["info", s(&out)])["faces"], threshold["faces"]);
    args.extend(["--faces-per-edge", "2"]);
    let capped = ok_json(&args);
    assert_eq!(ok_json(&["info", s(&out)])["faces"], capped["faces"]);
}

#[test]
fn vertices_reports_the_distance_to_the_true_vertices() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("v.ply");
    let rock = fixture("rock.ply");
    let j = ok_json(&[
        "vertices",
        s(&rock),
        "--steps",
        "1",
        "--json",
        "-o",
        s(&out),
    ]);
    let n = j["vertices"].as_u64().unwrap();
    assert!(n > 0);
    assert_eq!(j["level_s"].as_array().unwrap().len(), 9);
    assert_eq!(j["true_vertices"], 19);
    let cd = j["vertex_cd"].as_f64().unwrap();
    assert!(cd.is_finite() && cd > 0.0 && cd < 2.0, "{j}");
    let share = j["within_one_cell"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share));
    assert_eq!(ok_json(&["info", s(&out)])["vertices"].as_u64(), Some(n));
}

#[test]
fn the_budget_selection_bounds_vertices_and_faces_by_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let rock = fixture("rock.ply");
    let v = ok_json(&[
        "vertices",
        s(&rock),
        "--faces",
        "120",
        "--selection",
        "budget",
        "--json",
    ]);
    assert_eq!(v["selection"], "budget");
    let n = v["vertices"].as_u64().unwrap();
    assert!((48..=60).contains(&n), "{n} vertices for 120 faces: {v}");
    let out = dir.path().join("rock.obj");
    let j = ok_json(&[
        "generate",
        s(&rock),
        "-o",
        s(&out),
        "--faces",
        "120",
        "--selection",
        "budget",
        "--vertices",
        "learned",
        "--json",
    ]);
    let grown = j["vertices_per_level"].as_array().unwrap().last().cloned();
    assert_eq!(grown.and_then(|x| x.as_u64()), Some(n), "the same vertices");
    let faces = j["faces"].as_u64().unwrap();
    assert!((1..=120).contains(&faces), "{faces} faces: {j}");
}

#[test]
fn generate_errors_are_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let bare = dir.path().join("bare.obj");
    std::fs::write(&bare, "v 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    fails_with(&["generate", s(&bare)], "without normals");
    fails_with(&["generate", "/no/such.ply"], "/no/such.ply");
    let rock = fixture("rock.ply");
    fails_with(&["generate", s(&rock), "--faces", "0"], "face budget 0");
    // An output that cannot be written fails before the work, in one line.
    fails_with(
        &["generate", s(&rock), "-o", "out.xyz"],
        "unknown mesh format",
    );
    fails_with(
        &["generate", s(&rock), "-o", "out.stl"],
        "unsupported: writing",
    );
    fails_with(
        &["orient", s(&rock), "-o", "out.xyz"],
        "unknown mesh format",
    );
    // A failing write prints no success line first: the error is the only line.
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &[
            "sample",
            s(&rock),
            "-n",
            "0",
            "-o",
            s(&dir.path().join("none.ply")),
        ],
        "--count 0 is outside", // before the work, not when the empty file is written
    );
    fails_with(&["generate", s(&rock), "--depth", "12"], "depth 12");
    // argument errors too: one line, exit 1 (clap's own are several, exit 2)
    fails_with(&["generate", s(&rock), "--seed", "-1"], "'-1'");
    fails_with(&["generate", s(&rock), "--faces", "-1"], "'-1'");
    fails_with(&["generate", s(&rock), "--depth", "300"], "--depth");
    fails_with(&["generate", s(&rock), "--decode", "poisson"], "poisson");
    fails_with(&["topology", "decode", s(&rock)], "--output");
    fails_with(&["no-such-command"], "no-such-command");
    // counts are checked before anything is allocated
    fails_with(
        &["sample", s(&rock), "-n", "100000000", "-o", "x.ply"],
        "--count 100000000 is outside 1..=",
    );
    fails_with(
        &["eval", s(&rock), s(&rock), "--samples", "100000000"],
        "--samples",
    );
    // the vertex stage takes the pipeline's face budget
    fails_with(
        &["vertices", s(&rock), "--faces", "30000"],
        "face budget 30000",
    );
    fails_with(&["generate", s(&rock), "--sampler", "ddim"], "ddim");
    // Step counts are capped: an error, not a run without end.
    fails_with(
        &["generate", s(&rock), "--steps", "1000000"],
        "above the limit",
    );
    fails_with(
        &["generate", s(&rock), "--topology-steps", "1000000"],
        "above the limit",
    );
    fails_with(
        &["vertices", s(&rock), "--steps", "1000000"],
        "above the limit",
    );
    // The point count is checked before sampling (nothing is allocated).
    fails_with(
        &["generate", s(&rock), "--points", "200000000"],
        "above the limit",
    );
    fails_with(&["generate", s(&rock), "--selection", "median"], "median");
    fails_with(&["vertices", s(&rock), "--selection", "median"], "median");
    fails_with(
        &["generate", s(&rock), "--bundle", s(dir.path())],
        "manifest.json",
    );
    fails_with(&["vertices", s(&bare)], "without normals");
}
