//! Edge flips of a decoded surface: where two faces share an edge and the
//! other diagonal of their quad lies closer to the input points or folds
//! less, that diagonal replaces it. The decoding picks faces one at a time,
//! so a quad that two diagonals tile about equally well (58% of artist faces
//! have a coplanar neighbour) often gets the folded one.
//!
//! A flip keeps the vertex set, the face count and the boundary, and keeps
//! the surface edge-manifold: it is made only on an edge of exactly two
//! faces, and only where the new diagonal is not an edge already. The faces
//! need not be oriented; the new pair is wound as the first face of the old
//! one.

use alloc::vec::Vec;
use hashbrown::HashMap;

use super::{cross, dot, edge_key, norm, scale, sub, P3};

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

/// The cost of one face pair: its faces' evidence costs (`-score`) plus
/// `bend` times `1 - n1 . n2`.
fn pair_cost(score: [f64; 2], normals: [P3; 2], bend: f64) -> f64 {
    -score[0] - score[1] + bend * (1.0 - dot(normals[0], normals[1]))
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
            let old = pair_cost([score(&f1), score(&f2)], [n1, n2], bend);
            let new = pair_cost([score(&g1), score(&g2)], [m1, m2], bend);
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
}
