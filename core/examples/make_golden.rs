//! Writes the golden vectors in `tests/golden/` that Rust, Python and JS
//! tests all read: `cargo run -p nexus-core --example make_golden`.
//!
//! Inputs come from a fixed seed and are stored in the files, so no other
//! language has to reproduce this RNG; the outputs are what this crate
//! computes. Integers must match exactly; floats within the tolerance that
//! each file states.

use std::path::PathBuf;

use nexus_core::{
    mesh::{dequantize_point, normalize_positions, quantize_mesh, quantize_point, Mesh},
    morton::morton_encode,
    octree::encode_octree,
    symmetry::{yaw_symmetry, YAW_SYMMETRIES},
    topology::{
        decode_topology,
        features::{predictor_features, PAIR_FEATURES, SURFACE_FEATURES},
        DecodeOptions,
    },
    Rng,
};
use serde_json::{json, Value};

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/golden")
}

fn write(name: &str, value: &Value) {
    write_text(
        name,
        serde_json::to_string_pretty(value).expect("serializable"),
    );
}

fn write_text(name: &str, text: String) {
    let path = golden_dir().join(name);
    let text = text + "\n";
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
    println!("wrote {}", path.display());
}

fn random_points(rng: &mut Rng, n: usize, scale: f32) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| [0; 3].map(|_| (rng.next_f32() * 2.0 - 1.0) * scale))
        .collect()
}

fn quantization(rng: &mut Rng) -> Value {
    // Cell boundaries, the box corners, out-of-range values and random points.
    let mut points: Vec<[f32; 3]> = vec![
        [-1.0, 1.0, 0.0],
        [-1.5, 1.5, 0.999_999],
        [-0.998_046_9, -0.998_046_8, 0.001_953_125],
        [1.0 / 512.0 - 1.0, 2.0 / 512.0 - 1.0, 0.5],
    ];
    points.extend(random_points(rng, 60, 1.05));
    let cases: Vec<Value> = [1u8, 4, 9, 16]
        .iter()
        .map(|&depth| {
            let cells: Vec<[u32; 3]> = points.iter().map(|&p| quantize_point(p, depth)).collect();
            let centres: Vec<[f32; 3]> =
                cells.iter().map(|&q| dequantize_point(q, depth)).collect();
            json!({"depth": depth, "cells": cells, "centres": centres})
        })
        .collect();
    json!({
        "about": "q = clamp(floor((x + 1) / 2 * 2^D), 0, 2^D - 1), computed in float64 from the float32 input; centre = ((q + 0.5) / 2^D) * 2 - 1",
        "tolerance": {"cells": "exact", "centres": 0.0},
        "points": points,
        "cases": cases,
    })
}

fn normalization(rng: &mut Rng) -> Value {
    let raw: Vec<[f32; 3]> = random_points(rng, 40, 1.0)
        .into_iter()
        .map(|p| [p[0] * 30.0 + 7.0, p[1] * 3.0 - 2.0, p[2] * 12.0 + 100.0])
        .collect();
    let mut normalized = raw.clone();
    let n = normalize_positions(&mut normalized).expect("finite points");
    json!({
        "about": "centre on the bounding-box centre, scale uniformly so the longest side spans [-1, 1]",
        "tolerance": 1e-6,
        "points": raw,
        "centre": n.centre,
        "scale": n.scale,
        "normalized": normalized,
    })
}

fn octree(rng: &mut Rng) -> Value {
    let depth = 6u8;
    let mut points = random_points(rng, 80, 0.9);
    // A repeated cell and a face that quantization makes degenerate.
    points.push(points[0]);
    let faces: Vec<[u32; 3]> = vec![[0, 1, 2], [3, 4, 5], [0, 80, 6], [2, 1, 0], [7, 8, 9]];
    let quantized = quantize_mesh(
        &Mesh {
            positions: points.clone(),
            faces: faces.clone(),
        },
        depth,
    )
    .expect("valid mesh");
    let octree = encode_octree(&quantized.cells, depth).expect("cells in range");
    let codes: Vec<u64> = quantized.cells.iter().map(|&q| morton_encode(q)).collect();
    json!({
        "about": "quantize (normalized input) -> unique cells in Morton order (x the most significant bit) -> occupancy bytes per level, child k = 4*bx + 2*by + bz; levels[d] for d = 0..D-1",
        "tolerance": "exact",
        "depth": depth,
        "points": points,
        "faces": faces,
        "cells": quantized.cells,
        "morton": codes,
        "vertex_map": quantized.vertex_map,
        "quantized_faces": quantized.faces,
        "levels": octree.levels,
        "container_hex": octree.to_bytes().iter().map(|b| format!("{b:02x}")).collect::<String>(),
    })
}

/// The intervals in float64, straight from the formulas (independent of the
/// crate's f32 tiled code, which the tests compare against these).
fn edge_interval64(zu: &[f32], zv: &[f32]) -> f64 {
    let h = zu.len() / 2;
    let d: Vec<f64> = zu
        .iter()
        .zip(zv)
        .map(|(a, b)| *a as f64 - *b as f64)
        .collect();
    d[..h].iter().map(|x| x * x).sum::<f64>() - d[h..].iter().map(|x| x * x).sum::<f64>()
}

fn face_interval64(zu: &[f32], zv: &[f32], zw: &[f32]) -> f64 {
    let h = zu.len() / 2;
    let a: Vec<f64> = zu
        .iter()
        .zip(zw)
        .map(|(x, w)| *x as f64 - *w as f64)
        .collect();
    let b: Vec<f64> = zv
        .iter()
        .zip(zw)
        .map(|(x, w)| *x as f64 - *w as f64)
        .collect();
    let gram = |r: core::ops::Range<usize>| {
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
        let (a, b) = (&a[r.clone()], &b[r]);
        dot(a, a) * dot(b, b) - dot(a, b).powi(2)
    };
    gram(0..h) - gram(h..zu.len())
}

fn intervals(rng: &mut Rng) -> Value {
    let width = 8;
    let n = 12;
    let z: Vec<Vec<f32>> = (0..n)
        .map(|_| (0..width).map(|_| rng.next_normal()).collect())
        .collect();
    let mut edges = Vec::new();
    for u in 0..n {
        for v in u + 1..n {
            edges.push(json!([u, v, edge_interval64(&z[u], &z[v])]));
        }
    }
    let mut faces = Vec::new();
    for u in 0..n {
        for v in u + 1..n {
            for w in v + 1..n {
                faces.push(json!([u, v, w, face_interval64(&z[u], &z[v], &z[w])]));
            }
        }
    }
    json!({
        "about": "z = [s, t] with s = z[:w/2], t = z[w/2:]; edge d(u,v) = |s_u-s_v|^2 - |t_u-t_v|^2; face with a = z_u - z_w, b = z_v - z_w: (|a_s|^2 |b_s|^2 - (a_s.b_s)^2) - (|a_t|^2 |b_t|^2 - (a_t.b_t)^2)",
        "tolerance": {"relative": 1e-4, "absolute": 1e-4, "note": "values are float64 from the formulas; float32 implementations must agree within absolute + relative * |value|"},
        "width": width,
        "embeddings": z,
        "edges": edges,
        "faces": faces,
    })
}

/// Core's decoding of random edge and face embeddings: at threshold 0, with
/// at most two faces per edge (the greedy pass by likelihood), and by a
/// minimum face probability of 1/16.
fn decoding(rng: &mut Rng) -> Value {
    let (n, width) = (24, 8);
    let mut embeddings = || -> Vec<f32> { (0..n * width).map(|_| rng.next_normal()).collect() };
    let (edge, face) = (embeddings(), embeddings());
    let decode = |faces_per_edge, min_face_probability| {
        let opts = DecodeOptions {
            faces_per_edge,
            min_face_probability,
            ..DecodeOptions::default()
        };
        decode_topology(&edge, width, &face, width, &opts).expect("valid embeddings")
    };
    let (plain, capped) = (decode(None, None), decode(Some(2), None));
    let probable = decode(None, Some(1.0 / 16.0));
    let rows = |v: &[f32]| v.chunks(width).map(|r| r.to_vec()).collect::<Vec<_>>();
    json!({
        "about": "decode_topology: edges with a positive 1st order interval, faces = their triangles with a positive 2nd order interval (threshold 0); faces_capped: then at most 2 faces per edge, greedily in descending log sigma(face) + sum of log sigma(edge) over its edges; edges_probable / faces_probable: min_face_probability 1/16, faces = triangles of the pairs with sigma(d) > 1/16 whose sigma(face) * prod sigma(edge) > 1/16, edges = the positive ones plus those of these faces",
        "tolerance": {"note": "exact sets; every interval here is at least 1e-3 away from 0 and the greedy scores of the faces are at least 1e-4 apart (the tests check both)"},
        "width": width,
        "edge_embeddings": rows(&edge),
        "face_embeddings": rows(&face),
        "edges": plain.edges,
        "faces": plain.faces,
        "faces_capped": capped.faces,
        "edges_probable": probable.edges,
        "faces_probable": probable.faces,
    })
}

/// The images of quantized cell centres under each yaw symmetry.
fn symmetries(rng: &mut Rng) -> Value {
    let depth = 9u8;
    let cells = 1u32 << depth;
    let points: Vec<[f32; 3]> = (0..6)
        .map(|_| {
            dequantize_point(
                [0; 3].map(|_| (rng.next_u64() % cells as u64) as u32),
                depth,
            )
        })
        .collect();
    let images: Vec<Vec<[f32; 3]>> = (0..YAW_SYMMETRIES)
        .map(|k| points.iter().map(|&p| yaw_symmetry(k, p)).collect())
        .collect();
    json!({
        "about": "symmetry k of 0..8 about the up axis y: swap x and z when k / 4 == 1, then negate x when k & 2 and z when k & 1; images[k][i] is points[i] under symmetry k (cell centres at depth 9)",
        "tolerance": {"note": "exact (sign flips and swaps of float32)"},
        "points": points,
        "images": images,
    })
}

/// JSON like `to_string_pretty`, but an array of numbers or booleans on
/// one line (the feature file has thousands of short rows), and a float that
/// is a float32 written as the shortest decimal that reads back as that
/// float32 (JSON holds the float32 arrays as float64 values).
fn rows_json(v: &Value, indent: usize) -> String {
    let pad = |n: usize| "  ".repeat(n);
    let scalar = |v: &Value| !v.is_array() && !v.is_object();
    let number = |v: &Value| match v.as_f64() {
        Some(x) if v.is_f64() && f64::from(x as f32) == x => format!("{:?}", x as f32),
        _ => v.to_string(),
    };
    match v {
        Value::Array(a) if a.iter().all(scalar) => {
            let items: Vec<String> = a.iter().map(number).collect();
            format!("[{}]", items.join(", "))
        }
        Value::Array(a) => {
            let items: Vec<String> = a
                .iter()
                .map(|x| format!("{}{}", pad(indent + 1), rows_json(x, indent + 1)))
                .collect();
            format!("[\n{}\n{}]", items.join(",\n"), pad(indent))
        }
        Value::Object(o) => {
            let items: Vec<String> = o
                .iter()
                .map(|(k, x)| {
                    let key = Value::String(k.clone());
                    format!("{}{key}: {}", pad(indent + 1), rows_json(x, indent + 1))
                })
                .collect();
            format!("{{\n{}\n{}}}", items.join(",\n"), pad(indent))
        }
        _ => number(v),
    }
}

/// One case of the predictor's features: the inputs and every output array,
/// nested by vertex (and neighbour or sample).
fn feature_case(
    name: &str,
    positions: &[[f32; 3]],
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    k: usize,
    m: usize,
) -> Value {
    let f = predictor_features(positions, points, normals, k, m).expect("valid features input");
    let nest = |x: &[f32], inner: usize, per: usize| -> Vec<Vec<Vec<f32>>> {
        x.chunks(inner * per)
            .map(|v| v.chunks(inner).map(<[f32]>::to_vec).collect())
            .collect()
    };
    json!({
        "name": name,
        "neighbours": k,
        "surface": m,
        "input": {"positions": positions, "points": points, "normals": normals},
        "features": {
            "positions": f.positions.chunks(3).collect::<Vec<_>>(),
            "neighbours": f.neighbours.chunks(k).collect::<Vec<_>>(),
            "neighbour_mask": f.neighbour_mask.chunks(k).collect::<Vec<_>>(),
            "scale": f.scale,
            "pair": nest(&f.pair, PAIR_FEATURES, k),
            "surface": nest(&f.surface, SURFACE_FEATURES, m),
            "colour": f.colour,
            "spacing": f.spacing,
        },
    })
}

/// The topology predictor's features (`topology::features`, the mirror of
/// `training/nexus_training/predictor/features.py`). The main case: 60 cell
/// centres at depth 9 on a curved bowl (so neighbours at exactly equal
/// distances abound, in a scrambled vertex order), and 400 samples of the
/// bowl with unit normals. Then a mesh of fewer vertices than K and fewer
/// samples than M, a lone vertex, and two points whose float64 distances
/// from a third are equal though their squared distances are not (K = 2,
/// M = 1).
fn predictor(rng: &mut Rng) -> Value {
    let depth = 9u8;
    let h = 2.0 / 512.0; // a cell
    let (xc, yc, zc) = (1.0 / 512.0, -101.0 / 512.0, 0.25);
    let bowl = |x: f64, y: f64| zc + 30.0 * ((x - xc).powi(2) + (y - yc).powi(2));
    let normal = |x: f64, y: f64| {
        let n = [-60.0 * (x - xc), -60.0 * (y - yc), 1.0];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        n.map(|c| (c / l) as f32)
    };
    let mut cells: Vec<[f32; 3]> = Vec::new();
    for i in 0..8 {
        for j in 0..8 {
            let c = dequantize_point([252 + i, 206 + j, 0], depth);
            let (x, y) = (c[0] as f64, c[1] as f64);
            let q = quantize_point([c[0], c[1], bowl(x, y) as f32], depth);
            cells.push(dequantize_point(q, depth));
        }
    }
    for _ in 0..4 {
        cells.swap_remove(rng.below(cells.len() as u64) as usize);
    }
    for i in (1..cells.len()).rev() {
        cells.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let lo = dequantize_point([252, 206, 0], depth).map(|c| c as f64 - h);
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for _ in 0..400 {
        let x = lo[0] + rng.next_f64() * 9.0 * h;
        let y = lo[1] + rng.next_f64() * 9.0 * h;
        points.push([x as f32, y as f32, bowl(x, y) as f32]);
        normals.push(normal(x, y));
    }
    let tiny: Vec<[f32; 3]> = [[0u32, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1], [3, 0, 1]]
        .iter()
        .map(|&q| dequantize_point(q.map(|c| c + 300), depth))
        .collect();
    let tiny_points: Vec<[f32; 3]> = random_points(rng, 7, 0.01)
        .iter()
        .map(|p| core::array::from_fn(|a| p[a] + tiny[0][a]))
        .collect();
    let tiny_normals: Vec<[f32; 3]> = (0..7).map(|i| normal(i as f64 * 0.004, 0.01)).collect();
    // Squared distances from the origin one rounding apart (pb's the larger)
    // that share their float64 root: by distance, ties by index, pb comes
    // first, as vertex (1) and as sample (0).
    let (pb, pa) = (
        [0.037_115_794f32, 0.023_888_31, 0.999_025_4],
        [0.340_914_13f32, 0.279_199_5, 0.897_677_66],
    );
    let root_tie = [[0.0f32; 3], pb, pa];
    let root_tie_normals = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0]];
    json!({
        "about": "topology::features::predictor_features = features.py mesh_features: per vertex its K neighbours (itself first, then nearest by float64 distance, ties by index; fewer than K vertices repeat itself, masked), scale (mean distance to 4 nearest others, >= 1e-3), pair features (V,K,9), surface features (V,M,6) in the vertex's frame, greedy colours, spacing = lower median of scale; features.positions = input positions / spacing (what the model reads)",
        "tolerance": {"relative": 1e-5, "absolute": 1e-5, "note": "neighbours, neighbour_mask and colour exact; floats within absolute + relative * |value|"},
        "cases": [
            feature_case("bowl", &cells, &points, &normals, 16, 16),
            feature_case("fewer than K and M", &tiny, &tiny_points, &tiny_normals, 16, 16),
            feature_case("lone vertex", &tiny[..1], &tiny_points[..2], &tiny_normals[..2], 16, 16),
            feature_case("distances one root", &root_tie, &root_tie[1..], &root_tie_normals, 2, 1),
        ],
    })
}

fn main() {
    std::fs::create_dir_all(golden_dir()).expect("creating tests/golden");
    let mut rng = Rng::new(20_261_214);
    write("quantization.json", &quantization(&mut rng));
    write("normalization.json", &normalization(&mut rng));
    write("octree.json", &octree(&mut rng));
    write("intervals.json", &intervals(&mut rng));
    write("decoding.json", &decoding(&mut rng));
    write("symmetries.json", &symmetries(&mut rng));
    write_text(
        "predictor_features.json",
        rows_json(&predictor(&mut rng), 0),
    );
}
