//! Writes the golden vectors in `tests/golden/` that Rust, Python and JS
//! tests all read: `cargo run -p nexus-core --example make_golden`.
//!
//! Inputs come from a fixed seed and are stored in the files, so no other
//! language has to reproduce this RNG; the outputs are what this crate
//! computes. Integers must match exactly; floats within the tolerance that
//! each file states.

use std::{collections::BTreeSet, path::PathBuf};

use nexus_core::{
    mesh::{dequantize_point, normalize_positions, quantize_mesh, quantize_point, Mesh},
    metrics::{chamfer_distance, compare_topology, mesh_topology, Scores, Topology},
    morton::morton_encode,
    occupancy::{child_distances, Selection},
    octree::encode_octree,
    sample::farthest_point_sampling,
    spatial::KdTree,
    symmetry::{yaw_symmetry, YAW_SYMMETRIES},
    topology::{
        decode_topology, ensemble_embeddings,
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

/// Analog child bits of the vertex denoiser read back to occupancy bytes by
/// each [`Selection`]: rows of quarter values (so that equal values, and
/// values at exactly 0, abound within rows and across them), rows of
/// continuous values, and the corner rows: all equal, none positive, NaN
/// (written as `null`) beside values, and all NaN.
fn selection(rng: &mut Rng) -> Value {
    let mut rows: Vec<[f32; 8]> = (0..24)
        .map(|_| [0; 8].map(|_| (rng.below(13) as f32 - 6.0) / 4.0))
        .collect();
    rows.extend((0..8).map(|_| [0; 8].map(|_| (rng.next_f32() * 2.0 - 1.0) * 1.5)));
    let mut nan = [-1.0f32; 8];
    (nan[1], nan[4], nan[6]) = (f32::NAN, 0.25, -3.0);
    let mut negative_nan = [-2.0f32; 8];
    (negative_nan[0], negative_nan[5]) = (f32::NAN, -0.5);
    rows.extend([
        [0.0; 8],
        [-1.0; 8],
        [-0.4; 8],
        [-0.5, -0.25, -0.25, -1.0, -0.75, -0.25, -1.5, -2.0],
        nan,
        negative_nan,
        [f32::NAN; 8],
    ]);
    for i in (1..rows.len()).rev() {
        rows.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let values: Vec<f32> = rows.iter().flatten().copied().collect();
    let parents = rows.len();
    let budget: Vec<Value> = [0, parents, parents + 9, parents + 40, 1_000_000_000]
        .iter()
        .map(|&max_nodes| {
            json!({
                "max_nodes": max_nodes,
                "occupancy": Selection::Budget.occupancy(&values, max_nodes),
            })
        })
        .collect();
    json!({
        "about": "occupancy::Selection on analog child bits [N, 8] (row n, bit k = child k): threshold: bit k set where v > 0, a row with none keeping its largest (the first on ties, NaN smallest); budget: p = clamp((v + 1) / 2, 0, 1), K = min(floor(sum p + 0.5), max_nodes) over the non-NaN values, every row keeps its largest, then the K - N largest others in descending value (the lower flat index n * 8 + k on ties, NaN never); null in values is NaN",
        "tolerance": {"note": "exact (occupancy bytes)"},
        "values": rows,
        "threshold": Selection::Threshold.occupancy(&values, 0),
        "budget": budget,
    })
}

/// The vertex denoiser's `near` input, [`child_distances`]: the root's
/// children against one point, random level-4 nodes against random points
/// (at level 5), and level-9 nodes near points that include their own
/// child centres (distances of exactly 0).
fn child_distance_cases(rng: &mut Rng) -> Value {
    let case = |level: u8, parents: Vec<[u32; 3]>, points: Vec<[f32; 3]>| {
        let tree = KdTree::new(&points).expect("finite points");
        let d = child_distances(&parents, level, &tree);
        json!({
            "level": level,
            "parents": parents,
            "points": points,
            "distances": d.chunks(8).collect::<Vec<_>>(),
        })
    };
    let unique = |cells: Vec<[u32; 3]>| -> Vec<[u32; 3]> {
        cells
            .into_iter()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    };
    let coarse = unique(
        (0..40)
            .map(|_| [0; 3].map(|_| rng.below(16) as u32))
            .collect(),
    );
    let coarse_points = random_points(rng, 300, 1.0);
    let fine = unique(
        (0..30)
            .map(|_| [0; 3].map(|_| 120 + rng.below(16) as u32))
            .collect(),
    );
    let mut fine_points = random_points(rng, 50, 0.05);
    fine_points.extend(
        fine.iter()
            .step_by(5)
            .map(|q| dequantize_point(q.map(|c| 2 * c + 1), 9)),
    );
    json!({
        "about": "occupancy::child_distances (Python geometry.child_distances): for node n of level L - 1 (parents, integer coordinates) and child bit k = 4 bx + 2 by + bz, the Euclidean distance from the child's centre at level L, ((2 q + b + 0.5) / 2^L) * 2 - 1, to the nearest of points, divided by the child's side 2 / 2^L; squared distance in float64 from the float32 centre and points, the scaled root rounded to float32 once",
        "tolerance": {"relative": 1e-6, "absolute": 1e-5, "note": "absolute + relative * |value|, in child sides (a float64 |c|^2 + |p|^2 - 2 c.p loses about 1e-8 of a distance near 0, times 2^L / 2)"},
        "cases": [
            case(1, vec![[0, 0, 0]], vec![[0.5, 0.5, 0.5]]),
            case(5, coarse, coarse_points),
            case(9, fine, fine_points),
        ],
    })
}

/// Pooling of several samples' topology embeddings ([`ensemble_embeddings`]).
fn ensemble(rng: &mut Rng) -> Value {
    let (v, width, k) = (10, 8, 3);
    let samples: Vec<Vec<f32>> = (0..k)
        .map(|_| (0..v * width).map(|_| rng.next_normal()).collect())
        .collect();
    let refs: Vec<&[f32]> = samples.iter().map(Vec::as_slice).collect();
    let pooled = ensemble_embeddings(&refs, width).expect("valid samples");
    let one = ensemble_embeddings(&refs[..1], width).expect("valid sample");
    let rows = |z: &[f32], w: usize| z.chunks(w).map(<[f32]>::to_vec).collect::<Vec<_>>();
    json!({
        "about": "topology::ensemble_embeddings: K samples [V, w] with [s, t] halves -> [V, K w], per vertex [s_1 .. s_K, t_1 .. t_K] / sqrt(K) (one sample: itself); its edge interval is the mean of the samples' edge intervals",
        "tolerance": {"relative": 1e-6, "absolute": 1e-6, "note": "absolute + relative * |value| (core multiplies by the float32 1 / sqrt(K), torch divides by sqrt(K))"},
        "width": width,
        "samples": samples.iter().map(|z| rows(z, width)).collect::<Vec<_>>(),
        "pooled": rows(&pooled, k * width),
        "pooled_one": rows(&one, width),
    })
}

/// One case of the topology scores: `pred` and `truth` (canonical lists),
/// the counts of their canonical sets and core's [`compare_topology`].
fn scores_case(name: &str, pred: &Topology, truth: &Topology) -> Value {
    fn counts<T: Ord + Copy>(pred: &[T], truth: &[T]) -> [usize; 3] {
        let (p, t): (BTreeSet<T>, BTreeSet<T>) = (
            pred.iter().copied().collect(),
            truth.iter().copied().collect(),
        );
        let tp = p.intersection(&t).count();
        [tp, p.len() - tp, t.len() - tp]
    }
    let [etp, efp, efn] = counts(&pred.edges, &truth.edges);
    let [ftp, ffp, ffn] = counts(&pred.faces, &truth.faces);
    let s = compare_topology(pred, truth);
    let three = |x: Scores| [x.precision, x.recall, x.f1];
    let [ep, er, ef] = three(s.edge);
    let [fp, fr, ff] = three(s.face);
    json!({
        "name": name,
        "pred": {"edges": pred.edges, "faces": pred.faces},
        "truth": {"edges": truth.edges, "faces": truth.faces},
        "counts": {"edge_tp": etp, "edge_fp": efp, "edge_fn": efn, "face_tp": ftp, "face_fp": ffp, "face_fn": ffn},
        "scores": {
            "edge_precision": ep, "edge_recall": er, "edge_f1": ef,
            "face_precision": fp, "face_recall": fr, "face_f1": ff,
        },
    })
}

/// The scores of `metrics`: Chamfer and Hausdorff distance of point sets and
/// of cell centres, and the topology scores with every empty-set case.
fn metrics(rng: &mut Rng) -> Value {
    let chamfer_case = |name: &str, a: &[[f32; 3]], b: &[[f32; 3]]| {
        let c = chamfer_distance(a, b).expect("non-empty finite sets");
        json!({
            "name": name,
            "a": a,
            "b": b,
            "chamfer": c.chamfer,
            "hausdorff": c.hausdorff,
            "mean_ab": c.mean_ab,
            "mean_ba": c.mean_ba,
            "max_ab": c.max_ab,
            "max_ba": c.max_ba,
        })
    };
    let a = random_points(rng, 50, 1.0);
    let b: Vec<[f32; 3]> = random_points(rng, 70, 0.6)
        .into_iter()
        .map(|p| [p[0] + 0.2, p[1], p[2] * 2.0])
        .collect();
    let mut superset = random_points(rng, 30, 0.5);
    superset.extend_from_slice(&a[..20]);
    let depth = 9u8;
    let true_cells: Vec<[u32; 3]> = (0..40)
        .map(|_| [0; 3].map(|_| 200 + rng.below(40) as u32))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut gen_cells: Vec<[u32; 3]> = true_cells
        .iter()
        .step_by(2)
        .map(|q| q.map(|c| c + rng.below(3) as u32 - 1))
        .collect();
    gen_cells.extend((0..5).map(|_| [0; 3].map(|_| 180 + rng.below(80) as u32)));
    let centres = |cells: &[[u32; 3]]| -> Vec<[f32; 3]> {
        cells.iter().map(|&q| dequantize_point(q, depth)).collect()
    };
    let c = chamfer_distance(&centres(&gen_cells), &centres(&true_cells)).expect("cells");

    // A truth of 16 vertices: a strip of triangles, then a fan.
    let truth_faces: Vec<[u32; 3]> = (0..10u32)
        .map(|i| [i, i + 1, i + 2])
        .chain((12..15u32).map(|i| [11, i, i + 1]))
        .collect();
    let truth = mesh_topology(&truth_faces);
    let keep = |len: usize, rng: &mut Rng| -> Vec<usize> {
        (0..len).filter(|_| rng.below(3) != 0).collect()
    };
    let mut pred = Topology {
        edges: keep(truth.edges.len(), rng)
            .into_iter()
            .map(|i| truth.edges[i])
            .collect(),
        faces: keep(truth.faces.len(), rng)
            .into_iter()
            .map(|i| truth.faces[i])
            .collect(),
    };
    pred.edges.extend([[0, 3], [5, 9], [12, 14]]);
    pred.faces.extend([[0, 1, 3], [11, 12, 14]]);
    pred.edges.sort_unstable();
    pred.faces.sort_unstable();
    let far = Topology {
        edges: vec![[0, 5], [3, 9]],
        faces: vec![[0, 5, 9]],
    };
    let empty = Topology::default();
    let edges_only = Topology {
        edges: truth.edges.clone(),
        faces: Vec::new(),
    };
    json!({
        "about": "metrics::chamfer_distance: Euclidean (not squared), chamfer = (mean_ab + mean_ba) / 2 with mean_ab the mean over a of the distance to the nearest b, hausdorff = max(max_ab, max_ba), in float64 from float32 points; cells: the same of the cell centres at depth (gen_cells against true_cells, Python vertex_metrics' vertex_cd); topology: compare_topology of canonical edge and face sets, counts tp = |pred & truth|, fp = |pred| - tp, fn = |truth| - tp, precision = tp / |pred|, recall = tp / |truth|, f1 = 2 p r / (p + r); two empty sets score 1, otherwise an empty denominator gives 0 (precision of an empty prediction, recall of an empty truth) and p + r = 0 gives f1 = 0",
        "tolerance": {"relative": 1e-9, "absolute": 1e-9, "note": "distances absolute + relative * |value| (float64, summed in another order); topology counts exact; scores, float64 divisions, within the same (a JSON reader need not round the last bit as Rust wrote it)"},
        "chamfer": [
            chamfer_case("random sets", &a, &b),
            chamfer_case("a subset", &a[..20], &superset),
            chamfer_case("lone points", &a[..1], &b[..1]),
        ],
        "cells": {
            "depth": depth,
            "gen_cells": gen_cells,
            "true_cells": true_cells,
            "chamfer": c.chamfer,
            "hausdorff": c.hausdorff,
        },
        "topology": [
            scores_case("some hits", &pred, &truth),
            scores_case("no hits", &far, &truth),
            scores_case("edges without faces", &edges_only, &truth),
            scores_case("no faces on either side", &edges_only, &edges_only),
            scores_case("empty prediction", &empty, &truth),
            scores_case("empty truth", &pred, &empty),
            scores_case("both empty", &empty, &empty),
        ],
    })
}

/// Farthest point sampling ([`farthest_point_sampling`]): random points,
/// a grid (equal distances everywhere, so the ties decide), and a grid with
/// repeated points (duplicates come last); `count` above the points clamps.
fn fps(rng: &mut Rng) -> Value {
    let case = |name: &str, points: &[[f32; 3]], count: usize, start: usize| {
        json!({
            "name": name,
            "points": points,
            "count": count,
            "start": start,
            "indices": farthest_point_sampling(points, count, start).expect("valid input"),
        })
    };
    let random = random_points(rng, 60, 1.0);
    let grid: Vec<[f32; 3]> = (0..32)
        .map(|i| {
            [
                (i % 4) as f32 * 0.25,
                (i / 4 % 4) as f32 * 0.25,
                (i / 16) as f32 * 0.25,
            ]
        })
        .collect();
    let mut repeated = grid[..12].to_vec();
    repeated.extend((0..6).map(|_| grid[rng.below(12) as usize]));
    json!({
        "about": "sample::farthest_point_sampling: indices, the first start, each next the point of the largest squared distance (float64 from the float32 coordinates) to the chosen ones, ties to the lowest index, a chosen point never again (exact duplicates last); count clamps to the points",
        "tolerance": {"note": "exact (indices)"},
        "cases": [
            case("random", &random, 12, 0),
            case("grid ties", &grid, 32, 5),
            case("repeated points", &repeated, 40, 3),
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
    write_text("selection.json", rows_json(&selection(&mut rng), 0));
    write_text(
        "child_distances.json",
        rows_json(&child_distance_cases(&mut rng), 0),
    );
    write_text("ensemble.json", rows_json(&ensemble(&mut rng), 0));
    write_text("metrics.json", rows_json(&metrics(&mut rng), 0));
    write_text("fps.json", rows_json(&fps(&mut rng), 0));
}
