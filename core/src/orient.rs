//! Face orientation: consistent winding, then outward normals.
//!
//! Decoded faces ([`crate::topology`]) carry no winding (the paper's
//! Limitations: "an extra orientation correction stage is required"). This
//! module fixes it in place:
//!
//! 1. Faces are linked across *manifold* edges (exactly two incident faces).
//!    A breadth-first walk over each connected component (connected through
//!    manifold edges) flips a neighbour whose shared edge runs the same way,
//!    so that the two faces traverse it in opposite directions. Boundary
//!    edges (one face) and non-manifold edges (three or more) do not
//!    propagate. A component where the walk meets a contradiction (a Möbius
//!    strip) is counted as non-orientable; it keeps the breadth-first
//!    assignment, consistent on the walk's tree edges.
//! 2. Each component is then flipped as a whole if its signed volume
//!    relative to its centroid `c` (the mean of its distinct vertices),
//!    `sum det(p0 - c, p1 - c, p2 - c) / 6`, is negative. For a closed
//!    component (every edge manifold, no contradiction) this is the enclosed
//!    volume, so normals end up pointing outward. For an open component it
//!    is the documented heuristic: the same sum equals
//!    `1/3 sum_f area_f n_f . (centroid_f - c)`, the area-weighted flux of the
//!    normals away from the centroid, so a bowl's normals point to its convex
//!    side. A zero sum (a flat open patch) leaves the walk's choice.
//!
//! The result is idempotent (orienting again changes nothing) and, up to
//! rounding of the volume, invariant under translation. Degenerate faces (a
//! repeated index) are left as they are and belong to no component.
//!
//! # Untrusted input
//!
//! Indices are checked against the vertex count and positions must be
//! finite, before anything is modified; any face soup, non-manifold or not,
//! terminates in `O(F log F)` without panicking.

use alloc::vec::Vec;
use core::fmt;

/// Errors of face orientation.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum OrientError {
    /// A face refers to a vertex that does not exist.
    IndexOutOfRange {
        /// The first such face.
        face: usize,
        /// The index past the vertices it holds.
        index: u32,
        /// How many vertices there are.
        vertex_count: usize,
    },
    /// A position is NaN or infinite.
    NonFinite {
        /// The first such vertex.
        vertex: usize,
    },
}

impl fmt::Display for OrientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OrientError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            } => write!(
                f,
                "face {face} refers to vertex {index}, but the mesh has {vertex_count} vertices"
            ),
            OrientError::NonFinite { vertex } => {
                write!(f, "vertex {vertex} has a NaN or infinite coordinate")
            }
        }
    }
}

impl core::error::Error for OrientError {}

/// What [`orient_faces`] found and did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OrientStats {
    /// Components connected through manifold edges (degenerate faces excluded).
    pub components: usize,
    /// Components whose every edge has exactly two faces and that are
    /// consistently orientable.
    pub closed_components: usize,
    /// Faces whose winding was reversed.
    pub flipped_faces: usize,
    /// Edges with three or more incident faces.
    pub non_manifold_edges: usize,
    /// Components where the walk met a contradiction (Möbius-like).
    pub non_orientable_components: usize,
}

/// No neighbour across this edge.
const NONE: usize = usize::MAX;

/// One face's view of one of its edges.
struct EdgeUse {
    /// `min << 32 | max` of the edge's vertices.
    key: u64,
    face: usize,
    slot: u8,
    /// Whether the face runs the edge from the lower index to the higher.
    forward: bool,
}

fn is_degenerate(f: &[u32; 3]) -> bool {
    f[0] == f[1] || f[1] == f[2] || f[0] == f[2]
}

fn flip(f: &mut [u32; 3]) {
    f.swap(1, 2);
}

fn validate(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<(), OrientError> {
    if let Some(vertex) = positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(OrientError::NonFinite { vertex });
    }
    for (face, f) in faces.iter().enumerate() {
        if let Some(&index) = f.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(OrientError::IndexOutOfRange {
                face,
                index,
                vertex_count: positions.len(),
            });
        }
    }
    Ok(())
}

/// Twice-triple-products sum `sum det(p0 - c, p1 - c, p2 - c)` of `comp`
/// (6 times its signed volume about its vertex centroid). Swapping two
/// corners of a face negates its term exactly, which makes orientation
/// idempotent.
fn signed_volume(positions: &[[f32; 3]], faces: &[[u32; 3]], comp: &[usize]) -> f64 {
    let mut verts: Vec<u32> = comp.iter().flat_map(|&f| faces[f]).collect();
    verts.sort_unstable();
    verts.dedup();
    let mut c = [0.0f64; 3];
    for &v in &verts {
        for (ck, &pk) in c.iter_mut().zip(&positions[v as usize]) {
            *ck += pk as f64;
        }
    }
    let c = c.map(|x| x / verts.len() as f64);
    let rel = |v: u32| {
        let p = positions[v as usize];
        [p[0] as f64 - c[0], p[1] as f64 - c[1], p[2] as f64 - c[2]]
    };
    comp.iter()
        .map(|&f| {
            let [a, b, d] = faces[f].map(rel);
            let cross = [
                b[1] * d[2] - b[2] * d[1],
                b[2] * d[0] - b[0] * d[2],
                b[0] * d[1] - b[1] * d[0],
            ];
            a[0] * cross[0] + a[1] * cross[1] + a[2] * cross[2]
        })
        .sum()
}

/// Makes the winding of `faces` consistent and outward, in place (see the
/// module docs for the rules and the open-component heuristic). Nothing is
/// modified when an error is returned.
pub fn orient_faces(
    positions: &[[f32; 3]],
    faces: &mut [[u32; 3]],
) -> Result<OrientStats, OrientError> {
    validate(positions, faces)?;
    let n = faces.len();
    let mut uses: Vec<EdgeUse> = Vec::with_capacity(3 * n);
    for (face, f) in faces.iter().enumerate() {
        if is_degenerate(f) {
            continue;
        }
        for slot in 0..3u8 {
            let (a, b) = (f[slot as usize], f[(slot as usize + 1) % 3]);
            uses.push(EdgeUse {
                key: ((a.min(b) as u64) << 32) | a.max(b) as u64,
                face,
                slot,
                forward: a < b,
            });
        }
    }
    uses.sort_unstable_by_key(|u| (u.key, u.face));
    let mut stats = OrientStats::default();
    let mut neighbour = alloc::vec![[NONE; 3]; n];
    // Whether the neighbour runs the shared edge in the same direction.
    let mut same = alloc::vec![[false; 3]; n];
    // Whether the face has a boundary or non-manifold edge.
    let mut open = alloc::vec![false; n];
    for group in uses.chunk_by(|x, y| x.key == y.key) {
        match group {
            [x, y] => {
                let s = x.forward == y.forward;
                neighbour[x.face][x.slot as usize] = y.face;
                neighbour[y.face][y.slot as usize] = x.face;
                same[x.face][x.slot as usize] = s;
                same[y.face][y.slot as usize] = s;
            }
            _ => {
                if group.len() > 2 {
                    stats.non_manifold_edges += 1;
                }
                for u in group {
                    open[u.face] = true;
                }
            }
        }
    }
    drop(uses);
    let mut visited = alloc::vec![false; n];
    // Whether the face must be reversed relative to its input winding.
    let mut flipped = alloc::vec![false; n];
    let mut comp: Vec<usize> = Vec::new();
    for seed in 0..n {
        if visited[seed] || is_degenerate(&faces[seed]) {
            continue;
        }
        stats.components += 1;
        comp.clear();
        comp.push(seed);
        visited[seed] = true;
        let (mut head, mut closed, mut conflict) = (0, true, false);
        while head < comp.len() {
            let f = comp[head];
            head += 1;
            closed &= !open[f];
            for slot in 0..3 {
                let g = neighbour[f][slot];
                if g == NONE {
                    continue;
                }
                let want = flipped[f] ^ same[f][slot];
                if !visited[g] {
                    visited[g] = true;
                    flipped[g] = want;
                    comp.push(g);
                } else if flipped[g] != want {
                    conflict = true;
                }
            }
        }
        for &f in &comp {
            if flipped[f] {
                flip(&mut faces[f]);
            }
        }
        if signed_volume(positions, faces, &comp) < 0.0 {
            for &f in &comp {
                flip(&mut faces[f]);
                flipped[f] = !flipped[f];
            }
        }
        stats.flipped_faces += comp.iter().filter(|&&f| flipped[f]).count();
        if conflict {
            stats.non_orientable_components += 1;
        } else if closed {
            stats.closed_components += 1;
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::test_shapes::icosahedron;
    use hashbrown::HashMap;
    use proptest::prelude::*;

    /// An icosphere subdivided `levels` times, radii jittered by up to 10%.
    fn icosphere(levels: u32, rng: &mut Rng) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let (mut p, mut f) = icosahedron();
        for _ in 0..levels {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut next = Vec::new();
            for tri in &f {
                let mut m = [0u32; 3];
                for k in 0..3 {
                    let (a, b) = (tri[k], tri[(k + 1) % 3]);
                    m[k] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                        let (pa, pb) = (p[a as usize], p[b as usize]);
                        p.push([0, 1, 2].map(|i| (pa[i] + pb[i]) / 2.0));
                        (p.len() - 1) as u32
                    });
                }
                next.extend([
                    [tri[0], m[0], m[2]],
                    [tri[1], m[1], m[0]],
                    [tri[2], m[2], m[1]],
                    [m[0], m[1], m[2]],
                ]);
            }
            f = next;
        }
        for q in &mut p {
            let r = crate::math::sqrt(q.iter().map(|x| x * x).sum());
            let s = (0.9 + 0.2 * rng.next_f32()) / r;
            *q = q.map(|x| x * s);
        }
        (p, f)
    }

    /// Reference signed volume (times 6) about the origin, in f64.
    fn volume(p: &[[f32; 3]], f: &[[u32; 3]]) -> f64 {
        f.iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| p[i as usize].map(|x| x as f64));
                a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0])
            })
            .sum()
    }

    /// Every manifold edge is run once in each direction.
    fn assert_consistent(f: &[[u32; 3]]) {
        let mut count: HashMap<(u32, u32), usize> = HashMap::new();
        let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
        for t in f.iter().filter(|t| !is_degenerate(t)) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
                *directed.entry((a, b)).or_default() += 1;
            }
        }
        for (&(a, b), &c) in &count {
            if c == 2 {
                assert_eq!(directed.get(&(a, b)), Some(&1), "edge {a}-{b}");
                assert_eq!(directed.get(&(b, a)), Some(&1), "edge {b}-{a}");
            }
        }
    }

    fn scramble(f: &mut [[u32; 3]], rng: &mut Rng) {
        for t in f.iter_mut() {
            if rng.below(2) == 1 {
                flip(t);
            }
            let r = rng.below(3) as usize;
            t.rotate_left(r);
        }
        for i in (1..f.len()).rev() {
            f.swap(i, rng.below(i as u64 + 1) as usize);
        }
    }

    fn sorted(f: &[[u32; 3]]) -> Vec<[u32; 3]> {
        f.iter()
            .map(|t| {
                let mut k = *t;
                k.sort_unstable();
                k
            })
            .collect()
    }

    #[test]
    fn orients_an_inside_out_sphere() {
        let mut rng = Rng::new(1);
        let (p, mut f) = icosphere(2, &mut rng);
        for t in &mut f {
            flip(t);
        }
        assert!(volume(&p, &f) < 0.0);
        let stats = orient_faces(&p, &mut f).unwrap();
        assert!(volume(&p, &f) > 0.0);
        assert_consistent(&f);
        assert_eq!(
            stats,
            OrientStats {
                components: 1,
                closed_components: 1,
                flipped_faces: 320,
                non_manifold_edges: 0,
                non_orientable_components: 0,
            }
        );
    }

    #[test]
    fn orients_components_separately() {
        let mut rng = Rng::new(2);
        let (mut p, mut f) = icosphere(1, &mut rng);
        let (q, g) = icosphere(0, &mut rng);
        let base = p.len() as u32;
        p.extend(q.iter().map(|x| [x[0] * 0.3 + 4.0, x[1] * 0.3, x[2] * 0.3]));
        f.extend(g.iter().map(|t| t.map(|i| i + base)));
        scramble(&mut f, &mut rng);
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!((stats.components, stats.closed_components), (2, 2));
        assert_consistent(&f);
        let (first, second): (Vec<[u32; 3]>, Vec<[u32; 3]>) = f.iter().partition(|t| t[0] < base);
        assert!(volume(&p, &first) > 0.0);
        assert!(volume(&p, &second) > 0.0);
    }

    #[test]
    fn open_bowl_points_to_its_convex_side() {
        // z = x^2 + y^2 on a 6x6 grid: the centroid lies inside the bowl, so
        // the heuristic makes normals point down and out.
        let n = 6;
        let p: Vec<[f32; 3]> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f32 - 2.5, (i / n) as f32 - 2.5);
                [x, y, x * x + y * y]
            })
            .collect();
        let mut f = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let i = (y * n + x) as u32;
                let n = n as u32;
                f.push([i, i + 1, i + n + 1]);
                f.push([i, i + n + 1, i + n]);
            }
        }
        let mut rng = Rng::new(3);
        scramble(&mut f, &mut rng);
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!((stats.components, stats.closed_components), (1, 0));
        assert_consistent(&f);
        // Bottom face normal (the cell at the centre) points down.
        let centre = f
            .iter()
            .find(|t| t.contains(&14) && t.contains(&21) && t.contains(&15))
            .unwrap();
        let [a, b, c] = centre.map(|i| p[i as usize]);
        let nz = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        assert!(nz < 0.0, "normal z {nz}");
    }

    #[test]
    fn detects_a_moebius_strip() {
        // Top vertices 0..6, bottom 6..12; the last segment joins with a twist.
        let m = 6u32;
        let (top, bottom) = (|i: u32| i % m, |i: u32| m + i % m);
        let mut f = Vec::new();
        for i in 0..m {
            let (t1, b1) = if i + 1 == m {
                (bottom(0), top(0))
            } else {
                (top(i + 1), bottom(i + 1))
            };
            f.push([top(i), bottom(i), t1]);
            f.push([bottom(i), b1, t1]);
        }
        let p: Vec<[f32; 3]> = (0..2 * m)
            .map(|i| [i as f32, (i * i % 7) as f32, (i % 3) as f32])
            .collect();
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!(stats.components, 1);
        assert_eq!(stats.non_orientable_components, 1);
        assert_eq!(stats.closed_components, 0);
    }

    #[test]
    fn non_manifold_edges_do_not_propagate() {
        // Three fins on the edge 0-1.
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0],
        ];
        let mut f = [[0, 1, 2], [1, 0, 3], [0, 1, 4]];
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!(stats.non_manifold_edges, 1);
        assert_eq!((stats.components, stats.closed_components), (3, 0));
        // A sphere with a fin on one of its edges stays outward and consistent.
        let mut rng = Rng::new(4);
        let (mut p, mut f) = icosphere(1, &mut rng);
        let [a, b, _] = f[0];
        p.push([2.0, 2.0, 2.0]);
        f.push([a, b, (p.len() - 1) as u32]);
        scramble(&mut f, &mut rng);
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!(stats.non_manifold_edges, 1);
        assert_eq!(stats.closed_components, 0);
        assert_consistent(&f);
        assert!(volume(&p, &f) > 0.0);
    }

    #[test]
    fn leaves_degenerate_faces_alone() {
        let (p, mut f) = icosahedron();
        f.push([1, 1, 2]);
        f.push([3, 4, 3]);
        let stats = orient_faces(&p, &mut f).unwrap();
        assert_eq!(&f[20..], &[[1, 1, 2], [3, 4, 3]]);
        assert_eq!((stats.components, stats.closed_components), (1, 1));
        let mut empty: [[u32; 3]; 0] = [];
        assert_eq!(orient_faces(&[], &mut empty), Ok(OrientStats::default()));
    }

    #[test]
    fn rejects_bad_input_without_modifying() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let mut f = [[0, 1, 2], [2, 1, 3]];
        assert_eq!(
            orient_faces(&p, &mut f),
            Err(OrientError::IndexOutOfRange {
                face: 1,
                index: 3,
                vertex_count: 3
            })
        );
        let q = [[0.0, 0.0, 0.0], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]];
        let mut g = [[0, 2, 1]];
        assert_eq!(
            orient_faces(&q, &mut g),
            Err(OrientError::NonFinite { vertex: 1 })
        );
        assert_eq!(g, [[0, 2, 1]]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn orientation_invariants(seed in any::<u64>(), dx in -50.0f32..50.0, dy in -50.0f32..50.0) {
            let mut rng = Rng::new(seed);
            let (p, mut f) = icosphere(1, &mut rng);
            scramble(&mut f, &mut rng);
            let before = sorted(&f);
            let mut g = f.clone();
            let stats = orient_faces(&p, &mut f).unwrap();
            prop_assert_eq!(stats.closed_components, 1);
            prop_assert_eq!(stats.non_manifold_edges, 0);
            prop_assert_eq!(sorted(&f), before);
            assert_consistent(&f);
            prop_assert!(volume(&p, &f) > 0.0);
            // Idempotent.
            let mut again = f.clone();
            let s2 = orient_faces(&p, &mut again).unwrap();
            prop_assert_eq!(s2.flipped_faces, 0);
            prop_assert_eq!(&again, &f);
            // Translation does not change the result.
            let moved: Vec<[f32; 3]> = p.iter().map(|q| [q[0] + dx, q[1] + dy, q[2] - dx]).collect();
            orient_faces(&moved, &mut g).unwrap();
            prop_assert_eq!(&g, &f);
        }
    }
}
