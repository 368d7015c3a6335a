//! Evaluation metrics (DESIGN.md section 5): Chamfer and Hausdorff distance
//! between point sets, edge Chamfer distance, normal consistency, and the
//! paper's whole protocol in [`evaluate_meshes`]; and the topology scores, a
//! decoded [`Topology`] against a mesh's ([`mesh_topology`],
//! [`compare_topology`]).
//!
//! Distances are Euclidean, not squared, and accumulate in f64. Nearest
//! neighbours come from a [`KdTree`], so Chamfer distance of `N` and `M`
//! points costs `O((N + M) log(N + M))`.
//!
//! Untrusted input: every entry point checks for empty sets and NaN or
//! infinite coordinates and returns `Err`; nothing panics on user data.

use alloc::vec::Vec;
use core::fmt;

use crate::math;
use crate::mesh::{weld_by_position, Mesh, MeshError, Normalization};
use crate::rng::Rng;
use crate::sample::{face_normal, sample_edges, sample_surface, SampleError};
use crate::spatial::KdTree;

/// Errors of the metrics.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum MetricsError {
    /// A point set is empty (`which` names it: "first", "second", "input").
    EmptyPoints {
        /// Which point set.
        which: &'static str,
    },
    /// A point has a NaN or infinite coordinate.
    NonFinite {
        /// Which point set, named as for `EmptyPoints`.
        which: &'static str,
        /// The first such point.
        index: usize,
    },
    /// More points than a `u32` index can address.
    TooManyPoints(usize),
    /// A mesh failed validation or normalization.
    Mesh {
        /// Which mesh: `"predicted"`, `"ground-truth"` or `"input"`.
        which: &'static str,
        /// Why it failed.
        error: MeshError,
    },
    /// Sampling a mesh's surface or edges failed (no faces, zero area, ...).
    Sample {
        /// Which mesh: `"predicted"` or `"ground-truth"`.
        which: &'static str,
        /// Why it failed.
        error: SampleError,
    },
    /// No two positive-area faces share an edge, so normal consistency (a
    /// mean over such pairs) is undefined.
    NoAdjacentFaces,
    /// `EvalOptions::samples` is zero.
    ZeroSamples,
    /// `EvalOptions::samples` is above [`MAX_EVAL_SAMPLES`].
    TooManySamples {
        /// The samples asked for.
        samples: usize,
        /// [`MAX_EVAL_SAMPLES`].
        limit: usize,
    },
}

/// Most points [`evaluate_meshes`] samples per surface: 200 times the
/// paper's 50,000, so a typo cannot run for minutes.
pub const MAX_EVAL_SAMPLES: usize = 10_000_000;

impl fmt::Display for MetricsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MetricsError::EmptyPoints { which } => write!(f, "the {which} point set is empty"),
            MetricsError::NonFinite { which, index } => write!(
                f,
                "point {index} of the {which} point set has a NaN or infinite coordinate"
            ),
            MetricsError::TooManyPoints(n) => write!(f, "{n} points exceed the u32 index range"),
            MetricsError::Mesh { which, error } => write!(f, "{which} mesh: {error}"),
            MetricsError::Sample { which, error } => write!(f, "{which} mesh: {error}"),
            MetricsError::NoAdjacentFaces => f.write_str(
                "normal consistency is undefined: no two positive-area faces share an edge",
            ),
            MetricsError::ZeroSamples => f.write_str("the number of evaluation samples is zero"),
            MetricsError::TooManySamples { samples, limit } => write!(
                f,
                "{samples} evaluation samples is above the limit of {limit}"
            ),
        }
    }
}

impl core::error::Error for MetricsError {}

/// Chamfer and Hausdorff distance between two point sets, with the directed
/// terms they are made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamferStats {
    /// `(mean_ab + mean_ba) / 2`.
    pub chamfer: f64,
    /// `max(max_ab, max_ba)`.
    pub hausdorff: f64,
    /// Mean over `a` of the distance to the nearest `b`.
    pub mean_ab: f64,
    /// Mean over `b` of the distance to the nearest `a`.
    pub mean_ba: f64,
    /// Largest distance from an `a` to its nearest `b`.
    pub max_ab: f64,
    /// Largest distance from a `b` to its nearest `a`.
    pub max_ba: f64,
}

/// Mean and maximum over `from` of the Euclidean distance to the nearest point of `to`.
fn directed(from: &[[f32; 3]], to: &KdTree) -> (f64, f64) {
    let (sum, max) = from.iter().fold((0.0, 0.0f64), |(sum, max), &p| {
        let d = math::sqrt64(to.nearest(p).1);
        (sum + d, max.max(d))
    });
    (sum / from.len() as f64, max)
}

/// Chamfer distance `(mean_a min_b |a - b| + mean_b min_a |b - a|) / 2` and
/// Hausdorff distance (the larger directed maximum), Euclidean, not squared.
pub fn chamfer_distance(a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<ChamferStats, MetricsError> {
    let tree_a = KdTree::named(a, "first")?;
    let tree_b = KdTree::named(b, "second")?;
    let (mean_ab, max_ab) = directed(a, &tree_b);
    let (mean_ba, max_ba) = directed(b, &tree_a);
    Ok(ChamferStats {
        chamfer: 0.5 * (mean_ab + mean_ba),
        hausdorff: max_ab.max(max_ba),
        mean_ab,
        mean_ba,
        max_ab,
        max_ba,
    })
}

/// Normal consistency: the mean over pairs of faces sharing an edge of
/// `1 - n1 . n2`, with unit face normals from the stored winding. Range
/// `[0, 2]`; 0 for a flat, consistently wound surface.
///
/// Adjacency is by vertex index (weld first to join by position). Zero-area
/// faces are skipped. A non-manifold edge with `k` faces contributes all
/// `k (k - 1) / 2` pairs among them (summed in `O(k)`). A mesh without any
/// adjacent pair returns [`MetricsError::NoAdjacentFaces`]: an empty mean
/// has no value, and 0 would score a triangle soup as perfect.
pub fn normal_consistency(mesh: &Mesh) -> Result<f64, MetricsError> {
    mesh.validate().map_err(|error| MetricsError::Mesh {
        which: "input",
        error,
    })?;
    let mut normals = Vec::new();
    // (edge key, normal slot) for the three edges of every positive-area face.
    let mut edges: Vec<(u64, usize)> = Vec::new();
    for f in &mesh.faces {
        let [p, q, r] = f.map(|i| mesh.positions[i as usize]);
        // Zero area covers repeated indices, so every edge has two ends.
        let Some((n, _)) = face_normal(p, q, r) else {
            continue;
        };
        let slot = normals.len();
        normals.push(n);
        for (u, v) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            edges.push(((u.min(v) as u64) << 32 | u.max(v) as u64, slot));
        }
    }
    edges.sort_unstable_by_key(|e| e.0);
    let mut pairs = 0.0f64;
    let mut total = 0.0f64;
    for group in edges.chunk_by(|a, b| a.0 == b.0) {
        let k = group.len() as f64;
        // sum_{i<j} n_i . n_j = (|sum n|^2 - sum |n|^2) / 2.
        let mut s = [0.0f64; 3];
        let mut sq = 0.0;
        for &(_, slot) in group {
            let n = normals[slot];
            for c in 0..3 {
                s[c] += n[c];
            }
            sq += n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
        }
        let dots = 0.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2] - sq);
        let count = 0.5 * k * (k - 1.0);
        pairs += count;
        total += count - dots;
    }
    if pairs == 0.0 {
        return Err(MetricsError::NoAdjacentFaces);
    }
    Ok(total / pairs)
}

/// Settings of [`evaluate_meshes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Points sampled on each surface, and on each mesh's edges (paper: 50,000).
    pub samples: usize,
    /// Seed of the sampling; the same seed gives the same report.
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            samples: 50_000,
            seed: 0,
        }
    }
}

/// The metrics of one predicted mesh against its ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalReport {
    /// Chamfer distance of surface samples.
    pub cd: f64,
    /// Hausdorff distance of surface samples.
    pub hd: f64,
    /// Chamfer distance of edge samples.
    pub ecd: f64,
    /// Normal consistency of the predicted mesh; `None` when no two of its
    /// faces share an edge (a triangle soup still has CD, HD and ECD).
    pub nc: Option<f64>,
}

/// XORed into the seed for the ground truth's stream, so the two meshes
/// never share samples (a mesh against itself scores the sampling noise).
pub const TRUTH_STREAM: u64 = 0x7275_7468_5f73_6565;

/// The points [`evaluate_meshes`] draws on one normalized mesh.
struct EvalSamples {
    surface: Vec<[f32; 3]>,
    edges: Vec<[f32; 3]>,
}

/// Surface and edge samples of one normalized mesh, drawn from `rng` in that order.
fn sample_for_eval(
    mesh: &Mesh,
    samples: usize,
    rng: &mut Rng,
    which: &'static str,
) -> Result<EvalSamples, MetricsError> {
    let wrap = |error| MetricsError::Sample { which, error };
    let surface = sample_surface(mesh, samples, rng).map_err(wrap)?.points;
    let welded = weld_by_position(mesh);
    let edges = mesh_topology(&welded.faces).edges;
    let on_edges = sample_edges(&welded.positions, &edges, samples, rng).map_err(wrap)?;
    Ok(EvalSamples {
        surface,
        edges: on_edges,
    })
}

/// `m` normalized by the bounding box of the vertices its faces use: the
/// surface is what is measured, so a vertex no face uses does not shrink it
/// (a mesh without faces: by all its vertices).
fn normalized_surface(m: &Mesh) -> Result<Mesh, MeshError> {
    m.validate()?;
    let mut used = alloc::vec![false; m.positions.len()];
    for &i in m.faces.iter().flatten() {
        used[i as usize] = true;
    }
    let surface: Vec<[f32; 3]> = m
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(p, _)| *p)
        .collect();
    let n = Normalization::of(if surface.is_empty() {
        &m.positions
    } else {
        &surface
    })?;
    Ok(Mesh {
        positions: m.positions.iter().map(|&p| n.apply(p)).collect(),
        faces: m.faces.clone(),
    })
}

/// The paper's evaluation of `pred` against `truth` (DESIGN.md section 5).
///
/// Each mesh is normalized on its own (the bounding-box centre of the
/// vertices its faces use to the origin, its longest side spanning
/// `[-1, 1]`); `samples` points are drawn by area on
/// each surface for CD and HD, and `samples` points by length on each mesh's
/// unique edges (after welding by position) for ECD; NC is that of the
/// normalized `pred`. `pred` draws from `Rng::new(seed)` and `truth` from
/// `Rng::new(seed ^ `[`TRUTH_STREAM`]`)`, surface samples first, then edges.
pub fn evaluate_meshes(
    pred: &Mesh,
    truth: &Mesh,
    opts: &EvalOptions,
) -> Result<EvalReport, MetricsError> {
    if opts.samples == 0 {
        return Err(MetricsError::ZeroSamples);
    }
    if opts.samples > MAX_EVAL_SAMPLES {
        return Err(MetricsError::TooManySamples {
            samples: opts.samples,
            limit: MAX_EVAL_SAMPLES,
        });
    }
    let normalize = |m: &Mesh, which| {
        normalized_surface(m).map_err(|error| MetricsError::Mesh { which, error })
    };
    let pred = normalize(pred, "predicted")?;
    let truth = normalize(truth, "ground-truth")?;
    let p = sample_for_eval(&pred, opts.samples, &mut Rng::new(opts.seed), "predicted")?;
    let t = sample_for_eval(
        &truth,
        opts.samples,
        &mut Rng::new(opts.seed ^ TRUTH_STREAM),
        "ground-truth",
    )?;
    let surface = chamfer_distance(&p.surface, &t.surface)?;
    let edges = chamfer_distance(&p.edges, &t.edges)?;
    Ok(EvalReport {
        cd: surface.chamfer,
        hd: surface.hausdorff,
        ecd: edges.chamfer,
        nc: match normal_consistency(&pred) {
            Ok(nc) => Some(nc),
            Err(MetricsError::NoAdjacentFaces) => None,
            Err(e) => return Err(e),
        },
    })
}

/// A mesh's connectivity: canonical edges `[i, j]` with `i < j` and faces
/// `[i, j, k]`, each list sorted lexicographically. Decoded faces are sorted
/// with `i < j < k` (no winding yet: see [`crate::orient`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Topology {
    /// Canonical edges `[i, j]`, `i < j`, sorted.
    pub edges: Vec<[u32; 2]>,
    /// Faces, sorted; a decoded face also has `i < j < k`.
    pub faces: Vec<[u32; 3]>,
}

/// Precision, recall and F1 of one predicted set against the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// The share of predicted elements that are in the truth.
    pub precision: f64,
    /// The share of true elements that were predicted.
    pub recall: f64,
    /// The harmonic mean of precision and recall (0 when both are).
    pub f1: f64,
}

/// Edge and face [`Scores`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopologyScores {
    /// Of the canonical edges.
    pub edge: Scores,
    /// Of the faces, winding ignored.
    pub face: Scores,
}

/// The three edges of a face `[i, j, k]`: `[i, j]`, `[j, k]`, `[i, k]`
/// (canonical, `i < j`, when the face is sorted).
pub(crate) fn face_edges(f: &[u32; 3]) -> [[u32; 2]; 3] {
    [[f[0], f[1]], [f[1], f[2]], [f[0], f[2]]]
}

/// A face's canonical key (sorted indices), `None` if degenerate.
fn canonical_face(f: [u32; 3]) -> Option<[u32; 3]> {
    let mut k = f;
    k.sort_unstable();
    (k[0] != k[1] && k[1] != k[2]).then_some(k)
}

fn canonical_faces(faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut out: Vec<[u32; 3]> = faces.iter().filter_map(|&f| canonical_face(f)).collect();
    out.sort_unstable();
    out.dedup();
    out
}

fn canonical_edges(edges: &[[u32; 2]]) -> Vec<[u32; 2]> {
    let mut out: Vec<[u32; 2]> = edges
        .iter()
        .filter(|e| e[0] != e[1])
        .map(|e| [e[0].min(e[1]), e[0].max(e[1])])
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The canonical topology of a face list: its unique faces (sorted indices,
/// any winding, degenerate faces dropped) and the unique edges of those
/// faces.
pub fn mesh_topology(faces: &[[u32; 3]]) -> Topology {
    let faces = canonical_faces(faces);
    let mut edges: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
    edges.sort_unstable();
    edges.dedup();
    Topology { edges, faces }
}

/// Size of the intersection of two sorted, deduplicated lists.
fn intersection_len<T: Ord>(a: &[T], b: &[T]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            core::cmp::Ordering::Less => i += 1,
            core::cmp::Ordering::Greater => j += 1,
            core::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

fn scores(hits: usize, pred: usize, truth: usize) -> Scores {
    if pred == 0 && truth == 0 {
        return Scores {
            precision: 1.0,
            recall: 1.0,
            f1: 1.0,
        };
    }
    let ratio = |n: usize, d: usize| if d == 0 { 0.0 } else { n as f64 / d as f64 };
    let (precision, recall) = (ratio(hits, pred), ratio(hits, truth));
    let f1 = if precision + recall == 0.0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    };
    Scores {
        precision,
        recall,
        f1,
    }
}

/// Edge and face precision, recall and F1 of `pred` against `truth`, as sets
/// of canonical edges and faces (index order and winding ignored, duplicates
/// and degenerate entries dropped), over the same vertex indices.
///
/// Empty sets: two empty sets match perfectly (all scores 1). Otherwise a
/// ratio with an empty denominator is 0, so an empty prediction of a
/// non-empty truth, or any prediction of an empty truth, scores 0.
pub fn compare_topology(pred: &Topology, truth: &Topology) -> TopologyScores {
    let (pe, te) = (canonical_edges(&pred.edges), canonical_edges(&truth.edges));
    let (pf, tf) = (canonical_faces(&pred.faces), canonical_faces(&truth.faces));
    TopologyScores {
        edge: scores(intersection_len(&pe, &te), pe.len(), te.len()),
        face: scores(intersection_len(&pf, &tf), pf.len(), tf.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::spatial::tests::{brute_nearest, point};
    use alloc::vec;
    use proptest::prelude::*;

    fn brute_chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> (f64, f64) {
        let dir = |x: &[[f32; 3]], y: &[[f32; 3]]| {
            let d: Vec<f64> = x.iter().map(|&p| brute_nearest(y, p).sqrt()).collect();
            (
                d.iter().sum::<f64>() / d.len() as f64,
                d.iter().cloned().fold(0.0, f64::max),
            )
        };
        let (m1, x1) = dir(a, b);
        let (m2, x2) = dir(b, a);
        ((m1 + m2) / 2.0, x1.max(x2))
    }

    proptest! {
        #[test]
        fn chamfer_matches_brute_force(
            a in proptest::collection::vec(point(), 1..100),
            b in proptest::collection::vec(point(), 1..100),
        ) {
            let s = chamfer_distance(&a, &b).unwrap();
            let (cd, hd) = brute_chamfer(&a, &b);
            prop_assert!((s.chamfer - cd).abs() <= 1e-12 * (1.0 + cd));
            prop_assert_eq!(s.hausdorff, hd);
            prop_assert_eq!(s, chamfer_distance(&a, &b).unwrap());
            let swapped = chamfer_distance(&b, &a).unwrap();
            prop_assert_eq!((swapped.mean_ab, swapped.max_ab), (s.mean_ba, s.max_ba));
        }
    }

    #[test]
    fn chamfer_of_a_set_with_itself_is_zero() {
        let mut rng = Rng::new(4);
        let a: Vec<[f32; 3]> = (0..2000)
            .map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()])
            .collect();
        let s = chamfer_distance(&a, &a).unwrap();
        assert_eq!((s.chamfer, s.hausdorff), (0.0, 0.0));
    }

    #[test]
    fn chamfer_of_a_shifted_grid_is_the_shift() {
        // A unit grid shifted by 0.25 along x: every point's nearest neighbour
        // in the other set is its own image (0.25 away; the next is 0.75).
        let a: Vec<[f32; 3]> = (0..1000)
            .map(|i| [(i % 10) as f32, (i / 10 % 10) as f32, (i / 100) as f32])
            .collect();
        let b: Vec<[f32; 3]> = a.iter().map(|p| [p[0] + 0.25, p[1], p[2]]).collect();
        let s = chamfer_distance(&a, &b).unwrap();
        for v in [
            s.chamfer,
            s.hausdorff,
            s.mean_ab,
            s.mean_ba,
            s.max_ab,
            s.max_ba,
        ] {
            assert!((v - 0.25).abs() < 1e-12, "{s:?}");
        }
    }

    #[test]
    fn hausdorff_of_a_known_configuration() {
        // a -> b: all 0. b -> a: 0, 0 and 4 (the outlier at x = 5).
        let a = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let b = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0]];
        let s = chamfer_distance(&a, &b).unwrap();
        assert_eq!((s.mean_ab, s.max_ab, s.max_ba), (0.0, 0.0, 4.0));
        assert!((s.mean_ba - 4.0 / 3.0).abs() < 1e-15);
        assert!((s.chamfer - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(s.hausdorff, 4.0);
    }

    #[test]
    fn chamfer_rejects_empty_and_non_finite_sets() {
        let p = [[0.0f32; 3]];
        assert_eq!(
            chamfer_distance(&[], &p),
            Err(MetricsError::EmptyPoints { which: "first" })
        );
        assert_eq!(
            chamfer_distance(&p, &[]),
            Err(MetricsError::EmptyPoints { which: "second" })
        );
        assert_eq!(
            chamfer_distance(&p, &[[0.0; 3], [0.0, f32::NAN, 0.0]]),
            Err(MetricsError::NonFinite {
                which: "second",
                index: 1
            })
        );
        assert!(matches!(
            KdTree::new(&[[f32::NEG_INFINITY, 0.0, 0.0]]),
            Err(MetricsError::NonFinite { index: 0, .. })
        ));
    }

    /// An `n x n` grid of unit squares in the z = 0 plane, two triangles each,
    /// wound counter-clockwise seen from +z.
    fn grid(n: u32) -> Mesh {
        let positions = (0..=n)
            .flat_map(|y| (0..=n).map(move |x| [x as f32, y as f32, 0.0]))
            .collect();
        let at = |x: u32, y: u32| y * (n + 1) + x;
        let faces = (0..n)
            .flat_map(|y| (0..n).map(move |x| (x, y)))
            .flat_map(|(x, y)| {
                [
                    [at(x, y), at(x + 1, y), at(x + 1, y + 1)],
                    [at(x, y), at(x + 1, y + 1), at(x, y + 1)],
                ]
            })
            .collect();
        Mesh::new(positions, faces).unwrap()
    }

    /// The cube `[-1, 1]^3`, 12 triangles wound outward.
    fn cube() -> Mesh {
        let positions = (0..8)
            .map(|i| {
                [
                    (i >> 2) as f32 * 2.0 - 1.0,
                    ((i >> 1) & 1) as f32 * 2.0 - 1.0,
                    (i & 1) as f32 * 2.0 - 1.0,
                ]
            })
            .collect();
        let faces = vec![
            [0, 1, 3],
            [0, 3, 2], // x = -1
            [4, 6, 7],
            [4, 7, 5], // x = +1
            [0, 4, 5],
            [0, 5, 1], // y = -1
            [2, 3, 7],
            [2, 7, 6], // y = +1
            [0, 2, 6],
            [0, 6, 4], // z = -1
            [1, 5, 7],
            [1, 7, 3], // z = +1
        ];
        Mesh::new(positions, faces).unwrap()
    }

    #[test]
    fn cube_fixture_is_wound_outward() {
        let m = cube();
        for f in &m.faces {
            let [p, q, r] = f.map(|i| m.positions[i as usize]);
            let (n, _) = face_normal(p, q, r).unwrap();
            let c: [f64; 3] = core::array::from_fn(|k| (p[k] + q[k] + r[k]) as f64 / 3.0);
            assert!(n[0] * c[0] + n[1] * c[1] + n[2] * c[2] > 0.5, "{f:?}");
        }
    }

    #[test]
    fn normal_consistency_of_flat_grid_is_zero() {
        let mut m = grid(6);
        assert!(normal_consistency(&m).unwrap().abs() < 1e-12);
        // A zero-area face over existing edges changes nothing.
        m.faces.push([0, 1, 2]);
        m.faces.push([0, 0, 1]);
        assert!(normal_consistency(&m).unwrap().abs() < 1e-12);
    }

    #[test]
    fn normal_consistency_of_cube_with_a_flipped_triangle() {
        // 18 adjacent pairs: 12 cube edges between perpendicular faces (cost 1)
        // and 6 square diagonals between coplanar triangles (cost 0): 12/18.
        let mut m = cube();
        assert!((normal_consistency(&m).unwrap() - 12.0 / 18.0).abs() < 1e-12);
        // Flipping one triangle turns its diagonal pair opposite (cost 2);
        // its cube edges stay perpendicular: (12 + 2) / 18.
        m.faces[0] = [0, 3, 1];
        assert!((normal_consistency(&m).unwrap() - 14.0 / 18.0).abs() < 1e-12);
    }

    #[test]
    fn normal_consistency_counts_all_pairs_on_a_non_manifold_edge() {
        // Three fins on the x axis with normals +z, -y and -z: pairs cost
        // 1 (+z,-y), 2 (+z,-z) and 1 (-y,-z), a mean of 4/3.
        let m = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, -1.0, 0.0],
            ],
            vec![[0, 1, 2], [0, 1, 3], [0, 1, 4]],
        )
        .unwrap();
        assert!((normal_consistency(&m).unwrap() - 4.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn normal_consistency_rejects_meshes_without_adjacent_faces() {
        let soup = Mesh::new(
            vec![
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [5.0, 0.0, 0.0],
                [6.0, 0.0, 0.0],
                [5.0, 1.0, 0.0],
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        )
        .unwrap();
        assert_eq!(
            normal_consistency(&soup),
            Err(MetricsError::NoAdjacentFaces)
        );
        // ... yet it has a surface to compare: NC is reported as undefined
        let r = evaluate_meshes(
            &soup,
            &soup,
            &EvalOptions {
                samples: 500,
                seed: 1,
            },
        )
        .unwrap();
        assert_eq!(r.nc, None);
        assert!(r.cd > 0.0 && r.cd < 0.2, "{r:?}");
        // Its only neighbour has zero area.
        let flat = Mesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]],
            vec![[0, 1, 2], [0, 1, 3]],
        )
        .unwrap();
        assert_eq!(
            normal_consistency(&flat),
            Err(MetricsError::NoAdjacentFaces)
        );
        assert_eq!(
            normal_consistency(&Mesh::default()),
            Err(MetricsError::Mesh {
                which: "input",
                error: MeshError::Empty
            })
        );
    }

    fn eval(samples: usize) -> EvalOptions {
        EvalOptions { samples, seed: 1 }
    }

    #[test]
    fn evaluate_a_mesh_against_itself_and_a_similar_copy() {
        let m = cube();
        let r = evaluate_meshes(&m, &m, &eval(4000)).unwrap();
        // Independent samples of 4000 points on area 24: the mean
        // nearest-neighbour distance of a uniform 2D process of density
        // rho is 1 / (2 sqrt rho) ~ 0.039, so CD is a few hundredths.
        assert!(r.cd > 0.0 && r.cd < 0.06, "{r:?}");
        assert!(r.hd < 0.3, "{r:?}");
        // Edges: 4000 points on 18 edges of total length 24 + 6 * 2 sqrt 2.
        assert!(r.ecd > 0.0 && r.ecd < 0.02, "{r:?}");
        assert!((r.nc.unwrap() - 12.0 / 18.0).abs() < 1e-12);
        // Scaling by 4 and shifting by dyadic amounts normalizes back
        // exactly, so the report is the same to the bit.
        let moved = Mesh {
            positions: m
                .positions
                .iter()
                .map(|p| [p[0] * 4.0 + 8.0, p[1] * 4.0 - 16.0, p[2] * 4.0 + 0.5])
                .collect(),
            faces: m.faces.clone(),
        };
        assert_eq!(evaluate_meshes(&moved, &m, &eval(4000)).unwrap(), r);
        // A flat box is far from the cube after normalization.
        let flat = Mesh {
            positions: m
                .positions
                .iter()
                .map(|p| [p[0], p[1], p[2] * 0.25])
                .collect(),
            faces: m.faces.clone(),
        };
        let far = evaluate_meshes(&flat, &m, &eval(4000)).unwrap();
        assert!(far.cd > 0.2 && far.hd > 0.7 && far.ecd > 0.2, "{far:?}");
        assert_ne!(
            evaluate_meshes(
                &m,
                &m,
                &EvalOptions {
                    samples: 4000,
                    seed: 2
                }
            )
            .unwrap(),
            r
        );
    }

    #[test]
    fn a_vertex_no_face_uses_does_not_change_the_scores() {
        let m = cube();
        let r = evaluate_meshes(&m, &m, &eval(4000)).unwrap();
        let mut stray = m.clone();
        stray.positions.push([10.0, -30.0, 5.0]);
        assert_eq!(evaluate_meshes(&stray, &m, &eval(4000)).unwrap(), r);
        assert_eq!(evaluate_meshes(&m, &stray, &eval(4000)).unwrap(), r);
    }

    #[test]
    fn evaluate_rejects_bad_meshes_and_options() {
        let m = cube();
        assert_eq!(
            evaluate_meshes(&m, &m, &eval(0)),
            Err(MetricsError::ZeroSamples)
        );
        let points = Mesh::new(vec![[0.0; 3]; 3], vec![]).unwrap();
        assert_eq!(
            evaluate_meshes(&points, &m, &eval(10)),
            Err(MetricsError::Sample {
                which: "predicted",
                error: SampleError::NoFaces
            })
        );
        let nan = Mesh {
            positions: vec![[f32::NAN; 3]],
            faces: vec![],
        };
        assert_eq!(
            evaluate_meshes(&m, &nan, &eval(10)),
            Err(MetricsError::Mesh {
                which: "ground-truth",
                error: MeshError::NonFinite { vertex: 0 }
            })
        );
    }

    #[test]
    fn mesh_topology_canonicalizes() {
        let faces = [[2, 1, 0], [0, 1, 2], [1, 3, 2], [4, 4, 5], [3, 1, 2]];
        let t = mesh_topology(&faces);
        assert_eq!(t.faces, [[0, 1, 2], [1, 2, 3]]);
        assert_eq!(t.edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]);
    }

    #[test]
    fn scores_by_hand() {
        let truth = Topology {
            edges: alloc::vec![[0, 1], [1, 2], [0, 2], [2, 3]],
            faces: alloc::vec![[0, 1, 2], [1, 2, 3]],
        };
        // 2 of 3 predicted edges right (one reversed), 1 of 1 face (wound
        // differently).
        let pred = Topology {
            edges: alloc::vec![[1, 0], [2, 1], [3, 0], [3, 0]],
            faces: alloc::vec![[2, 1, 0]],
        };
        let s = compare_topology(&pred, &truth);
        assert_eq!((s.edge.precision, s.edge.recall), (2.0 / 3.0, 0.5));
        assert!((s.edge.f1 - 4.0 / 7.0).abs() < 1e-12);
        assert_eq!((s.face.precision, s.face.recall), (1.0, 0.5));
        assert!((s.face.f1 - 2.0 / 3.0).abs() < 1e-12);
        let empty = Topology::default();
        let one = |x: f64| Scores {
            precision: x,
            recall: x,
            f1: x,
        };
        assert_eq!(compare_topology(&empty, &empty).edge, one(1.0));
        assert_eq!(compare_topology(&empty, &truth).face, one(0.0));
        assert_eq!(compare_topology(&truth, &empty).edge, one(0.0));
    }
}
