//! The `nexus` binary end to end: JSON contracts and clean failures.

use crate::common::{fails_with, fixture, nexus, ok_json, s};

use serde_json::Value;

#[test]
fn info_reports_the_fixture() {
    let info = ok_json(&["info", s(&fixture("rock.ply"))]);
    assert_eq!(info["vertices"], 19);
    assert_eq!(info["faces"], 34);
    // A closed genus-0 triangle mesh: E = 3F/2 and V - E + F = 2.
    assert_eq!(info["edges"], 51);
    assert_eq!(info["components"], 1);
    assert_eq!(info["watertight"], true);
    assert_eq!(info["manifold"], true);
    assert_eq!(info["bbox"]["min"].as_array().unwrap().len(), 3);
}

#[test]
fn octree_encode_json_and_container_decode_agree() {
    let dir = tempfile::tempdir().unwrap();
    let rock = fixture("rock.ply");
    let j = ok_json(&["octree", "encode", s(&rock), "--depth", "9", "--json"]);
    assert_eq!(j["depth"], 9);
    let levels = j["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 9);
    assert_eq!(levels[0].as_array().unwrap().len(), 1);
    // Each level has as many bytes as the previous level has set bits, and
    // the last level's set bits are the vertices.
    let mut expected = 1u64;
    for level in levels {
        let bytes: Vec<u64> = level
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_u64().unwrap())
            .collect();
        assert_eq!(bytes.len() as u64, expected);
        expected = bytes.iter().map(|b| b.count_ones() as u64).sum();
    }
    assert_eq!(j["vertices"].as_u64().unwrap(), expected);
    assert!((15..=19).contains(&expected));

    let container = dir.path().join("rock.nxo");
    let out = nexus(&["octree", "encode", s(&rock), "-o", s(&container)]);
    assert!(out.status.success());
    let ply = dir.path().join("cells.ply");
    let out = nexus(&["octree", "decode", s(&container), "-o", s(&ply)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = ok_json(&["info", s(&ply)]);
    assert_eq!(info["vertices"], j["vertices"]);
    assert_eq!(info["faces"], 0);
    // Cell centres of a normalized shape stay inside [-1, 1].
    for k in 0..3 {
        assert!(info["bbox"]["min"][k].as_f64().unwrap() >= -1.0);
        assert!(info["bbox"]["max"][k].as_f64().unwrap() <= 1.0);
    }
    // The JSON form decodes too.
    let json_path = dir.path().join("rock.json");
    std::fs::write(&json_path, j.to_string()).unwrap();
    assert!(nexus(&["octree", "decode", s(&json_path), "-o", s(&ply)])
        .status
        .success());
}

/// A tetrahedron whose embeddings make every pair space-like (t = 0) plus a
/// fifth vertex with a huge temporal part, time-like to all: the decoder
/// must return the 6 tetrahedron edges and 4 faces, wound outward.
fn tetra_input() -> Value {
    let positions = TETRA;
    // Edge embeddings: s in R^2, t in R^2. Distinct s with t = 0 are
    // space-like; vertex 4's |t|^2 = 20000 outweighs any |s|^2 here.
    let edge = [
        [0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 100.0, 100.0],
    ];
    // Face embeddings: s in R^3 at the tetrahedron corners, t = 0, so every
    // triangle has a positive spatial area and no temporal one.
    let face = [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        [5.0, 5.0, 5.0, 0.0, 0.0, 0.0],
    ];
    serde_json::json!({"positions": positions, "edge": edge, "face": face})
}

const TETRA: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [3.0, 3.0, 3.0],
];

fn signed_volume(positions: &[[f64; 3]], faces: &[[usize; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| positions[i]);
            (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0
        })
        .sum()
}

#[test]
fn topology_decode_recovers_a_tetrahedron() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("tetra.json");
    std::fs::write(&input, tetra_input().to_string()).unwrap();
    let out_mesh = dir.path().join("tetra.obj");
    let j = ok_json(&[
        "topology",
        "decode",
        s(&input),
        "--json",
        "-o",
        s(&out_mesh),
    ]);
    let mut edges: Vec<[u64; 2]> = j["edges"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| [e[0].as_u64().unwrap(), e[1].as_u64().unwrap()])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    edges.sort();
    assert_eq!(edges, vec![[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]);
    let faces: Vec<[usize; 3]> = j["faces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| [0, 1, 2].map(|k| f[k].as_u64().unwrap() as usize))
        .collect();
    assert_eq!(faces.len(), 4);
    assert!((signed_volume(&TETRA, &faces) - 1.0 / 6.0).abs() < 1e-9);
    let info = ok_json(&["info", s(&out_mesh)]);
    assert_eq!(info["faces"], 4);
    assert_eq!(info["watertight"], true);
    assert_eq!(info["isolated_vertices"], 1);
}

#[test]
fn topology_decode_caps_the_faces_per_edge() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("tetra.json");
    std::fs::write(&input, tetra_input().to_string()).unwrap();
    let decode = |cap: &str| {
        ok_json(&[
            "topology",
            "decode",
            s(&input),
            "--json",
            "--faces-per-edge",
            cap,
        ])
    };
    let count = |j: &serde_json::Value, key: &str| j[key].as_array().unwrap().len();
    // any two faces of a tetrahedron share an edge: a cap of 1 keeps one face
    let one = decode("1");
    assert_eq!((count(&one, "edges"), count(&one, "faces")), (6, 1));
    // every edge of it has exactly two faces: a cap of 2 keeps them all
    assert_eq!(count(&decode("2"), "faces"), 4);
    // a closed tetrahedron is a surface: the surface decoding (the default)
    // keeps it whole, and its edges are those of the kept faces
    let surface = ok_json(&["topology", "decode", s(&input), "--json"]);
    assert_eq!((count(&surface, "edges"), count(&surface, "faces")), (6, 4));
    let both = nexus(&[
        "topology",
        "decode",
        s(&input),
        "--json",
        "--decode",
        "surface",
        "--faces-per-edge",
        "2",
    ]);
    assert!(!both.status.success());
    assert!(String::from_utf8_lossy(&both.stderr).contains("--faces-per-edge"));
}

#[test]
fn topology_decode_reads_the_input_points_as_evidence() {
    // an octahedron whose embeddings say nothing (every interval 0), and
    // points with normals on its eight faces
    let positions = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for signs in 0..8 {
        let s = [0, 1, 2].map(|k| if signs >> k & 1 == 1 { -1.0 } else { 1.0 });
        for i in 0..=6 {
            for j in 0..=6 - i {
                let (a, b) = (i as f64 / 6.0, j as f64 / 6.0);
                points.push([a * s[0], b * s[1], (1.0 - a - b) * s[2]]);
                normals.push(s.map(|x| x / 3f64.sqrt()));
            }
        }
    }
    let zeros = vec![vec![0.0; 4]; 6];
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, j: serde_json::Value| {
        let path = dir.path().join(name);
        std::fs::write(&path, j.to_string()).unwrap();
        path
    };
    let with = write(
        "with.json",
        serde_json::json!({"positions": positions, "edge": zeros, "face": zeros,
                           "points": points, "normals": normals}),
    );
    let out = dir.path().join("octahedron.obj");
    let j = ok_json(&["topology", "decode", s(&with), "--json", "-o", s(&out)]);
    assert_eq!(j["faces"].as_array().unwrap().len(), 8, "{j}");
    let info = ok_json(&["info", s(&out)]);
    assert_eq!(info["watertight"], true, "{info}");
    let alone = ok_json(&[
        "topology",
        "decode",
        s(&with),
        "--json",
        "--evidence-scale",
        "0",
    ]);
    assert_ne!(
        alone["faces"], j["faces"],
        "the intervals alone cannot tell"
    );
    let half = write(
        "half.json",
        serde_json::json!({"positions": positions, "edge": zeros, "face": zeros, "points": points}),
    );
    fails_with(&["topology", "decode", s(&half), "--json"], "go together");
}

#[test]
fn topology_decode_reads_npz() {
    use npyz::WriterBuilder;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tetra.npz");
    let input = tetra_input();
    let mut npz = npyz::npz::NpzWriter::create(&path).unwrap();
    for name in ["positions", "edge", "face"] {
        let rows = input[name].as_array().unwrap();
        let width = rows[0].as_array().unwrap().len() as u64;
        let data: Vec<f64> = rows
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect();
        let mut w = npz
            .array::<f64>(name, Default::default())
            .unwrap()
            .default_dtype()
            .shape(&[rows.len() as u64, width])
            .begin_nd()
            .unwrap();
        w.extend(data).unwrap();
        w.finish().unwrap();
    }
    drop(npz);
    let j = ok_json(&["topology", "decode", s(&path), "--json"]);
    assert_eq!(j["edges"].as_array().unwrap().len(), 6);
    assert_eq!(j["faces"].as_array().unwrap().len(), 4);

    // A declared shape above the limit is refused before decompressing:
    // a header for 2^25 x 3 values, with only three of them written.
    let huge = dir.path().join("huge.npz");
    let mut npz = npyz::npz::NpzWriter::create(&huge).unwrap();
    let mut w = npz
        .array::<f32>("positions", Default::default())
        .unwrap()
        .default_dtype()
        .shape(&[1 << 25, 3])
        .begin_nd()
        .unwrap();
    w.extend([0.0f32; 3]).unwrap();
    drop(w);
    drop(npz);
    fails_with(
        &["topology", "decode", s(&huge), "--json"],
        "above the limit",
    );
}

#[test]
fn sample_orient_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let rock = fixture("rock.ply");
    let pts = dir.path().join("pts.ply");
    let out = nexus(&[
        "sample",
        s(&rock),
        "-n",
        "500",
        "--seed",
        "3",
        "-o",
        s(&pts),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = ok_json(&["info", s(&pts)]);
    assert_eq!(info["vertices"], 500);
    assert_eq!(info["normals"], true);

    let oriented = dir.path().join("oriented.glb");
    assert!(nexus(&["orient", s(&rock), "-o", s(&oriented)])
        .status
        .success());
    let info = ok_json(&["info", s(&oriented)]);
    assert_eq!(info["consistently_oriented"], true);
    assert_eq!(info["faces"], 34);

    // A mesh against itself (after a GLB round trip): near zero, with NC a
    // property of the prediction alone.
    let e = ok_json(&[
        "eval",
        s(&oriented),
        s(&rock),
        "--samples",
        "20000",
        "--json",
    ]);
    for key in ["cd", "hd", "ecd", "nc", "verts", "faces"] {
        assert!(e.get(key).is_some(), "missing {key}");
    }
    assert!(e["cd"].as_f64().unwrap() < 0.02, "{e}");
    assert!(e["ecd"].as_f64().unwrap() < 0.02, "{e}");
    assert_eq!(e["faces"], 34);
    // Against a different shape: clearly larger.
    // A unit cube: the same bounding box after normalization, another shape.
    let cube = dir.path().join("cube.obj");
    std::fs::write(
        &cube,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
         f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n\
         f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n",
    )
    .unwrap();
    let far = ok_json(&["eval", s(&cube), s(&rock), "--samples", "20000", "--json"]);
    assert!(
        far["cd"].as_f64().unwrap() > 3.0 * e["cd"].as_f64().unwrap(),
        "{far}"
    );
}

#[test]
fn eval_set_mode_matches_by_relative_path() {
    let dir = tempfile::tempdir().unwrap();
    let (pred, gt) = (dir.path().join("pred"), dir.path().join("gt"));
    for d in [&pred, &gt] {
        std::fs::create_dir_all(d.join("sub")).unwrap();
    }
    std::fs::copy(fixture("rock.ply"), gt.join("sub/rock.ply")).unwrap();
    std::fs::copy(fixture("rock.ply"), gt.join("other.ply")).unwrap();
    assert!(nexus(&[
        "orient",
        s(&fixture("rock.ply")),
        "-o",
        s(&pred.join("sub/rock.glb"))
    ])
    .status
    .success());
    std::fs::write(pred.join("broken.obj"), "v 0 0\nf 1 2 3\n").unwrap();
    // Folder links (here loops) are not followed: no phantom meshes.
    #[cfg(unix)]
    for d in [&pred, &gt] {
        std::os::unix::fs::symlink(".", d.join("loop")).unwrap();
    }
    let j = ok_json(&["eval", s(&pred), s(&gt), "--samples", "5000", "--json"]);
    assert_eq!(j["count"], 1);
    assert_eq!(j["failures"], 1);
    let rows = j["meshes"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert!(j["mean"]["cd"].as_f64().unwrap() < 0.05);
}

#[test]
fn bad_input_fails_with_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let rock = fixture("rock.ply");
    fails_with(&["info", "/no/such/file.ply"], "/no/such/file.ply");
    let garbage = dir.path().join("garbage.ply");
    std::fs::write(&garbage, b"ply\nformat nonsense\n").unwrap();
    fails_with(&["info", s(&garbage)], "garbage.ply");
    let nan = dir.path().join("nan.obj");
    std::fs::write(&nan, "v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n").unwrap();
    fails_with(&["info", s(&nan)], "nan.obj");
    let empty = dir.path().join("empty.obj");
    std::fs::write(&empty, "# nothing\n").unwrap();
    fails_with(&["octree", "encode", s(&empty), "--json"], "empty.obj");
    fails_with(&["octree", "encode", s(&rock), "--depth", "0"], "depth 0");
    fails_with(&["octree", "encode", s(&rock), "--depth", "17"], "depth 17");
    let bad_container = dir.path().join("bad.nxo");
    std::fs::write(&bad_container, b"NXOT\x01\x09\x00\x00").unwrap();
    fails_with(
        &[
            "octree",
            "decode",
            s(&bad_container),
            "-o",
            s(&dir.path().join("x.ply")),
        ],
        "truncated",
    );
    let bad_json = dir.path().join("bad.json");
    std::fs::write(
        &bad_json,
        r#"{"positions": [[0,0,0]], "edge": [[0,0,0]], "face": [[0,0]]}"#,
    )
    .unwrap();
    fails_with(&["topology", "decode", s(&bad_json), "--json"], "bad.json");
    fails_with(
        &["sample", s(&empty), "-o", s(&dir.path().join("p.ply"))],
        "empty.obj",
    );
    fails_with(&["eval", s(&rock), "/no/such/gt.ply"], "gt.ply");
    fails_with(&["eval", s(&rock), s(&rock), "--samples", "0"], "--samples");
}

#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    use std::process::{Command, Stdio};
    // `nexus info x --json | head -c 0`: the reader is gone before the write
    let rock = fixture("rock.ply");
    let mut child = Command::new(env!("CARGO_BIN_EXE_nexus"))
        .args(["info", s(&rock)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
