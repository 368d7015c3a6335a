//! Surface selection: from scored candidate triangles, the faces that form a
//! surface (issue 27, "a decoding that returns a surface"; ours, not the
//! paper's, whose decoding keeps every face with positive intervals).
//!
//! [`select_surface`] goes greedily through the candidates in descending
//! score and keeps a face when
//! - each of its edges has fewer than two kept faces (edge-manifold), and
//! - it neither overlaps nor crosses a kept face. A face that shares a vertex
//!   or an edge with a kept face and lies nearly in its plane (within
//!   [`SurfaceOptions::coplanar_angle`]) overlaps it when the two, shrunk a
//!   little toward their centroids, overlap in their common tangent plane:
//!   that rejects the other diagonal of a quad and a face folded onto its
//!   neighbour. Any other pair of nearby faces is tested for a 3D crossing
//!   (an edge of one shrunk triangle through the other).
//!
//! Then, with [`SurfaceOptions::fill_holes`], the remaining candidates
//! (those below `min_score` too) are offered again, and a face is kept when
//! at least two of its edges lie on the boundary of the surface so far and
//! it passes the same tests: that closes the small holes the first pass left.
//! A face budget stops both passes.
//!
//! Kept faces are looked up in a uniform grid of cells twice the median
//! candidate edge long, so each test visits only nearby faces.

use alloc::vec::Vec;
use hashbrown::HashMap;

use crate::math::{cos64, sqrt64};

/// Options of [`select_surface`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceOptions {
    /// Two faces that share a vertex and whose planes are within this angle
    /// (radians) of parallel are tested for overlap in their common plane.
    pub coplanar_angle: f64,
    /// Each triangle is shrunk toward its centroid by this share of its size
    /// before the tests, so that faces touching along an edge or at a vertex
    /// do not count as overlapping.
    pub shrink: f64,
    /// Offer the remaining candidates again to close holes (see the module).
    pub fill_holes: bool,
    /// [`crate::topology::decode_surface`]: the first pass offers the faces
    /// of probability `σ(face) Π σ(edge)` above this.
    pub min_probability: f64,
    /// [`crate::topology::decode_surface`]: hole filling offers the faces of
    /// probability above this (at most `min_probability`).
    pub fill_probability: f64,
    /// [`crate::topology::decode_surface`]: the candidate faces are built
    /// from each vertex's this many strongest edges, and at most this many
    /// faces per vertex, the likeliest, are offered (a surface has about 6
    /// edges and 2 faces per vertex); this bounds the time on weak
    /// embeddings, whose candidates grow as V^3.
    pub candidates_per_vertex: usize,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self {
            coplanar_angle: 25.0f64.to_radians(),
            shrink: 0.02,
            fill_holes: true,
            min_probability: 1.0 / 16.0,
            fill_probability: 1.0 / 256.0,
            candidates_per_vertex: 12,
        }
    }
}

/// Errors of [`select_surface`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SurfaceError {
    /// `scores` and `candidates` differ in length.
    ScoreCountMismatch { candidates: usize, scores: usize },
    /// A candidate refers to a vertex that does not exist.
    IndexOutOfRange { face: usize, index: u32 },
    /// A position is NaN or infinite.
    NonFinite { vertex: usize },
}

impl core::fmt::Display for SurfaceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SurfaceError::ScoreCountMismatch { candidates, scores } => {
                write!(f, "{candidates} candidate faces but {scores} scores")
            }
            SurfaceError::IndexOutOfRange { face, index } => {
                write!(f, "candidate face {face} refers to missing vertex {index}")
            }
            SurfaceError::NonFinite { vertex } => {
                write!(f, "vertex {vertex} has a NaN or infinite coordinate")
            }
        }
    }
}

impl core::error::Error for SurfaceError {}

type P3 = [f64; 3];

fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: P3, b: P3) -> P3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: P3, s: f64) -> P3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: P3) -> f64 {
    sqrt64(dot(a, a))
}

/// A triangle prepared for the tests: its shrunk corners and unit normal.
#[derive(Clone, Copy)]
struct Tri {
    ids: [u32; 3],
    p: [P3; 3],
    normal: P3,
}

impl Tri {
    /// `None` for a degenerate triangle (zero area).
    fn new(ids: [u32; 3], corners: [P3; 3], shrink: f64) -> Option<Tri> {
        let n = cross(sub(corners[1], corners[0]), sub(corners[2], corners[0]));
        let len = norm(n);
        let size = norm(sub(corners[1], corners[0]))
            .max(norm(sub(corners[2], corners[0])))
            .max(norm(sub(corners[2], corners[1])));
        if !len.is_finite() || len <= 1e-12 * size * size {
            return None;
        }
        let c = scale(add(add(corners[0], corners[1]), corners[2]), 1.0 / 3.0);
        let p = corners.map(|q| add(c, scale(sub(q, c), 1.0 - shrink)));
        Some(Tri {
            ids,
            p,
            normal: scale(n, 1.0 / len),
        })
    }

    fn shared(&self, other: &Tri) -> usize {
        self.ids.iter().filter(|i| other.ids.contains(i)).count()
    }
}

/// Whether the segment `a`-`b` passes through the interior of `t`.
fn segment_crosses(a: P3, b: P3, t: &Tri) -> bool {
    let da = dot(sub(a, t.p[0]), t.normal);
    let db = dot(sub(b, t.p[0]), t.normal);
    if da * db >= 0.0 {
        return false; // both on one side (or touching the plane)
    }
    let x = add(a, scale(sub(b, a), da / (da - db)));
    // x inside t: the same side of all three edges
    let mut sign = 0.0f64;
    for k in 0..3 {
        let e = sub(t.p[(k + 1) % 3], t.p[k]);
        let s = dot(cross(e, sub(x, t.p[k])), t.normal);
        if s == 0.0 || (sign != 0.0 && s.signum() != sign) {
            return false;
        }
        sign = s.signum();
    }
    true
}

fn crosses(f: &Tri, g: &Tri) -> bool {
    (0..3).any(|k| segment_crosses(f.p[k], f.p[(k + 1) % 3], g))
        || (0..3).any(|k| segment_crosses(g.p[k], g.p[(k + 1) % 3], f))
}

/// Whether the two triangles overlap after projection onto the plane of
/// unit normal `n` (separating axis test on the six edge normals).
fn overlap_in_plane(f: &Tri, g: &Tri, n: P3) -> bool {
    // an orthonormal basis of the plane
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = cross(n, a);
    let u = scale(u, 1.0 / norm(u));
    let v = cross(n, u);
    let flat = |t: &Tri| t.p.map(|q| [dot(q, u), dot(q, v)]);
    let (pf, pg) = (flat(f), flat(g));
    for tri in [&pf, &pg] {
        for k in 0..3 {
            let e = [
                tri[(k + 1) % 3][0] - tri[k][0],
                tri[(k + 1) % 3][1] - tri[k][1],
            ];
            let axis = [-e[1], e[0]];
            let range = |t: &[[f64; 2]; 3]| {
                let d = t.map(|q| q[0] * axis[0] + q[1] * axis[1]);
                (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]))
            };
            let ((lo_f, hi_f), (lo_g, hi_g)) = (range(&pf), range(&pg));
            if hi_f <= lo_g || hi_g <= lo_f {
                return false;
            }
        }
    }
    true
}

/// Whether candidate `f` may not join a surface that holds `g`.
fn conflicts(f: &Tri, g: &Tri, cos_coplanar: f64) -> bool {
    let c = dot(f.normal, g.normal);
    if f.shared(g) > 0 && c.abs() >= cos_coplanar {
        let n = add(f.normal, scale(g.normal, c.signum()));
        let len = norm(n);
        if len > 0.0 {
            return overlap_in_plane(f, g, scale(n, 1.0 / len));
        }
    }
    crosses(f, g)
}

fn edge_key(a: u32, b: u32) -> u64 {
    let (i, j) = (a.min(b), a.max(b));
    ((i as u64) << 32) | j as u64
}

fn edges_of(f: &[u32; 3]) -> [u64; 3] {
    [
        edge_key(f[0], f[1]),
        edge_key(f[1], f[2]),
        edge_key(f[0], f[2]),
    ]
}

/// Most grid cells one face is filed under; a larger face goes to a list
/// that every test visits.
const MAX_CELLS_PER_FACE: i64 = 512;

/// The kept faces, filed by grid cell.
struct Grid {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
    large: Vec<usize>,
}

impl Grid {
    fn range(&self, t: &Tri) -> ([i64; 3], [i64; 3]) {
        let mut lo = [0i64; 3];
        let mut hi = [0i64; 3];
        for k in 0..3 {
            let a = t.p[0][k].min(t.p[1][k]).min(t.p[2][k]);
            let b = t.p[0][k].max(t.p[1][k]).max(t.p[2][k]);
            lo[k] = libm::floor(a / self.cell) as i64;
            hi[k] = libm::floor(b / self.cell) as i64;
        }
        (lo, hi)
    }

    fn count(lo: [i64; 3], hi: [i64; 3]) -> i64 {
        (0..3).map(|k| hi[k] - lo[k] + 1).product()
    }

    fn insert(&mut self, t: &Tri, index: usize) {
        let (lo, hi) = self.range(t);
        if Self::count(lo, hi) > MAX_CELLS_PER_FACE {
            self.large.push(index);
            return;
        }
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                for z in lo[2]..=hi[2] {
                    self.cells.entry((x, y, z)).or_default().push(index);
                }
            }
        }
    }

    /// Kept faces near `t` (possibly repeated), into `out`.
    fn near(&self, t: &Tri, out: &mut Vec<usize>) {
        out.clear();
        out.extend_from_slice(&self.large);
        let (lo, hi) = self.range(t);
        if Self::count(lo, hi) > MAX_CELLS_PER_FACE {
            out.extend(self.cells.values().flatten());
            return;
        }
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                for z in lo[2]..=hi[2] {
                    if let Some(v) = self.cells.get(&(x, y, z)) {
                        out.extend_from_slice(v);
                    }
                }
            }
        }
    }
}

struct Surface<'a> {
    tris: &'a [Option<Tri>],
    kept: Vec<usize>,
    faces_on: HashMap<u64, u8>,
    grid: Grid,
    cos_coplanar: f64,
    scratch: Vec<usize>,
}

impl Surface<'_> {
    /// Keeps candidate `i` when it fits (module doc); `need_boundary`: only
    /// when at least that many of its edges have exactly one face.
    fn offer(&mut self, i: usize, need_boundary: usize) -> bool {
        let Some(t) = &self.tris[i] else {
            return false;
        };
        let edges = edges_of(&t.ids);
        let on = edges.map(|e| self.faces_on.get(&e).copied().unwrap_or(0));
        if on.iter().any(|&n| n >= 2) || on.iter().filter(|&&n| n == 1).count() < need_boundary {
            return false;
        }
        let mut near = core::mem::take(&mut self.scratch);
        self.grid.near(t, &mut near);
        let clash = near.iter().any(|&k| {
            let g = self.tris[self.kept[k]]
                .as_ref()
                .expect("kept faces are valid");
            conflicts(t, g, self.cos_coplanar)
        });
        self.scratch = near;
        if clash {
            return false;
        }
        for e in edges {
            *self.faces_on.entry(e).or_insert(0) += 1;
        }
        self.grid.insert(t, self.kept.len());
        self.kept.push(i);
        true
    }
}

/// Passes of hole filling at most (each offers every remaining candidate).
const FILL_PASSES: usize = 3;

/// The candidates (`[i, j, k]` into `positions`) that form a surface, in
/// the order kept (see the module doc). The first pass offers the
/// candidates whose score is at least `min_score`, in descending score (ties:
/// the earlier first); hole filling offers all. At most `budget` faces.
pub fn select_surface(
    positions: &[[f32; 3]],
    candidates: &[[u32; 3]],
    scores: &[f64],
    min_score: f64,
    budget: Option<usize>,
    opts: &SurfaceOptions,
) -> Result<Vec<[u32; 3]>, SurfaceError> {
    if scores.len() != candidates.len() {
        return Err(SurfaceError::ScoreCountMismatch {
            candidates: candidates.len(),
            scores: scores.len(),
        });
    }
    if let Some(v) = positions
        .iter()
        .position(|p| p.iter().any(|x| !x.is_finite()))
    {
        return Err(SurfaceError::NonFinite { vertex: v });
    }
    for (face, f) in candidates.iter().enumerate() {
        if let Some(&index) = f.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(SurfaceError::IndexOutOfRange { face, index });
        }
    }
    let p = |i: u32| positions[i as usize].map(f64::from);
    let tris: Vec<Option<Tri>> = candidates
        .iter()
        .map(|f| {
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return None;
            }
            Tri::new(*f, f.map(p), opts.shrink)
        })
        .collect();
    let mut lengths: Vec<f64> = candidates
        .iter()
        .zip(scores)
        .filter(|(_, &s)| s >= min_score)
        .map(|(f, _)| norm(sub(p(f[0]), p(f[1]))))
        .filter(|l| *l > 0.0)
        .collect();
    let cell = if lengths.is_empty() {
        1.0
    } else {
        let mid = lengths.len() / 2;
        lengths.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        2.0 * lengths[mid]
    };
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let budget = budget.unwrap_or(usize::MAX);
    let mut s = Surface {
        tris: &tris,
        kept: Vec::new(),
        faces_on: HashMap::new(),
        grid: Grid {
            cell,
            cells: HashMap::new(),
            large: Vec::new(),
        },
        cos_coplanar: cos64(opts.coplanar_angle),
        scratch: Vec::new(),
    };
    let mut taken = alloc::vec![false; candidates.len()];
    for &i in &order {
        if s.kept.len() >= budget || scores[i] < min_score {
            break;
        }
        taken[i] = s.offer(i, 0);
    }
    if opts.fill_holes {
        for _ in 0..FILL_PASSES {
            let before = s.kept.len();
            for &i in &order {
                if s.kept.len() >= budget {
                    break;
                }
                if !taken[i] {
                    taken[i] = s.offer(i, 2);
                }
            }
            if s.kept.len() == before {
                break;
            }
        }
    }
    Ok(s.kept.iter().map(|&i| candidates[i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<[f32; 3]> {
        alloc::vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0]
        ]
    }

    #[test]
    fn a_quad_keeps_one_diagonal() {
        // both splits of a flat quad, the 0-2 split scored higher
        let cands = [[0, 1, 2], [0, 2, 3], [0, 1, 3], [1, 2, 3]];
        let scores = [-0.1, -0.2, -0.3, -0.4];
        let opts = SurfaceOptions {
            fill_holes: false,
            ..SurfaceOptions::default()
        };
        let kept = select_surface(&quad(), &cands, &scores, -1.0, None, &opts).unwrap();
        assert_eq!(kept, alloc::vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn a_face_folded_onto_its_neighbour_is_rejected_and_a_real_fold_kept() {
        let mut pos = quad();
        pos.push([0.5, 0.2, 0.01]); // 4: nearly in the plane, on the same side of 0-1 as 2
        pos.push([0.5, -0.5, 0.8]); // 5: well out of the plane
        let cands = [[0, 1, 2], [0, 1, 4], [0, 1, 5]];
        let scores = [0.0, -0.5, -1.0];
        let opts = SurfaceOptions::default();
        let kept = select_surface(&pos, &cands, &scores, -2.0, None, &opts).unwrap();
        assert_eq!(kept, alloc::vec![[0, 1, 2], [0, 1, 5]]);
    }

    /// Every candidate offered at default options, no budget.
    fn select_default(pos: &[[f32; 3]], cands: &[[u32; 3]], scores: &[f64]) -> Vec<[u32; 3]> {
        select_surface(pos, cands, scores, -1.0, None, &SurfaceOptions::default()).unwrap()
    }

    #[test]
    fn at_most_two_faces_on_an_edge() {
        let pos = alloc::vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -1.0, 0.0],
            [0.5, 0.0, 1.0]
        ];
        let cands = [[0, 1, 2], [0, 1, 3], [0, 1, 4]];
        let kept = select_default(&pos, &cands, &[0.0, -0.1, -0.2]);
        assert_eq!(kept, alloc::vec![[0, 1, 2], [0, 1, 3]]);
    }

    #[test]
    fn crossing_faces_are_rejected_and_parallel_plates_kept() {
        let pos = alloc::vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.2, 0.2, -0.5],
            [0.2, 0.2, 0.5],
            [0.9, 0.9, 0.0],
            [0.0, 0.0, 0.05],
            [1.0, 0.0, 0.05],
            [0.0, 1.0, 0.05]
        ];
        // 3-4-5 pierces 0-1-2; 6-7-8 is a plate 0.05 above it
        let cands = [[0, 1, 2], [3, 4, 5], [6, 7, 8]];
        let kept = select_default(&pos, &cands, &[0.0, -0.1, -0.2]);
        assert_eq!(kept, alloc::vec![[0, 1, 2], [6, 7, 8]]);
    }

    #[test]
    fn holes_are_filled_from_low_scores_and_the_budget_holds() {
        // a fan of four faces around vertex 4 at the quad's centre, one scored low
        let mut pos = quad();
        pos.push([0.5, 0.5, 0.0]);
        let cands = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [0, 3, 4], [0, 1, 2]];
        let scores = [0.0, -0.1, -0.2, -5.0, -6.0];
        let mut opts = SurfaceOptions {
            fill_holes: false,
            ..SurfaceOptions::default()
        };
        let three = select_surface(&pos, &cands, &scores, -1.0, None, &opts).unwrap();
        assert_eq!(three.len(), 3);
        opts.fill_holes = true;
        let four = select_surface(&pos, &cands, &scores, -1.0, None, &opts).unwrap();
        assert_eq!(
            four,
            alloc::vec![[0, 1, 4], [1, 2, 4], [2, 3, 4], [0, 3, 4]]
        );
        let two = select_surface(&pos, &cands, &scores, -1.0, Some(2), &opts).unwrap();
        assert_eq!(two.len(), 2);
    }

    #[test]
    fn bad_input_is_an_error() {
        let pos = quad();
        assert!(matches!(
            select_surface(
                &pos,
                &[[0, 1, 9]],
                &[0.0],
                0.0,
                None,
                &SurfaceOptions::default()
            ),
            Err(SurfaceError::IndexOutOfRange { face: 0, index: 9 })
        ));
        assert!(matches!(
            select_surface(
                &pos,
                &[[0, 1, 2]],
                &[],
                0.0,
                None,
                &SurfaceOptions::default()
            ),
            Err(SurfaceError::ScoreCountMismatch { .. })
        ));
        let mut nan = quad();
        nan[2][1] = f32::NAN;
        assert!(matches!(
            select_surface(
                &nan,
                &[[0, 1, 2]],
                &[0.0],
                0.0,
                None,
                &SurfaceOptions::default()
            ),
            Err(SurfaceError::NonFinite { vertex: 2 })
        ));
        // degenerate candidates are skipped, not an error
        let kept = select_surface(
            &pos,
            &[[0, 0, 1], [0, 1, 2]],
            &[0.0, 0.0],
            0.0,
            None,
            &SurfaceOptions::default(),
        )
        .unwrap();
        assert_eq!(kept, alloc::vec![[0, 1, 2]]);
    }
}
