//! Embeddings and brute-force references shared by the decoders' tests.

use alloc::vec::Vec;

use crate::interval::{edge_interval, face_interval};
use crate::rng::Rng;

/// Brute-force edges by the direct formula.
pub(super) fn brute_edges(z: &[f32], w: usize) -> Vec<[u32; 2]> {
    let v = z.len() / w;
    let mut out = Vec::new();
    for i in 0..v {
        for j in i + 1..v {
            if edge_interval(&z[i * w..(i + 1) * w], &z[j * w..(j + 1) * w]) > 0.0 {
                out.push([i as u32, j as u32]);
            }
        }
    }
    out
}

/// The direct formula in f64.
pub(super) fn edge64(z: &[f32], w: usize, i: usize, j: usize) -> f64 {
    let h = w / 2;
    (0..w)
        .map(|k| {
            let d = z[i * w + k] as f64 - z[j * w + k] as f64;
            if k < h {
                d * d
            } else {
                -d * d
            }
        })
        .sum()
}

/// `edges` (sorted) holds exactly the pairs `i < j < v` of positive
/// `d(i, j)`, wherever `d` is clear of 0.
pub(super) fn assert_edges_follow_the_sign(
    edges: &[[u32; 2]],
    v: usize,
    d: impl Fn(usize, usize) -> f64,
) {
    for i in 0..v {
        for j in i + 1..v {
            let d = d(i, j);
            if d.abs() > 1e-3 {
                let found = edges.binary_search(&[i as u32, j as u32]).is_ok();
                assert_eq!(found, d > 0.0, "pair {i} {j}: {d}");
            }
        }
    }
}

/// Brute-force O(V^3) faces: triangles of the edge set with a positive
/// interval.
pub(super) fn brute_faces(z: &[f32], w: usize, edges: &[[u32; 2]]) -> Vec<[u32; 3]> {
    let v = z.len() / w;
    let has = |i: usize, j: usize| edges.contains(&[i as u32, j as u32]);
    let zz = |i: usize| &z[i * w..(i + 1) * w];
    let mut out = Vec::new();
    for i in 0..v {
        for j in i + 1..v {
            for k in j + 1..v {
                if has(i, j) && has(j, k) && has(i, k) && face_interval(zz(i), zz(j), zz(k)) > 0.0 {
                    out.push([i as u32, j as u32, k as u32]);
                }
            }
        }
    }
    out
}

/// Random embeddings with the temporal half scaled by `t_scale`.
pub(super) fn random_embeddings(
    rng: &mut Rng,
    v: usize,
    w: usize,
    t_scale: f32,
    offset: f32,
) -> Vec<f32> {
    let mut z = alloc::vec![0.0f32; v * w];
    rng.fill_normal(&mut z);
    for (p, x) in z.iter_mut().enumerate() {
        if p % w >= w / 2 {
            *x *= t_scale;
        }
        *x += offset;
    }
    z
}

/// Face embeddings with only a spatial part in general position: every
/// triangle gets a positive interval.
pub(super) fn all_faces_embedding(rng: &mut Rng, v: usize) -> (Vec<f32>, usize) {
    let w = 8;
    let mut z = alloc::vec![0.0f32; v * w];
    for (p, x) in z.iter_mut().enumerate() {
        if p % w < w / 2 {
            *x = rng.next_normal();
        }
    }
    (z, w)
}
