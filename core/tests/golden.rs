//! Recomputes every golden vector in `tests/golden/` (written by
//! `cargo run -p nexus-core --example make_golden`) and compares: integers
//! exactly, floats within each file's tolerance. Python and JS tests read the
//! same files.

use std::path::PathBuf;

use nexus_core::{
    interval::{edge_interval, face_interval},
    mesh::{dequantize_point, normalize_positions, quantize_mesh, quantize_point, Mesh},
    metrics::{chamfer_distance, compare_topology, Topology},
    morton::morton_encode,
    occupancy::{child_distances, Selection},
    octree::{encode_octree, Octree},
    sample::farthest_point_sampling,
    spatial::KdTree,
    symmetry::{yaw_symmetry, YAW_SYMMETRIES},
    topology::{
        decode_topology, ensemble_embeddings,
        features::{predictor_features, PAIR_FEATURES, SURFACE_FEATURES},
        DecodeOptions,
    },
};
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/golden")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run the make_golden example)", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}

fn points(v: &Value) -> Vec<[f32; 3]> {
    v.as_array()
        .expect("array of points")
        .iter()
        .map(|p| {
            let p = p.as_array().expect("point");
            [0, 1, 2].map(|a| p[a].as_f64().expect("number") as f32)
        })
        .collect()
}

fn u32_rows<const N: usize>(v: &Value) -> Vec<[u32; N]> {
    v.as_array()
        .expect("rows")
        .iter()
        .map(|r| core::array::from_fn(|a| r[a].as_u64().expect("integer") as u32))
        .collect()
}

#[test]
fn quantization_matches() {
    let g = load("quantization.json");
    let pts = points(&g["points"]);
    for case in g["cases"].as_array().unwrap() {
        let depth = case["depth"].as_u64().unwrap() as u8;
        let cells: Vec<[u32; 3]> = u32_rows(&case["cells"]);
        let centres = points(&case["centres"]);
        for (i, p) in pts.iter().enumerate() {
            assert_eq!(
                quantize_point(*p, depth),
                cells[i],
                "point {i} depth {depth}"
            );
            assert_eq!(dequantize_point(cells[i], depth), centres[i]);
        }
    }
}

#[test]
fn normalization_matches() {
    let g = load("normalization.json");
    let tol = g["tolerance"].as_f64().unwrap() as f32;
    let mut pts = points(&g["points"]);
    let n = normalize_positions(&mut pts).unwrap();
    assert!((n.scale - g["scale"].as_f64().unwrap() as f32).abs() <= tol);
    for (a, b) in pts.iter().zip(points(&g["normalized"])) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() <= tol, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn octree_matches() {
    let g = load("octree.json");
    let depth = g["depth"].as_u64().unwrap() as u8;
    let mesh = Mesh {
        positions: points(&g["points"]),
        faces: u32_rows(&g["faces"]),
    };
    let q = quantize_mesh(&mesh, depth).unwrap();
    assert_eq!(q.cells, u32_rows::<3>(&g["cells"]));
    assert_eq!(q.faces, u32_rows::<3>(&g["quantized_faces"]));
    let map: Vec<u32> = g["vertex_map"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect();
    assert_eq!(q.vertex_map, map);
    let codes: Vec<u64> = g["morton"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(
        q.cells
            .iter()
            .map(|&c| morton_encode(c))
            .collect::<Vec<_>>(),
        codes
    );
    let levels: Vec<Vec<u8>> = g["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            l.as_array()
                .unwrap()
                .iter()
                .map(|b| b.as_u64().unwrap() as u8)
                .collect()
        })
        .collect();
    let octree = encode_octree(&q.cells, depth).unwrap();
    assert_eq!(octree.levels, levels);
    let hex: String = octree
        .to_bytes()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(hex, g["container_hex"].as_str().unwrap());
    let parsed = Octree::from_bytes(&octree.to_bytes()).unwrap();
    assert_eq!(parsed.decode().unwrap(), q.cells);
}

#[test]
fn intervals_match() {
    let g = load("intervals.json");
    let rel = g["tolerance"]["relative"].as_f64().unwrap();
    let abs = g["tolerance"]["absolute"].as_f64().unwrap();
    let z: Vec<Vec<f32>> = g["embeddings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect()
        })
        .collect();
    let close = |a: f64, b: f64| (a - b).abs() <= abs + rel * b.abs();
    for e in g["edges"].as_array().unwrap() {
        let (u, v) = (
            e[0].as_u64().unwrap() as usize,
            e[1].as_u64().unwrap() as usize,
        );
        let want = e[2].as_f64().unwrap();
        assert!(
            close(edge_interval(&z[u], &z[v]) as f64, want),
            "edge {u} {v}"
        );
    }
    for f in g["faces"].as_array().unwrap() {
        let [u, v, w] = [0, 1, 2].map(|k| f[k].as_u64().unwrap() as usize);
        let want = f[3].as_f64().unwrap();
        assert!(
            close(face_interval(&z[u], &z[v], &z[w]) as f64, want),
            "face {u} {v} {w}"
        );
    }
}

#[test]
fn decoding_matches() {
    let g = load("decoding.json");
    let width = g["width"].as_u64().unwrap() as usize;
    let flat = |v: &Value| -> Vec<f32> {
        v.as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter())
            .map(|x| x.as_f64().unwrap() as f32)
            .collect()
    };
    let (edge, face) = (flat(&g["edge_embeddings"]), flat(&g["face_embeddings"]));
    let n = edge.len() / width;
    let row = |z: &[f32], i: usize| z[i * width..(i + 1) * width].to_vec();
    // The stated margin: no edge interval within 1e-3 of the threshold, so the
    // sets cannot flip between float orders of summation.
    for u in 0..n {
        for v in u + 1..n {
            assert!(edge_interval(&row(&edge, u), &row(&edge, v)).abs() >= 1e-3);
        }
    }
    let decode = |faces_per_edge, min_face_probability| {
        let opts = DecodeOptions {
            faces_per_edge,
            min_face_probability,
            ..DecodeOptions::default()
        };
        decode_topology(&edge, width, &face, width, &opts).unwrap()
    };
    let plain = decode(None, None);
    assert_eq!(plain.edges, u32_rows::<2>(&g["edges"]));
    assert_eq!(plain.faces, u32_rows::<3>(&g["faces"]));
    // Likewise for every triangle of the decoded edges, kept or not.
    let is_edge = |u: u32, v: u32| plain.edges.contains(&[u.min(v), u.max(v)]);
    let mut triangles = 0;
    for u in 0..n as u32 {
        for v in u + 1..n as u32 {
            for w in v + 1..n as u32 {
                if is_edge(u, v) && is_edge(v, w) && is_edge(u, w) {
                    let [a, b, c] = [u, v, w].map(|i| row(&face, i as usize));
                    assert!(face_interval(&a, &b, &c).abs() >= 1e-3);
                    triangles += 1;
                }
            }
        }
    }
    assert!(triangles > plain.faces.len(), "some triangles are rejected");
    assert_eq!(
        decode(Some(2), None).faces,
        u32_rows::<3>(&g["faces_capped"])
    );
    // By probability: no triangle's log-probability within 1e-4 of log(1/16).
    let log_sigma = |x: f32| -(1.0 + (-(x as f64)).exp()).ln();
    let d = |u: u32, v: u32| edge_interval(&row(&edge, u as usize), &row(&edge, v as usize));
    for u in 0..n as u32 {
        for v in u + 1..n as u32 {
            for w in v + 1..n as u32 {
                let [a, b, c] = [u, v, w].map(|i| row(&face, i as usize));
                let lp = log_sigma(face_interval(&a, &b, &c))
                    + log_sigma(d(u, v))
                    + log_sigma(d(v, w))
                    + log_sigma(d(u, w));
                assert!((lp - (1.0f64 / 16.0).ln()).abs() >= 1e-4, "{u} {v} {w}");
            }
        }
    }
    let probable = decode(None, Some(1.0 / 16.0));
    assert_eq!(probable.edges, u32_rows::<2>(&g["edges_probable"]));
    assert_eq!(probable.faces, u32_rows::<3>(&g["faces_probable"]));
    assert!(
        probable.faces.len() > plain.faces.len(),
        "faces are recovered"
    );
}

/// Every value of a nested JSON array, depth first.
fn leaves(v: &Value) -> Vec<&Value> {
    match v.as_array() {
        Some(a) => a.iter().flat_map(leaves).collect(),
        None => vec![v],
    }
}

#[test]
fn predictor_features_match() {
    let g = load("predictor_features.json");
    let rel = g["tolerance"]["relative"].as_f64().unwrap();
    let abs = g["tolerance"]["absolute"].as_f64().unwrap();
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let (k, m) = (
            case["neighbours"].as_u64().unwrap() as usize,
            case["surface"].as_u64().unwrap() as usize,
        );
        let input = &case["input"];
        let f = predictor_features(
            &points(&input["positions"]),
            &points(&input["points"]),
            &points(&input["normals"]),
            k,
            m,
        )
        .unwrap();
        let want = &case["features"];
        let v = f.vertices;
        let ints = |key: &str| -> Vec<u64> {
            leaves(&want[key])
                .iter()
                .map(|x| x.as_u64().expect("integer"))
                .collect()
        };
        assert_eq!(
            f.neighbours.iter().map(|&j| j as u64).collect::<Vec<_>>(),
            ints("neighbours"),
            "{name}"
        );
        assert_eq!(
            f.colour.iter().map(|&c| c as u64).collect::<Vec<_>>(),
            ints("colour"),
            "{name}"
        );
        let mask: Vec<bool> = leaves(&want["neighbour_mask"])
            .iter()
            .map(|x| x.as_bool().expect("boolean"))
            .collect();
        assert_eq!(f.neighbour_mask, mask, "{name}");
        let floats = |key: &str, got: &[f32], len: usize| {
            let want: Vec<f64> = leaves(&want[key])
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect();
            assert_eq!((got.len(), want.len()), (len, len), "{name} {key}");
            for (i, (&a, &b)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (a as f64 - b).abs() <= abs + rel * b.abs(),
                    "{name} {key}[{i}]: {a} vs {b}"
                );
            }
        };
        floats("positions", &f.positions, v * 3);
        floats("scale", &f.scale, v);
        floats("pair", &f.pair, v * k * PAIR_FEATURES);
        floats("surface", &f.surface, v * m * SURFACE_FEATURES);
        floats("spacing", &[f.spacing], 1);
    }
    // The main case has what it is there for: neighbours at exactly equal
    // distances, among a row and at its end.
    let bowl = &cases[0];
    let x = points(&bowl["input"]["positions"]);
    let k = bowl["neighbours"].as_u64().unwrap() as usize;
    let nb = leaves(&bowl["features"]["neighbours"]);
    let d = |i: usize, c: usize| {
        let j = nb[i * k + c].as_u64().unwrap() as usize;
        (0..3)
            .map(|a| (x[j][a] as f64 - x[i][a] as f64).powi(2))
            .sum::<f64>()
    };
    let ties = (0..x.len())
        .flat_map(|i| (2..k).map(move |c| (i, c)))
        .filter(|&(i, c)| d(i, c) == d(i, c - 1))
        .count();
    assert!(ties > 100, "{ties} ties");
}

/// Every number of a nested JSON array as f32, depth first; `null` is NaN.
fn f32_leaves(v: &Value) -> Vec<f32> {
    leaves(v)
        .iter()
        .map(|x| x.as_f64().map_or(f32::NAN, |x| x as f32))
        .collect()
}

fn bytes(v: &Value) -> Vec<u8> {
    leaves(v)
        .iter()
        .map(|x| u8::try_from(x.as_u64().expect("integer")).expect("a byte"))
        .collect()
}

#[test]
fn selection_matches() {
    let g = load("selection.json");
    let values = f32_leaves(&g["values"]);
    assert_eq!(values.len() % 8, 0);
    let parents = values.len() / 8;
    // The file has what it is there for: NaN, exact zeros, rows without a
    // positive value, and equal values.
    assert!(values.iter().any(|v| v.is_nan()) && values.contains(&0.0));
    assert!(values
        .chunks(8)
        .any(|r| r.iter().all(|&v| v <= 0.0 || v.is_nan())));
    let threshold = Selection::Threshold.occupancy(&values, 0);
    assert_eq!(threshold, bytes(&g["threshold"]));
    let budgets = g["budget"].as_array().unwrap();
    assert_eq!(budgets.len(), 5);
    let mut kept = Vec::new();
    for b in budgets {
        let max_nodes = b["max_nodes"].as_u64().unwrap() as usize;
        let got = Selection::Budget.occupancy(&values, max_nodes);
        assert_eq!(got, bytes(&b["occupancy"]), "max_nodes {max_nodes}");
        kept.push(got.iter().map(|b| b.count_ones() as usize).sum::<usize>());
    }
    // Every parent keeps one child; the cap binds below the expected count.
    assert_eq!(kept[0], parents);
    assert!(kept.windows(2).all(|w| w[0] < w[1] || w[0] == parents));
    assert!(kept[3] < kept[4]);
}

#[test]
fn child_distances_match() {
    let g = load("child_distances.json");
    let rel = g["tolerance"]["relative"].as_f64().unwrap();
    let abs = g["tolerance"]["absolute"].as_f64().unwrap();
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    let mut zeros = 0;
    for case in cases {
        let level = case["level"].as_u64().unwrap() as u8;
        let parents: Vec<[u32; 3]> = u32_rows(&case["parents"]);
        let tree = KdTree::new(&points(&case["points"])).unwrap();
        let got = child_distances(&parents, level, &tree);
        let want = f32_leaves(&case["distances"]);
        assert_eq!(got.len(), want.len(), "level {level}");
        for (i, (&a, &b)) in got.iter().zip(&want).enumerate() {
            let (a, b) = (f64::from(a), f64::from(b));
            assert!(
                (a - b).abs() <= abs + rel * b.abs(),
                "level {level} [{i}]: {a} vs {b}"
            );
        }
        zeros += want.iter().filter(|&&d| d == 0.0).count();
    }
    assert!(zeros > 1, "children on a point");
}

#[test]
fn ensemble_matches() {
    let g = load("ensemble.json");
    let rel = g["tolerance"]["relative"].as_f64().unwrap();
    let abs = g["tolerance"]["absolute"].as_f64().unwrap();
    let width = g["width"].as_u64().unwrap() as usize;
    let samples: Vec<Vec<f32>> = g["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(f32_leaves)
        .collect();
    let refs: Vec<&[f32]> = samples.iter().map(Vec::as_slice).collect();
    let close = |got: &[f32], want: &Value| {
        let want = f32_leaves(want);
        assert_eq!(got.len(), want.len());
        for (&a, &b) in got.iter().zip(&want) {
            let (a, b) = (f64::from(a), f64::from(b));
            assert!((a - b).abs() <= abs + rel * b.abs(), "{a} vs {b}");
        }
    };
    close(&ensemble_embeddings(&refs, width).unwrap(), &g["pooled"]);
    close(
        &ensemble_embeddings(&refs[..1], width).unwrap(),
        &g["pooled_one"],
    );
}

#[test]
fn metrics_match() {
    let g = load("metrics.json");
    let rel = g["tolerance"]["relative"].as_f64().unwrap();
    let abs = g["tolerance"]["absolute"].as_f64().unwrap();
    let close = |a: f64, b: &Value, what: &str| {
        let b = b.as_f64().expect("number");
        assert!((a - b).abs() <= abs + rel * b.abs(), "{what}: {a} vs {b}");
    };
    for case in g["chamfer"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let c = chamfer_distance(&points(&case["a"]), &points(&case["b"])).unwrap();
        for (key, got) in [
            ("chamfer", c.chamfer),
            ("hausdorff", c.hausdorff),
            ("mean_ab", c.mean_ab),
            ("mean_ba", c.mean_ba),
            ("max_ab", c.max_ab),
            ("max_ba", c.max_ba),
        ] {
            close(got, &case[key], &format!("{name} {key}"));
        }
    }
    let cells = &g["cells"];
    let depth = cells["depth"].as_u64().unwrap() as u8;
    let centres = |key: &str| -> Vec<[f32; 3]> {
        u32_rows::<3>(&cells[key])
            .iter()
            .map(|&q| dequantize_point(q, depth))
            .collect()
    };
    let c = chamfer_distance(&centres("gen_cells"), &centres("true_cells")).unwrap();
    close(c.chamfer, &cells["chamfer"], "cells chamfer");
    close(c.hausdorff, &cells["hausdorff"], "cells hausdorff");

    let cases = g["topology"].as_array().unwrap();
    assert_eq!(cases.len(), 7);
    let topology = |v: &Value| Topology {
        edges: u32_rows(&v["edges"]),
        faces: u32_rows(&v["faces"]),
    };
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let (pred, truth) = (topology(&case["pred"]), topology(&case["truth"]));
        let s = compare_topology(&pred, &truth);
        let want = &case["scores"];
        for (key, got) in [
            ("edge_precision", s.edge.precision),
            ("edge_recall", s.edge.recall),
            ("edge_f1", s.edge.f1),
            ("face_precision", s.face.precision),
            ("face_recall", s.face.recall),
            ("face_f1", s.face.f1),
        ] {
            close(got, &want[key], &format!("{name} {key}"));
        }
        // The counts are those of these (canonical) lists.
        let n = |key: &str| case["counts"][key].as_u64().unwrap() as usize;
        let hits = |p: &[[u32; 2]], t: &[[u32; 2]]| p.iter().filter(|e| t.contains(e)).count();
        let face_hits = pred
            .faces
            .iter()
            .filter(|f| truth.faces.contains(f))
            .count();
        let edge_hits = hits(&pred.edges, &truth.edges);
        assert_eq!(
            [n("edge_tp"), n("edge_fp"), n("edge_fn")],
            [
                edge_hits,
                pred.edges.len() - edge_hits,
                truth.edges.len() - edge_hits
            ],
            "{name}"
        );
        assert_eq!(
            [n("face_tp"), n("face_fp"), n("face_fn")],
            [
                face_hits,
                pred.faces.len() - face_hits,
                truth.faces.len() - face_hits
            ],
            "{name}"
        );
    }
}

#[test]
fn symmetries_match() {
    let g = load("symmetries.json");
    let pts = points(&g["points"]);
    let images = g["images"].as_array().unwrap();
    assert_eq!(images.len(), YAW_SYMMETRIES);
    for (k, want) in images.iter().enumerate() {
        let got: Vec<[f32; 3]> = pts.iter().map(|&p| yaw_symmetry(k, p)).collect();
        assert_eq!(got, points(want), "symmetry {k}");
    }
}

#[test]
fn fps_matches() {
    let g = load("fps.json");
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let pts = points(&case["points"]);
        let count = case["count"].as_u64().unwrap() as usize;
        let start = case["start"].as_u64().unwrap() as usize;
        let want: Vec<u32> = leaves(&case["indices"])
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect();
        assert_eq!(want.len(), count.min(pts.len()), "{name}");
        assert_eq!(
            farthest_point_sampling(&pts, count, start).unwrap(),
            want,
            "{name}"
        );
    }
}
