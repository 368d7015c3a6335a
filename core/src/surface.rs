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
//! With an [`EarScore`], hole filling goes on with the boundary's ears, the
//! triangles on the two boundary edges of a vertex that has only two, which
//! need not be candidates: on the 96 val meshes the candidates left 40% of
//! the edges on a boundary (2% of the artists' are). A face budget stops
//! every pass.
//!
//! Kept faces are looked up in a uniform grid of cells twice the median
//! candidate edge long, so each test visits only nearby faces.

use alloc::vec::Vec;
use hashbrown::HashMap;

use crate::math::{cos64, floor64, sqrt64};

mod flip;
use crate::spatial::KdTree;
pub use flip::{flip_edges, DELAUNAY, FLAT_ANGLE, FLIP_BEND};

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
    /// With [`Evidence`]: the faces among each vertex's this many nearest
    /// vertices are candidates too, whatever their edge intervals.
    pub neighbour_edges: usize,
    /// With [`Evidence`]: distances from a face to the input points are
    /// measured in this share of the vertex spacing (the median distance of
    /// a vertex to its nearest one); see [`Evidence::face_scorer`].
    pub evidence_scale: f64,
    /// With [`Evidence`]: the learned probability of a face counts as at
    /// least this much, so that weak embeddings cannot veto a face the
    /// points support.
    pub min_learned_probability: f64,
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
            neighbour_edges: 12,
            evidence_scale: 1.0,
            min_learned_probability: 1.0 / 16.0,
        }
    }
}

/// The most nearest vertices per vertex that may join the candidates.
pub const MAX_NEIGHBOUR_EDGES: usize = 64;

impl SurfaceOptions {
    /// Every option in its range: probabilities in (0, 1) (the learned
    /// floor in (0, 1]), a finite non-negative evidence scale, and
    /// neighbour and candidate counts that bound the work.
    pub fn check(&self) -> Result<(), SurfaceError> {
        let bad = |name: &'static str, value: f64| Err(SurfaceError::InvalidOption { name, value });
        for (name, p) in [
            ("min_probability", self.min_probability),
            ("fill_probability", self.fill_probability),
        ] {
            if !(p > 0.0 && p < 1.0) {
                return bad(name, p);
            }
        }
        let floor = self.min_learned_probability;
        if !(floor > 0.0 && floor <= 1.0) {
            return bad("min_learned_probability", floor);
        }
        if !(self.evidence_scale >= 0.0 && self.evidence_scale.is_finite()) {
            return bad("evidence_scale", self.evidence_scale);
        }
        if self.neighbour_edges > MAX_NEIGHBOUR_EDGES {
            return bad("neighbour_edges", self.neighbour_edges as f64);
        }
        if !(1..=MAX_NEIGHBOUR_EDGES).contains(&self.candidates_per_vertex) {
            return bad("candidates_per_vertex", self.candidates_per_vertex as f64);
        }
        if !(self.shrink >= 0.0 && self.shrink < 1.0) {
            return bad("shrink", self.shrink);
        }
        if !(self.coplanar_angle >= 0.0 && self.coplanar_angle <= core::f64::consts::FRAC_PI_2) {
            return bad("coplanar_angle", self.coplanar_angle);
        }
        Ok(())
    }

    /// These options with the first pass at `min_probability` when one is
    /// given (hole filling never above it): how a user's
    /// `min_face_probability` reaches the surface decoding.
    pub fn with_min_probability(self, min_probability: Option<f64>) -> SurfaceOptions {
        let Some(p) = min_probability else {
            return self;
        };
        SurfaceOptions {
            min_probability: p,
            fill_probability: self.fill_probability.min(p),
            ..self
        }
    }
}

/// What the input point cloud (with normals, in the frame of the vertices)
/// says of a candidate face: the paper's p(F | V, C) read through geometry.
/// A face that bridges a gap or cuts a corner has points of it far from
/// every input point, and a face across the surface has a normal across
/// theirs.
#[derive(Debug, Clone)]
pub struct Evidence {
    tree: KdTree,
    normals: Vec<P3>,
}

/// The cost of a face normal at right angles to the points' normals, in the
/// units of a squared distance of one `evidence_scale`.
const NORMAL_COST: f64 = 4.0;

impl Evidence {
    /// From points and their normals (any length but zero; one per point).
    pub fn new(points: &[[f32; 3]], normals: &[[f32; 3]]) -> Result<Evidence, SurfaceError> {
        if points.len() != normals.len() {
            return Err(SurfaceError::EvidenceNormals {
                points: points.len(),
                normals: normals.len(),
            });
        }
        let tree = KdTree::new(points).map_err(|_| SurfaceError::EvidencePoints)?;
        let normals = normals
            .iter()
            .map(|n| {
                let n = n.map(f64::from);
                let l = norm(n);
                if l > 0.0 && l.is_finite() {
                    scale(n, 1.0 / l)
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        Ok(Evidence { tree, normals })
    }

    /// `-mean((d / (scale h))^2 + NORMAL_COST (1 - |cos|))` over the face's
    /// centroid and edge midpoints: `d` the distance of each to its nearest
    /// input point, `cos` between the face's normal and that point's
    /// normal. 0 for a face lying on the points.
    fn log_likelihood(&self, corners: [P3; 3], h: f64) -> f64 {
        let n = cross(sub(corners[1], corners[0]), sub(corners[2], corners[0]));
        let len = norm(n);
        let n = if len > 0.0 { scale(n, 1.0 / len) } else { n };
        let mid = |a: P3, b: P3| scale(add(a, b), 0.5);
        let probes = [
            scale(add(add(corners[0], corners[1]), corners[2]), 1.0 / 3.0),
            mid(corners[0], corners[1]),
            mid(corners[1], corners[2]),
            mid(corners[0], corners[2]),
        ];
        let cost: f64 = probes
            .iter()
            .map(|q| {
                let (i, d2) = self.tree.nearest(q.map(|x| x as f32));
                d2 / (h * h) + NORMAL_COST * (1.0 - dot(n, self.normals[i]).abs())
            })
            .sum();
        -cost / probes.len() as f64
    }

    /// The log-likelihood of a face `[i, j, k]` of `positions` (indices in
    /// range), distances in `opts.evidence_scale` of `spacing` (the vertex
    /// spacing of [`nearest_vertices`]).
    pub fn face_scorer<'a>(
        &'a self,
        positions: &'a [[f32; 3]],
        spacing: f64,
        opts: &SurfaceOptions,
    ) -> impl Fn(&[u32; 3]) -> f64 + 'a {
        let h = (opts.evidence_scale * spacing).max(1e-9);
        move |f| self.log_likelihood(f.map(|i| positions[i as usize].map(f64::from)), h)
    }
}

/// From one k-d tree over `positions`: each vertex's `k` nearest vertices as
/// edges `[i, j]` (`i < j`, sorted, without repeats), and the vertex spacing,
/// the median distance of a vertex to its nearest other vertex (0 for fewer
/// than two, or for positions that are not finite).
pub fn nearest_vertices(positions: &[[f32; 3]], k: usize) -> (Vec<[u32; 2]>, f64) {
    let Ok(tree) = KdTree::new(positions) else {
        return (Vec::new(), 0.0);
    };
    let mut edges: Vec<[u32; 2]> = Vec::new();
    let mut nearest: Vec<f64> = Vec::with_capacity(positions.len());
    for (i, &p) in positions.iter().enumerate() {
        let found = tree.nearest_k(p, k.max(1) + 1);
        if let Some(&(_, d2)) = found.get(1) {
            nearest.push(sqrt64(d2));
        }
        for &(j, _) in found.iter().take(k + 1) {
            if j != i {
                edges.push([i.min(j) as u32, i.max(j) as u32]);
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    let spacing = if nearest.is_empty() {
        0.0
    } else {
        let mid = nearest.len() / 2;
        nearest.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        nearest[mid]
    };
    (edges, spacing)
}

/// Errors of [`select_surface`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SurfaceError {
    /// `scores` (or the first-pass flags) and `candidates` differ in length.
    ScoreCountMismatch {
        /// How many candidates there are.
        candidates: usize,
        /// How many scores (or flags) there are.
        scores: usize,
    },
    /// A candidate refers to a vertex that does not exist.
    IndexOutOfRange {
        /// The candidate, by its index in `candidates`.
        face: usize,
        /// The vertex index it refers to, at least the vertex count.
        index: u32,
    },
    /// A position is NaN or infinite.
    NonFinite {
        /// The first vertex with a NaN or infinite coordinate.
        vertex: usize,
    },
    /// The evidence has no points, or a NaN or infinite one.
    EvidencePoints,
    /// The evidence has not one normal per point.
    EvidenceNormals {
        /// How many points there are.
        points: usize,
        /// How many normals there are.
        normals: usize,
    },
    /// An option out of its range ([`SurfaceOptions::check`]).
    InvalidOption {
        /// The field of [`SurfaceOptions`] that is out of range.
        name: &'static str,
        /// Its value (a count converted to `f64`).
        value: f64,
    },
    /// The caller's `keep_going` answered `false`.
    Cancelled,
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
            SurfaceError::EvidencePoints => {
                f.write_str("the input points are empty or not all finite")
            }
            SurfaceError::EvidenceNormals { points, normals } => {
                write!(f, "{points} input points but {normals} normals")
            }
            SurfaceError::InvalidOption { name, value } => {
                write!(f, "the surface option {name} cannot be {value}")
            }
            SurfaceError::Cancelled => write!(f, "the surface selection was cancelled"),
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
            lo[k] = floor64(a / self.cell) as i64;
            hi[k] = floor64(b / self.cell) as i64;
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

struct Surface {
    /// The candidates, then the ears offered (see [`Surface::fill_ears`]).
    tris: Vec<Option<Tri>>,
    kept: Vec<usize>,
    faces_on: HashMap<u64, u8>,
    /// Per vertex: kept faces on it, and its edges with one kept face. A
    /// vertex with faces and no such edge has a closed fan.
    fan: Vec<(u32, u32)>,
    grid: Grid,
    cos_coplanar: f64,
    scratch: Vec<usize>,
}

impl Surface {
    /// Keeps candidate `i` when it fits (module doc); `need_boundary`: only
    /// when at least that many of its edges have exactly one face.
    fn offer(&mut self, i: usize, need_boundary: usize) -> bool {
        let Some(t) = self.tris[i] else {
            return false;
        };
        let t = &t;
        let edges = edges_of(&t.ids);
        let on = edges.map(|e| self.faces_on.get(&e).copied().unwrap_or(0));
        if on.iter().any(|&n| n >= 2) || on.iter().filter(|&&n| n == 1).count() < need_boundary {
            return false;
        }
        // a face on a closed fan would make its vertex non-manifold
        if t.ids.iter().any(|&v| {
            let (faces, open) = self.fan[v as usize];
            faces > 0 && open == 0
        }) {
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
        let ends = [
            [t.ids[0], t.ids[1]],
            [t.ids[1], t.ids[2]],
            [t.ids[0], t.ids[2]],
        ];
        for (e, [a, b]) in edges.into_iter().zip(ends) {
            let n = self.faces_on.entry(e).or_insert(0);
            *n += 1;
            for v in [a, b] {
                let open = &mut self.fan[v as usize].1;
                *open = if *n == 1 { *open + 1 } else { *open - 1 };
            }
        }
        for &v in &t.ids {
            self.fan[v as usize].0 += 1;
        }
        self.grid.insert(t, self.kept.len());
        self.kept.push(i);
        true
    }

    /// Offers every ear of the boundary so far, best `score` first: the
    /// triangle on the two boundary edges of a vertex that has just two
    /// (one gap), under `offer`'s tests. Returns how many were kept.
    fn fill_ears(
        &mut self,
        positions: &[[f32; 3]],
        score: EarScore,
        budget: usize,
        shrink: f64,
    ) -> usize {
        let mut ends: HashMap<u32, Vec<u32>> = HashMap::new();
        for (&e, &n) in &self.faces_on {
            if n == 1 {
                let (a, b) = ((e >> 32) as u32, e as u32);
                ends.entry(a).or_default().push(b);
                ends.entry(b).or_default().push(a);
            }
        }
        let mut ears: Vec<([u32; 3], f64)> = Vec::new();
        for (&v, others) in &ends {
            // a vertex of more boundary edges has several gaps, and a pair
            // of its boundary neighbours may span a fan, not a gap
            let [a, b] = others[..] else {
                continue;
            };
            let mut f = [v, a, b];
            f.sort_unstable();
            if let Some(s) = score(&f) {
                ears.push((f, s));
            }
        }
        // (a triangle of three boundary edges is met from each corner)
        ears.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        ears.dedup_by(|a, b| a.0 == b.0);
        let p = |i: u32| positions[i as usize].map(f64::from);
        let mut kept = 0;
        for (f, _) in ears {
            if self.kept.len() >= budget {
                break;
            }
            let Some(t) = Tri::new(f, f.map(p), shrink) else {
                continue;
            };
            self.tris.push(Some(t));
            if self.offer(self.tris.len() - 1, 2) {
                kept += 1;
            } else {
                self.tris.pop();
            }
        }
        kept
    }
}

/// Passes of hole filling at most (each offers every remaining candidate).
const FILL_PASSES: usize = 3;

/// Passes of ear filling at most (each offers the ears of the boundary so
/// far; a hole of n edges closes in about n / 2).
const EAR_PASSES: usize = 16;

/// How many candidates the selection works through between two
/// `keep_going` checks: a few milliseconds in a browser, so that a cancel
/// takes effect within about 100 ms.
pub const CHECK_EVERY: usize = 256;

/// Asks `keep_going` at the `n`th item of a loop when `n` is a multiple of
/// [`CHECK_EVERY`] (pass 0 to ask at once): `Err(Cancelled)` on `false`.
pub(crate) fn check_every(
    n: usize,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<(), SurfaceError> {
    if n % CHECK_EVERY == 0 && !keep_going() {
        Err(SurfaceError::Cancelled)
    } else {
        Ok(())
    }
}

/// What makes a triangle not among the candidates an ear worth offering:
/// its score, or `None` to never offer it.
pub type EarScore<'a> = &'a dyn Fn(&[u32; 3]) -> Option<f64>;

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
    let first: Vec<bool> = scores.iter().map(|&s| s >= min_score).collect();
    select_surface_from(
        positions,
        candidates,
        scores,
        &first,
        budget,
        opts,
        None,
        &mut || true,
    )
}

/// [`select_surface`] with the first pass's candidates named by `first`
/// (one flag per candidate) rather than by a score floor: the order is the
/// score's, what may start the surface another rule's. With `ears`, hole
/// filling goes on with the ears of the boundary ([`EarScore`]).
/// `keep_going` is asked every [`CHECK_EVERY`] candidates and at each pass:
/// `false` stops the work with [`SurfaceError::Cancelled`].
#[allow(clippy::too_many_arguments)]
pub fn select_surface_from(
    positions: &[[f32; 3]],
    candidates: &[[u32; 3]],
    scores: &[f64],
    first: &[bool],
    budget: Option<usize>,
    opts: &SurfaceOptions,
    ears: Option<EarScore>,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<Vec<[u32; 3]>, SurfaceError> {
    let mut check = |n: usize| check_every(n, keep_going);
    for n in [scores.len(), first.len()] {
        if n != candidates.len() {
            return Err(SurfaceError::ScoreCountMismatch {
                candidates: candidates.len(),
                scores: n,
            });
        }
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
        .zip(first)
        .filter(|(_, &f)| f)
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
        tris,
        kept: Vec::new(),
        faces_on: HashMap::new(),
        grid: Grid {
            cell,
            cells: HashMap::new(),
            large: Vec::new(),
        },
        cos_coplanar: cos64(opts.coplanar_angle),
        scratch: Vec::new(),
        fan: alloc::vec![(0, 0); positions.len()],
    };
    let mut taken = alloc::vec![false; candidates.len()];
    for (n, &i) in order.iter().enumerate() {
        check(n)?;
        if s.kept.len() >= budget {
            break;
        }
        if first[i] {
            taken[i] = s.offer(i, 0);
        }
    }
    if opts.fill_holes {
        for _ in 0..FILL_PASSES {
            let before = s.kept.len();
            for (n, &i) in order.iter().enumerate() {
                check(n)?;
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
        if let Some(score) = ears {
            for _ in 0..EAR_PASSES {
                check(0)?;
                if s.fill_ears(positions, score, budget, opts.shrink) == 0 {
                    break;
                }
            }
        }
    }
    Ok(s.kept
        .iter()
        .map(|&i| s.tris[i].as_ref().expect("kept faces are valid").ids)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 21 x 21 grid of points on the unit square of z = 0, normals +z.
    fn square_evidence() -> Evidence {
        let mut points = Vec::new();
        for i in 0..21 {
            for j in 0..21 {
                points.push([i as f32 / 20.0, j as f32 / 20.0, 0.0]);
            }
        }
        let normals = alloc::vec![[0.0, 0.0, 2.0]; points.len()]; // any length
        Evidence::new(&points, &normals).unwrap()
    }

    #[test]
    fn evidence_favours_a_face_on_the_points() {
        let evidence = square_evidence();
        let positions = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.5, 0.0, 0.8],
        ];
        let spacing = nearest_vertices(&positions, 0).1;
        let score = evidence.face_scorer(&positions, spacing, &SurfaceOptions::default());
        let on = score(&[0, 1, 2]);
        let standing = score(&[0, 1, 4]); // off the points, its normal across theirs
        assert!(on > -0.05, "{on}");
        assert!(standing < -3.0, "{standing}");
        assert!(score(&[1, 2, 3]) > standing);
    }

    #[test]
    fn evidence_refuses_what_it_cannot_use() {
        let p = [[0.0f32; 3]; 2];
        assert!(matches!(
            Evidence::new(&p, &p[..1]),
            Err(SurfaceError::EvidenceNormals {
                points: 2,
                normals: 1
            })
        ));
        assert!(matches!(
            Evidence::new(&[], &[]),
            Err(SurfaceError::EvidencePoints)
        ));
        assert!(matches!(
            Evidence::new(&[[f32::NAN, 0.0, 0.0]], &[[0.0, 0.0, 1.0]]),
            Err(SurfaceError::EvidencePoints)
        ));
    }

    #[test]
    fn options_out_of_range_are_refused() {
        assert_eq!(SurfaceOptions::default().check(), Ok(()));
        let bad = [
            SurfaceOptions {
                min_probability: 1.0,
                ..SurfaceOptions::default()
            },
            SurfaceOptions {
                min_learned_probability: 0.0,
                ..SurfaceOptions::default()
            },
            SurfaceOptions {
                evidence_scale: -1.0,
                ..SurfaceOptions::default()
            },
            SurfaceOptions {
                neighbour_edges: MAX_NEIGHBOUR_EDGES + 1,
                ..SurfaceOptions::default()
            },
        ];
        for o in bad {
            assert!(
                matches!(o.check(), Err(SurfaceError::InvalidOption { .. })),
                "{o:?}"
            );
        }
    }

    #[test]
    fn ears_close_the_holes_that_no_candidate_fills() {
        let (pos, faces) = crate::test_shapes::icosphere();
        // every third face is no candidate: holes of one to a few faces
        let cands: Vec<[u32; 3]> = faces
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 3 != 0)
            .map(|(_, f)| *f)
            .collect();
        let scores = alloc::vec![0.0; cands.len()];
        let first = alloc::vec![true; cands.len()];
        let opts = SurfaceOptions::default();
        let select = |budget, ears: Option<EarScore>| {
            select_surface_from(
                &pos,
                &cands,
                &scores,
                &first,
                budget,
                &opts,
                ears,
                &mut || true,
            )
            .unwrap()
        };
        let without = select(None, None);
        assert_eq!(without.len(), cands.len());
        let any: EarScore = &|_| Some(0.0);
        let with = select(None, Some(any));
        assert_eq!(with.len(), faces.len(), "closed again");
        let info = crate::mesh::mesh_info(&crate::mesh::Mesh {
            positions: pos.clone(),
            faces: with,
        });
        assert!(info.watertight && info.manifold, "{info:?}");
        assert_eq!(
            select(Some(cands.len() + 3), Some(any)).len(),
            cands.len() + 3
        );
        let none: EarScore = &|_| None;
        assert_eq!(select(None, Some(none)).len(), cands.len());
    }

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
