//! Edge flips of a decoded surface: where two faces share an edge and the
//! other diagonal of their quad lies closer to the input points or folds
//! less, that diagonal replaces it. The decoding picks faces one at a time,
//! so a quad that two diagonals tile about equally well (58% of artist faces
//! have a coplanar neighbour) often gets the folded one. Where both tilings
//! are flat, the Delaunay diagonal (the artists' choice) is preferred.
//!
//! A flip keeps the vertex set, the face count and the boundary, and keeps
//! the surface edge-manifold: it is made only on an edge of exactly two
//! faces, and only where the new diagonal is not an edge already. The faces
//! need not be oriented; the new pair is wound as the first face of the old
//! one.

use alloc::vec::Vec;
use hashbrown::HashMap;

use core::f64::consts::PI;

use super::{cross, dot, edge_key, norm, scale, sub, P3};
use crate::math::{atan2_64, cos64};

/// The weight of the fold `1 - n1 . n2` of a face pair against the evidence
/// cost of its two faces (`-log_likelihood`, in squared distances of one
/// evidence scale). On 32 val meshes, flipping the surface decoding's faces
/// at 1: CD 0.0121 -> 0.0118, HD 0.0943 -> 0.0924, NC 0.237 -> 0.234; at 4 it
/// gains less.
pub const FLIP_BEND: f64 = 1.0;

/// Most passes over the edges (each pass flips every edge that gains, on
/// faces no other flip of the pass touched).
const MAX_PASSES: usize = 8;

/// A flip is made only when it lowers the cost by more than this.
const MIN_GAIN: f64 = 1e-6;

/// The weight of [`delaunay_violation`] in the cost of a face pair whose
/// two tilings both fold less than [`FLAT_ANGLE`]. Where a quad is flat the
/// evidence cannot tell its diagonals apart, and artists' are Delaunay: on
/// 150 train meshes, 87% of the edges between faces within 10 degrees of
/// coplanar are locally Delaunay, 84% the shorter diagonal
/// (`tools/flat_edges.py`). On 48 train meshes given the true vertices, face F1 0.297 ->
/// 0.376 at 3, CD and HD unchanged; the pipeline unchanged within its noise
/// (CD 0.0149 -> 0.0150, HD 0.1226 -> 0.1230). Without the gate F1 was 0.331
/// at 0.1, 0.372 at 1, 0.386 at 3 and 0.354 at 100, but the pipeline's CD
/// rose to 0.0158 at 3 (experiment 0029).
pub const DELAUNAY: f64 = 3.0;

/// Both tilings of a quad fold less than this (radians) for [`DELAUNAY`] to
/// count.
pub const FLAT_ANGLE: f64 = 10.0 * PI / 180.0;

/// The cost of one face pair: its faces' evidence costs (`-score`) plus
/// `bend` times its fold `1 - n1 . n2`, plus [`DELAUNAY`] times how far its
/// shared edge is from Delaunay where the quad is flat (`violation`, zero
/// elsewhere).
fn pair_cost(score: [f64; 2], normals: [P3; 2], bend: f64, violation: f64) -> f64 {
    -score[0] - score[1] + bend * (1.0 - dot(normals[0], normals[1])) + DELAUNAY * violation
}

/// The angle at `p` between `q - p` and `r - p`.
fn angle(p: P3, q: P3, r: P3) -> f64 {
    let (u, v) = (sub(q, p), sub(r, p));
    atan2_64(norm(cross(u, v)), dot(u, v))
}

/// `(γ + δ - π) / π` of the edge `a b` between the faces with third
/// vertices `c` and `d`: `γ` and `δ` its opposite angles. Positive where the
/// edge is not locally Delaunay.
fn delaunay_violation(a: P3, b: P3, c: P3, d: P3) -> f64 {
    (angle(c, a, b) + angle(d, a, b) - PI) / PI
}

fn unit_normal(p: [P3; 3]) -> Option<P3> {
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let l = norm(n);
    (l > 1e-12).then(|| scale(n, 1.0 / l))
}

/// `f` rotated so that it starts with the directed edge `a -> b`, if it has it.
fn starting_with(f: [u32; 3], a: u32, b: u32) -> Option<[u32; 3]> {
    (0..3)
        .map(|r| [f[r], f[(r + 1) % 3], f[(r + 2) % 3]])
        .find(|g| g[0] == a && g[1] == b)
}

/// The vertex of `f` other than `a` and `b`.
fn third(f: [u32; 3], a: u32, b: u32) -> u32 {
    f.into_iter().find(|&v| v != a && v != b).unwrap_or(a)
}

/// Flips the edges of `faces` (indices into `positions`) whose other
/// diagonal lowers the cost of the two faces: `-score` of each (the
/// evidence's log-likelihood of a face, whatever its winding) plus `bend`
/// times their fold `1 - n1 . n2`. Returns the number of flips.
pub fn flip_edges(
    positions: &[[f32; 3]],
    faces: &mut [[u32; 3]],
    score: &dyn Fn(&[u32; 3]) -> f64,
    bend: f64,
) -> usize {
    let in_range = |f: &[u32; 3]| f.iter().all(|&i| (i as usize) < positions.len());
    if faces.len() < 2 || !faces.iter().all(in_range) {
        return 0;
    }
    let at = |i: u32| positions[i as usize].map(f64::from);
    let flat = cos64(FLAT_ANGLE);
    let mut flips = 0;
    for _ in 0..MAX_PASSES {
        // each undirected edge's faces
        let mut by_edge: HashMap<u64, Vec<u32>> = HashMap::new();
        for (j, f) in faces.iter().enumerate() {
            for e in 0..3 {
                let key = edge_key(f[e], f[(e + 1) % 3]);
                by_edge.entry(key).or_default().push(j as u32);
            }
        }
        let mut edges: Vec<(u64, [u32; 2])> = by_edge
            .iter()
            .filter(|(_, fs)| fs.len() == 2)
            .map(|(&k, fs)| (k, [fs[0], fs[1]]))
            .collect();
        edges.sort_unstable();
        let mut touched = alloc::vec![false; faces.len()];
        let mut flipped = 0;
        for (key, [j1, j2]) in edges {
            let (j1, j2) = (j1 as usize, j2 as usize);
            if touched[j1] || touched[j2] {
                continue;
            }
            let (a, b) = ((key >> 32) as u32, key as u32);
            // f1 as wound, from the shared edge on; f2 wound to match it
            let Some(f1) =
                starting_with(faces[j1], a, b).or_else(|| starting_with(faces[j1], b, a))
            else {
                continue;
            };
            let [a, b, c] = f1;
            let d = third(faces[j2], a, b);
            let f2 = [b, a, d];
            if c == d || by_edge.contains_key(&edge_key(c, d)) {
                continue;
            }
            let (g1, g2) = ([d, b, c], [c, a, d]);
            let normal = |f: [u32; 3]| unit_normal(f.map(at));
            let (Some(n1), Some(n2), Some(m1), Some(m2)) =
                (normal(f1), normal(f2), normal(g1), normal(g2))
            else {
                continue;
            };
            // the new faces face the old ones' side: no flip through a fold
            let side = [n1[0] + n2[0], n1[1] + n2[1], n1[2] + n2[2]];
            if dot(m1, side) <= 0.0 || dot(m2, side) <= 0.0 {
                continue;
            }
            // the Delaunay term only where both tilings are flat
            let (v_old, v_new) = if dot(n1, n2) >= flat && dot(m1, m2) >= flat {
                let (pa, pb, pc, pd) = (at(a), at(b), at(c), at(d));
                (
                    delaunay_violation(pa, pb, pc, pd),
                    delaunay_violation(pc, pd, pa, pb),
                )
            } else {
                (0.0, 0.0)
            };
            let old = pair_cost([score(&f1), score(&f2)], [n1, n2], bend, v_old);
            let new = pair_cost([score(&g1), score(&g2)], [m1, m2], bend, v_new);
            if new < old - MIN_GAIN {
                faces[j1] = g1;
                faces[j2] = g2;
                touched[j1] = true;
                touched[j2] = true;
                flipped += 1;
            }
        }
        flips += flipped;
        if flipped == 0 {
            break;
        }
    }
    flips
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::{nearest_vertices, Evidence, SurfaceOptions};

    /// A unit square split along the diagonal 0-2, with points sampled on a
    /// roof folded along the other diagonal, 1-3, where 1 and 3 sit.
    fn roof() -> (Vec<[f32; 3]>, Evidence) {
        let positions = alloc::vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.3],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.3]
        ];
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                let (x, y) = (i as f32 / 20.0, j as f32 / 20.0);
                let below = x + y <= 1.0;
                points.push([x, y, 0.3 * if below { x + y } else { 2.0 - x - y }]);
                let s = if below { -0.3 } else { 0.3 };
                normals.push([s, s, 1.0]);
            }
        }
        (positions, Evidence::new(&points, &normals).unwrap())
    }

    fn edges(faces: &[[u32; 3]]) -> Vec<u64> {
        faces
            .iter()
            .flat_map(|f| (0..3).map(move |e| edge_key(f[e], f[(e + 1) % 3])))
            .collect()
    }

    #[test]
    fn the_diagonal_on_the_points_replaces_the_one_off_them() {
        let (positions, evidence) = roof();
        let (_, spacing) = nearest_vertices(&positions, 1);
        let score = evidence.face_scorer(&positions, spacing, &SurfaceOptions::default());
        // oriented, and wound against each other: the same result
        for start in [[[0, 1, 2], [0, 2, 3]], [[0, 1, 2], [0, 3, 2]]] {
            let mut faces = start.to_vec();
            assert_eq!(flip_edges(&positions, &mut faces, &score, FLIP_BEND), 1);
            let e = edges(&faces);
            assert!(e.contains(&edge_key(1, 3)) && !e.contains(&edge_key(0, 2)));
            // wound as the first face: the shared edge once each way
            let directed: Vec<(u32, u32)> = faces
                .iter()
                .flat_map(|f| (0..3).map(move |e| (f[e], f[(e + 1) % 3])))
                .collect();
            assert!(directed.contains(&(1, 3)) && directed.contains(&(3, 1)));
            // and it stays: nothing more to gain
            assert_eq!(flip_edges(&positions, &mut faces, &score, FLIP_BEND), 0);
        }
    }

    #[test]
    fn a_taken_diagonal_and_bad_indices_flip_nothing() {
        let (positions, evidence) = roof();
        let (_, spacing) = nearest_vertices(&positions, 1);
        let score = evidence.face_scorer(&positions, spacing, &SurfaceOptions::default());
        // the diagonal 1-3 is an edge of a third face already
        let mut taken = alloc::vec![[0, 1, 2], [0, 2, 3], [1, 3, 0]];
        let before = taken.clone();
        assert_eq!(flip_edges(&positions, &mut taken, &score, FLIP_BEND), 0);
        assert_eq!(taken, before);
        let mut bad = alloc::vec![[0, 1, 9], [0, 2, 3]];
        assert_eq!(flip_edges(&positions, &mut bad, &score, FLIP_BEND), 0);
    }

    /// A rhombus long along x, its corners on x (0 and 2) lifted by `lift`,
    /// with points on the ridge 0-2 that makes: the short diagonal, 1-3, is
    /// the Delaunay one.
    fn rhombus(lift: f32) -> (Vec<[f32; 3]>, Evidence) {
        let positions = alloc::vec![
            [-2.0, 0.0, lift],
            [0.0, -1.0, 0.0],
            [2.0, 0.0, lift],
            [0.0, 1.0, 0.0]
        ];
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for i in -20..=20 {
            for j in -10..=10 {
                let (x, y) = (i as f32 / 10.0, j as f32 / 10.0);
                if x.abs() / 2.0 + y.abs() <= 1.0 {
                    points.push([x, y, lift * (1.0 - y.abs())]);
                    normals.push([0.0, lift * y.signum(), 1.0]);
                }
            }
        }
        (positions, Evidence::new(&points, &normals).unwrap())
    }

    #[test]
    fn a_flat_quad_takes_its_delaunay_diagonal() {
        let (positions, evidence) = rhombus(0.0);
        let (_, spacing) = nearest_vertices(&positions, 1);
        let score = evidence.face_scorer(&positions, spacing, &SurfaceOptions::default());
        let mut faces = alloc::vec![[0, 1, 2], [0, 2, 3]];
        assert_eq!(flip_edges(&positions, &mut faces, &score, FLIP_BEND), 1);
        let e = edges(&faces);
        assert!(e.contains(&edge_key(1, 3)) && !e.contains(&edge_key(0, 2)));
        assert_eq!(flip_edges(&positions, &mut faces, &score, FLIP_BEND), 0);
    }

    #[test]
    fn a_folded_quad_keeps_the_diagonal_its_points_lie_on() {
        // a ridge along 0-2 folds past the flatness gate, so that diagonal
        // stays though 1-3 is the Delaunay one
        let (positions, evidence) = rhombus(0.5);
        let (_, spacing) = nearest_vertices(&positions, 1);
        let score = evidence.face_scorer(&positions, spacing, &SurfaceOptions::default());
        let mut faces = alloc::vec![[0, 1, 2], [0, 2, 3]];
        let before = faces.clone();
        assert_eq!(flip_edges(&positions, &mut faces, &score, FLIP_BEND), 0);
        assert_eq!(faces, before);
    }
}
