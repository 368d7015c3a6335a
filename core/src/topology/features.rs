//! The geometric inputs of the topology predictor, computed once per mesh:
//! an exact mirror of `mesh_features` in
//! `training/nexus_training/predictor/features.py`, the features the model
//! was trained on, so that the engine can run the exported network.
//! `tests/golden/predictor_features.json` (written by the `make_golden`
//! example) proves the mirror: `core/tests/golden.rs` recomputes it here and
//! `training/tests/test_golden.py` with `mesh_features`, integers exactly and
//! floats within its tolerance.
//!
//! Every feature is expressed in a local frame of its vertex, so the
//! features do not change when the mesh is rotated or moved. The frame of
//! vertex `i` is the rows `(e1, e2, n)`: `n` is the normal of the surface
//! sample nearest to `i`, `e1` the offset to the first (nearest) other
//! vertex that is more than [`TANGENT_SHARE`] off `n`, projected onto the
//! tangent plane (the x axis, or the y axis when `n` is within 0.9 of x,
//! when no vertex is), and `e2 = n x e1`.
//!
//! For `V` vertices (cell centres) and `P` samples with normals:
//! - `neighbours` (`V x K`): the vertex itself, then its `K - 1` nearest other
//!   vertices; with fewer than `K` vertices the vertex itself fills the
//!   rest, masked out by `neighbour_mask`;
//! - `scale` (`V`): the mean distance `r` to the [`SCALE_NEIGHBOURS`] nearest
//!   other vertices, at least [`MIN_SCALE`] (1 when there are none);
//! - `pair` (`V x K x 9`): with `d = x_j - x_i`, `d / r_i` in `i`'s frame,
//!   `|d| / r_i`, then, with the sample nearest to the midpoint
//!   `(x_j + x_i) / 2` (distance `m`, normal `n_m`), `m / |d|`,
//!   `|n_m . d| / |d|` and `j`'s normal in `i`'s frame (`|d|` at least 1e-9);
//!   zero for the vertex itself (column 0) and masked columns;
//! - `surface` (`V x M x 6`): the `M` samples nearest to each vertex as
//!   `(p - x_i) / r_i` and the sample's normal, in `i`'s frame (with fewer
//!   than `M` samples the nearest repeats);
//! - `spacing`: the median of `scale` (the lower middle value for an even
//!   count, as `torch.median`), and `positions`, the input divided by it;
//! - `colour` (`V`): greedy colours in `0..COLOURS` of the symmetric
//!   neighbour graph, different for any two neighbours where it can.
//!
//! # The order of nearest neighbours
//!
//! Vertices are cell centres, so equal distances are common. Python sorts
//! the `k + 16` candidates of its k-d tree by (the `f64` distance, index);
//! here [`KdTree::nearest_k`] orders by (squared distance, index), and two
//! different squared distances that round to the same square root are then
//! put in index order too ([`TIE_SLACK`] more are asked for when such a tie
//! crosses the `k`-th), so both sides pick the same neighbours in the same
//! order. Distances are computed in `f64` from the `f32` coordinates and
//! stored as `f32`, as Python does; the other features are computed in
//! `f64` and stored as `f32` (Python computes them in `f32`: they agree to
//! about 1e-6).
//!
//! One quirk is mirrored as it is: a vertex at exactly the position of a
//! lower-numbered vertex finds that one first, and forcing itself into
//! column 0 leaves it in its row twice (the twin is lost; the repeated self
//! stays unmasked with `|d| = 1e-9`).

use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

use crate::math::sqrt64;
use crate::spatial::KdTree;

/// `K` of the trained model: the vertex itself and its 15 nearest vertices.
pub const NEIGHBOURS: usize = 16;
/// `M` of the trained model: surface samples per vertex.
pub const SURFACE: usize = 16;
/// Other vertices whose mean distance is a vertex's local spacing.
pub const SCALE_NEIGHBOURS: usize = 4;
/// Features per (vertex, neighbour) pair.
pub const PAIR_FEATURES: usize = 9;
/// The first pair features (`d / r`, `|d| / r`), which come from the
/// vertices alone.
pub const VERTEX_PAIR_FEATURES: usize = 4;
/// Features per (vertex, surface sample): offset and normal.
pub const SURFACE_FEATURES: usize = 6;
/// Colours of the neighbour graph (one-hot channels of the model).
pub const COLOURS: usize = 32;
/// A neighbour gives the frame's `e1` when its offset's tangent part is
/// longer than this share of the offset.
pub const TANGENT_SHARE: f64 = 0.1;
/// Floor of the local spacing (coincident vertices).
pub const MIN_SCALE: f32 = 1e-3;
/// Extra neighbours asked of the k-d tree to settle ties at the `k`-th, as
/// Python does.
pub const TIE_SLACK: usize = 16;
/// Most values any one output array may have (`V * K * 9` for `pair`,
/// `V * M * 6` for `surface`): 1 GiB of `f32`, far beyond any mesh the
/// predictor takes, so that no input makes this allocate without bound.
pub const MAX_FEATURE_VALUES: usize = 1 << 28;

const _: () = assert!(COLOURS <= 64, "colours are kept in a u64 bit set");

/// The predictor's inputs for one mesh; arrays are flat, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictorFeatures {
    /// `V`.
    pub vertices: usize,
    /// `K`: the vertex itself and `K - 1` neighbours per row.
    pub neighbours_per_vertex: usize,
    /// `M`: surface samples per vertex.
    pub surface_per_vertex: usize,
    /// `V x 3`: the positions divided by `spacing` (the model's `positions`).
    pub positions: Vec<f32>,
    /// `V x K`: vertex indices, the vertex itself first.
    pub neighbours: Vec<u32>,
    /// `V x K`: which `neighbours` are real (column 0 always is).
    pub neighbour_mask: Vec<bool>,
    /// `V`: the local spacing of each vertex.
    pub scale: Vec<f32>,
    /// `V x K x PAIR_FEATURES`.
    pub pair: Vec<f32>,
    /// `V x M x SURFACE_FEATURES`.
    pub surface: Vec<f32>,
    /// `V`: each below [`COLOURS`].
    pub colour: Vec<u32>,
    /// The median of `scale`.
    pub spacing: f32,
}

/// Errors of [`predictor_features`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum FeatureError {
    /// No vertex.
    NoVertices,
    /// No surface sample.
    NoPoints,
    /// Samples and normals differ in number.
    NormalCountMismatch {
        /// How many samples there are.
        points: usize,
        /// How many normals there are.
        normals: usize,
    },
    /// A coordinate of `which` (`"positions"`, `"points"` or `"normals"`)
    /// is NaN or infinite.
    NonFinite {
        /// The input at fault: `"positions"`, `"points"` or `"normals"`.
        which: &'static str,
        /// The first item of it with a NaN or infinite coordinate.
        index: usize,
    },
    /// `K` is 0 (a row holds at least the vertex itself).
    ZeroNeighbours,
    /// `M` is 0.
    ZeroSurface,
    /// More vertices or points than a `u32` index can address.
    TooManyPoints {
        /// The input at fault: `"positions"` or `"points"`.
        which: &'static str,
        /// How many items it has.
        count: usize,
    },
    /// An output array would have more than [`MAX_FEATURE_VALUES`] values.
    TooLarge {
        /// `V`, the vertex count.
        vertices: usize,
        /// `K`, the neighbours per vertex.
        neighbours: usize,
        /// `M`, the surface samples per vertex.
        surface: usize,
    },
}

impl fmt::Display for FeatureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FeatureError::NoVertices => write!(f, "predictor features need at least one vertex"),
            FeatureError::NoPoints => {
                write!(f, "predictor features need at least one surface sample")
            }
            FeatureError::NormalCountMismatch { points, normals } => write!(
                f,
                "{points} surface samples but {normals} normals (one per sample)"
            ),
            FeatureError::NonFinite { which, index } => {
                write!(f, "{which} {index} has a NaN or infinite coordinate")
            }
            FeatureError::ZeroNeighbours => {
                write!(f, "the neighbours per vertex must be at least 1")
            }
            FeatureError::ZeroSurface => {
                write!(f, "the surface samples per vertex must be at least 1")
            }
            FeatureError::TooManyPoints { which, count } => {
                write!(f, "{count} {which} exceed the u32 index range")
            }
            FeatureError::TooLarge {
                vertices,
                neighbours,
                surface,
            } => write!(
                f,
                "features of {vertices} vertices with {neighbours} neighbours and {surface} samples each exceed {MAX_FEATURE_VALUES} values"
            ),
        }
    }
}

impl core::error::Error for FeatureError {}

type V3 = [f64; 3];

fn f64s(p: [f32; 3]) -> V3 {
    p.map(f64::from)
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: V3) -> f64 {
    sqrt64(dot(a, a))
}

fn scaled(a: V3, s: f64) -> V3 {
    a.map(|x| x * s)
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A vertex's frame, rows `(e1, e2, n)`.
type Frame = [V3; 3];

/// `v` in `frame`'s coordinates, written as `f32` to `out`.
fn to_local(frame: &Frame, v: V3, out: &mut [f32]) {
    for (o, axis) in out.iter_mut().zip(frame) {
        *o = dot(*axis, v) as f32;
    }
}

/// The predictor's features of a mesh: `positions` (the vertices, cell
/// centres), `points` (surface samples) with their unit `normals`,
/// `neighbours` (`K`, the row length, the vertex itself included) and
/// `surface` (`M`, samples per vertex). The trained model takes
/// [`NEIGHBOURS`] and [`SURFACE`].
///
/// This is `mesh_features` of `training/nexus_training/predictor/features.py`,
/// mirrored (see the module doc, and the golden file that proves it).
/// `O((V K + V M) log(V + P))` time with two k-d trees.
pub fn predictor_features(
    positions: &[[f32; 3]],
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    neighbours: usize,
    surface: usize,
) -> Result<PredictorFeatures, FeatureError> {
    check(positions, points, normals, neighbours, surface)?;
    let (v, k, m) = (positions.len(), neighbours, surface);
    // Cannot fail after `check`: non-empty, finite, addressable by u32.
    let vertex_tree = KdTree::new(positions).map_err(|_| FeatureError::NoVertices)?;
    let point_tree = KdTree::new(points).map_err(|_| FeatureError::NoPoints)?;
    let mut row: Vec<(u32, f64)> = Vec::with_capacity(k.max(m) + TIE_SLACK);

    // Neighbour rows and local spacings.
    let k_real = (k - 1).min(v - 1);
    let s = SCALE_NEIGHBOURS.min(k_real);
    let mut nb = vec![0u32; v * k];
    let mut mask = vec![false; v * k];
    let mut scale = vec![1.0f32; v];
    for (i, &x) in positions.iter().enumerate() {
        nearest_sorted(&vertex_tree, x, k_real + 1, &mut row);
        let out = &mut nb[i * k..(i + 1) * k];
        for (c, o) in out.iter_mut().enumerate() {
            *o = match row.get(c) {
                Some(&(j, _)) if c <= k_real => j,
                _ => i as u32,
            };
        }
        out[0] = i as u32; // itself first, even when a twin came first
        mask[i * k..i * k + k_real + 1].fill(true);
        if s > 0 {
            // The mean of the f32 distances (Python's are f32 tensors).
            let sum: f64 = row
                .iter()
                .skip(1)
                .take(s)
                .map(|&(_, d2)| distance(d2))
                .sum();
            scale[i] = ((sum / s as f64) as f32).max(MIN_SCALE);
        }
    }

    // The samples near each vertex; the nearest one's normal is the vertex's.
    let ms = m.min(points.len());
    let mut samples = vec![0u32; v * m];
    for (i, &x) in positions.iter().enumerate() {
        nearest_sorted(&point_tree, x, ms, &mut row);
        let first = row.first().map_or(0, |r| r.0);
        for (c, o) in samples[i * m..(i + 1) * m].iter_mut().enumerate() {
            *o = row.get(c).map_or(first, |r| r.0);
        }
    }
    let vertex_normal: Vec<[f32; 3]> = (0..v).map(|i| normals[samples[i * m] as usize]).collect();

    let mut pair = vec![0.0f32; v * k * PAIR_FEATURES];
    // per (vertex, column): the sample nearest to the pair's midpoint and
    // its distance
    let mut mid_sample = vec![(0u32, 0.0f32); v * k];
    let mut surf = vec![0.0f32; v * m * SURFACE_FEATURES];
    for (i, &xi) in positions.iter().enumerate() {
        let (nb_i, mask_i) = (&nb[i * k..(i + 1) * k], &mask[i * k..(i + 1) * k]);
        let frame = local_frame(positions, i, nb_i, mask_i, vertex_normal[i]);
        let x = f64s(xi);
        let r = f64::from(scale[i]);
        for (c, out) in surf[i * m * SURFACE_FEATURES..(i + 1) * m * SURFACE_FEATURES]
            .chunks_exact_mut(SURFACE_FEATURES)
            .enumerate()
        {
            let j = samples[i * m + c] as usize;
            to_local(
                &frame,
                scaled(sub(f64s(points[j]), x), 1.0 / r),
                &mut out[..3],
            );
            to_local(&frame, f64s(normals[j]), &mut out[3..]);
        }
        let pairs = &mut pair[i * k * PAIR_FEATURES..(i + 1) * k * PAIR_FEATURES];
        // column 0 (the vertex itself) and masked columns stay zero
        for c in (1..k).filter(|&c| mask_i[c]) {
            let j = nb_i[c] as usize;
            let xj = positions[j];
            let d = sub(f64s(xj), x);
            let length = norm(d).max(1e-9);
            // The sample nearest to the midpoint, found once per pair: `j`'s
            // row, done before, has the same (bit for bit) midpoint if it
            // has `i`.
            let twin = (1..k)
                .filter(|_| j < i)
                .find(|&e| mask[j * k + e] && nb[j * k + e] == i as u32);
            let (near, md) = match twin {
                Some(e) => mid_sample[j * k + e],
                None => {
                    let mid: [f32; 3] = core::array::from_fn(|a| (xj[a] + xi[a]) / 2.0);
                    nearest_sorted(&point_tree, mid, 1, &mut row);
                    // (never empty: `mid` is finite unless the sum overflows)
                    row.first()
                        .map_or((0, f32::INFINITY), |&(p, d2)| (p, distance(d2) as f32))
                }
            };
            mid_sample[i * k + c] = (near, md);
            let md = f64::from(md);
            let mn = f64s(normals[near as usize]);
            let out = &mut pairs[c * PAIR_FEATURES..(c + 1) * PAIR_FEATURES];
            to_local(&frame, scaled(d, 1.0 / r), &mut out[..3]);
            out[3] = (length / r) as f32;
            out[4] = (md / length) as f32;
            out[5] = (dot(mn, d).abs() / length) as f32;
            to_local(&frame, f64s(vertex_normal[j]), &mut out[6..]);
        }
    }

    let colour = colour_graph(&nb, &mask, v, k);
    let mut sorted = scale.clone();
    let (_, &mut spacing, _) = sorted.select_nth_unstable_by((v - 1) / 2, f32::total_cmp);
    let positions = positions
        .iter()
        .flat_map(|p| p.map(|c| c / spacing))
        .collect();
    Ok(PredictorFeatures {
        vertices: v,
        neighbours_per_vertex: k,
        surface_per_vertex: m,
        positions,
        neighbours: nb,
        neighbour_mask: mask,
        scale,
        pair,
        surface: surf,
        colour,
        spacing,
    })
}

fn check(
    positions: &[[f32; 3]],
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    k: usize,
    m: usize,
) -> Result<(), FeatureError> {
    if k == 0 {
        return Err(FeatureError::ZeroNeighbours);
    }
    if m == 0 {
        return Err(FeatureError::ZeroSurface);
    }
    if positions.is_empty() {
        return Err(FeatureError::NoVertices);
    }
    if points.is_empty() {
        return Err(FeatureError::NoPoints);
    }
    if points.len() != normals.len() {
        return Err(FeatureError::NormalCountMismatch {
            points: points.len(),
            normals: normals.len(),
        });
    }
    for (which, data) in [("positions", positions), ("points", points)] {
        if data.len() > u32::MAX as usize {
            return Err(FeatureError::TooManyPoints {
                which,
                count: data.len(),
            });
        }
    }
    for (which, data) in [
        ("positions", positions),
        ("points", points),
        ("normals", normals),
    ] {
        if let Some(index) = data.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(FeatureError::NonFinite { which, index });
        }
    }
    let values = |per: usize, features: usize| {
        positions
            .len()
            .checked_mul(per)
            .and_then(|n| n.checked_mul(features))
    };
    let fits = |n: Option<usize>| n.is_some_and(|n| n <= MAX_FEATURE_VALUES);
    if !fits(values(k, PAIR_FEATURES)) || !fits(values(m, SURFACE_FEATURES)) {
        return Err(FeatureError::TooLarge {
            vertices: positions.len(),
            neighbours: k,
            surface: m,
        });
    }
    Ok(())
}

/// `out` = the `k` points of `tree` nearest to `q` as (index, squared
/// distance), in the order of features.py's `nearest`: by the `f64`
/// distance, ties by index. [`KdTree::nearest_k`] orders by squared
/// distance, which is the same order but for two squared distances a
/// rounding apart that share a square root: such a tie at the `k`-th is
/// settled among the `k +` [`TIE_SLACK`] nearest, the candidates Python
/// sorts. (Never for cell centres, whose squared distances are exact.)
fn nearest_sorted(tree: &KdTree, q: [f32; 3], k: usize, out: &mut Vec<(u32, f64)>) {
    out.clear();
    if k == 0 {
        return;
    }
    let n = tree.len();
    let mut found = tree.nearest_k(q, (k + 1).min(n));
    if found.len() > k && same_root(found[k - 1].1, found[k].1) {
        found = tree.nearest_k(q, (k + TIE_SLACK).min(n));
    }
    out.extend(found.into_iter().map(|(i, d2)| (i as u32, d2)));
    // Sorted by squared distance already: only neighbours with different
    // squared distances that share a root may be out of order.
    if out
        .windows(2)
        .any(|w| w[0].1 != w[1].1 && same_root(w[0].1, w[1].1))
    {
        out.sort_by(|a, b| sqrt64(a.1).total_cmp(&sqrt64(b.1)).then(a.0.cmp(&b.0)));
    }
    out.truncate(k);
}

/// Whether squared distances `a <= b` have the same rounded square root.
/// Cheap for the usual case: roots differ once `b` exceeds `a` by 2^-49 of
/// it (twice the largest relative step a root can hide).
fn same_root(a: f64, b: f64) -> bool {
    b - a < a * (1.0 / (1u64 << 49) as f64) && sqrt64(a) == sqrt64(b)
}

/// A distance as Python holds it: the `f32` of the `f64` root.
fn distance(d2: f64) -> f64 {
    f64::from(sqrt64(d2) as f32)
}

/// The frame of vertex `i` (features.py's `local_frames`): rows `e1, e2, n`.
fn local_frame(
    positions: &[[f32; 3]],
    i: usize,
    nb: &[u32],
    mask: &[bool],
    normal: [f32; 3],
) -> Frame {
    let n = f64s(normal);
    let n = scaled(n, 1.0 / norm(n).max(1e-12));
    let x = f64s(positions[i]);
    let tangent = |d: V3| sub(d, scaled(n, dot(d, n)));
    let e1 = (1..nb.len())
        .filter(|&c| mask[c])
        .map(|c| sub(f64s(positions[nb[c] as usize]), x))
        .map(|d| (tangent(d), norm(d)))
        .find(|&(t, d)| norm(t) > TANGENT_SHARE * d)
        .map(|(t, _)| t)
        // no usable neighbour (a lone vertex, or all along the normal)
        .unwrap_or_else(|| {
            tangent(if n[0].abs() < 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 1.0, 0.0]
            })
        });
    let e1 = scaled(e1, 1.0 / norm(e1).max(1e-12));
    [e1, cross(n, e1), n]
}

/// Greedy colours of the symmetric neighbour graph (`i ~ j` when `j` is in
/// `i`'s masked row or the other way round), in vertex order: the first
/// colour no coloured neighbour has, else `i % COLOURS`.
fn colour_graph(nb: &[u32], mask: &[bool], v: usize, k: usize) -> Vec<u32> {
    let edges = || {
        (0..v).flat_map(move |i| {
            (1..k)
                .filter(move |&c| mask[i * k + c])
                .map(move |c| (i, nb[i * k + c] as usize))
                .filter(|&(i, j)| i != j)
        })
    };
    // Compressed adjacency: both directions of every edge (repeats are
    // harmless).
    let mut start = vec![0usize; v + 1];
    for (i, j) in edges() {
        start[i + 1] += 1;
        start[j + 1] += 1;
    }
    for i in 0..v {
        start[i + 1] += start[i];
    }
    let mut next = start.clone();
    let mut adjacent = vec![0u32; start[v]];
    for (i, j) in edges() {
        adjacent[next[i]] = j as u32;
        next[i] += 1;
        adjacent[next[j]] = i as u32;
        next[j] += 1;
    }
    let mut colour = vec![u32::MAX; v]; // MAX: not yet coloured
    for i in 0..v {
        let mut taken = 0u64;
        for &j in &adjacent[start[i]..start[i + 1]] {
            if (colour[j as usize] as usize) < COLOURS {
                taken |= 1 << colour[j as usize];
            }
        }
        let free = (!taken).trailing_zeros() as usize;
        colour[i] = if free < COLOURS { free } else { i % COLOURS } as u32;
    }
    colour
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Vertices near the unit sphere, and random samples of it (each its
    /// own normal).
    fn sphere(rng: &mut Rng, v: usize, p: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let on_sphere = |rng: &mut Rng| loop {
            let q = [0; 3].map(|_| rng.next_normal() as f64);
            let l = norm(q);
            if l > 1e-3 {
                break q.map(|c| (c / l) as f32);
            }
        };
        let vertices = (0..v)
            .map(|_| on_sphere(rng).map(|c| c * (1.0 + 0.02 * (rng.next_f32() - 0.5))))
            .collect();
        (vertices, (0..p).map(|_| on_sphere(rng)).collect())
    }

    #[test]
    fn rejects_bad_input() {
        let x = [[0.0f32; 3]; 2];
        let f = predictor_features;
        assert_eq!(f(&[], &x, &x, 4, 4), Err(FeatureError::NoVertices));
        assert_eq!(f(&x, &[], &[], 4, 4), Err(FeatureError::NoPoints));
        assert_eq!(
            f(&x, &x, &x[..1], 4, 4),
            Err(FeatureError::NormalCountMismatch {
                points: 2,
                normals: 1
            })
        );
        assert_eq!(f(&x, &x, &x, 0, 4), Err(FeatureError::ZeroNeighbours));
        assert_eq!(f(&x, &x, &x, 4, 0), Err(FeatureError::ZeroSurface));
        let mut bad = x;
        bad[1][2] = f32::NAN;
        for (which, got) in [
            ("positions", f(&bad, &x, &x, 4, 4)),
            ("points", f(&x, &bad, &x, 4, 4)),
            ("normals", f(&x, &x, &bad, 4, 4)),
        ] {
            assert_eq!(got, Err(FeatureError::NonFinite { which, index: 1 }));
        }
        bad[1][2] = f32::NEG_INFINITY;
        assert_eq!(
            f(&bad, &x, &x, 4, 4),
            Err(FeatureError::NonFinite {
                which: "positions",
                index: 1
            })
        );
        assert!(matches!(
            f(&x, &x, &x, usize::MAX, 4),
            Err(FeatureError::TooLarge { .. })
        ));
        assert!(matches!(
            f(&x, &x, &x, 4, MAX_FEATURE_VALUES),
            Err(FeatureError::TooLarge { .. })
        ));
        // Error is the crate's
        let e: crate::Error = FeatureError::ZeroSurface.into();
        assert_eq!(
            alloc::format!("{e}"),
            "the surface samples per vertex must be at least 1"
        );
    }

    #[test]
    fn fewer_vertices_than_k_repeat_the_vertex_masked() {
        let v = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0f32, 0.0, 1.0]; 3];
        let f = predictor_features(&v, &v, &n, 16, 16).unwrap();
        assert_eq!((f.vertices, f.neighbours_per_vertex), (3, 16));
        for i in 0..3 {
            let row = &f.neighbours[i * 16..(i + 1) * 16];
            let mask = &f.neighbour_mask[i * 16..(i + 1) * 16];
            assert_eq!(row[0], i as u32);
            assert!(row[3..].iter().all(|&j| j == i as u32));
            assert_eq!(mask.iter().filter(|&&b| b).count(), 3);
            assert!(mask[..3].iter().all(|&b| b));
            // fewer samples than M: the nearest (the vertex's own) repeats
            let surf = &f.surface[i * 16 * 6..(i + 1) * 16 * 6];
            for c in 3..16 {
                assert_eq!(surf[c * 6..c * 6 + 6], surf[..6]);
            }
            assert!(surf[..3].iter().all(|&x| x == 0.0));
        }
        // masked pairs and the vertex itself are zero, the others not
        let pair = |i: usize, c: usize| &f.pair[(i * 16 + c) * 9..(i * 16 + c + 1) * 9];
        for i in 0..3 {
            assert!(pair(i, 0).iter().chain(pair(i, 5)).all(|&x| x == 0.0));
            assert!(pair(i, 1)[3] > 0.0);
        }
        // nearest from 0: 1 and 2 at distance 1, by index; from 1: 0 then 2
        assert_eq!(f.neighbours[..3], [0, 1, 2]);
        assert_eq!(f.neighbours[16..19], [1, 0, 2]);
        // scales: (1 + 1) / 2, (1 + sqrt 2) / 2, (1 + sqrt 2) / 2
        let r = (1.0 + core::f64::consts::SQRT_2) / 2.0;
        assert_eq!(f.scale, [1.0, r as f32, r as f32]);
        assert_eq!(f.spacing, r as f32);
        assert_eq!(f.positions[3], 1.0 / r as f32);
        assert!(f.pair.iter().chain(&f.surface).all(|x| x.is_finite()));
        // a triangle takes three colours
        assert_eq!(f.colour, [0, 1, 2]);
        // the frame: n = z, e1 toward the nearest neighbour (x for vertex 0)
        assert_eq!(pair(0, 1)[..4], [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(pair(0, 2)[..3], [0.0, 1.0, 0.0]);
        assert_eq!(pair(0, 1)[6..], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn one_vertex_has_unit_scale_and_no_pairs() {
        let f =
            predictor_features(&[[0.5, 0.0, 0.0]], &[[0.0; 3]], &[[1.0, 0.0, 0.0]], 4, 3).unwrap();
        assert_eq!(f.neighbours, [0; 4]);
        assert_eq!(f.neighbour_mask, [true, false, false, false]);
        assert_eq!((f.scale[0], f.spacing), (1.0, 1.0));
        assert!(f.pair.iter().all(|&x| x == 0.0));
        assert_eq!(f.colour, [0]);
        // normal x: the fallback e1 is y, e2 = x cross y = z
        assert_eq!(f.surface[..6], [0.0, 0.0, -0.5, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn neighbours_are_nearest_first_ties_by_index_and_colours_differ() {
        // a 5 x 5 x 2 block of depth-9 cell centres in a scrambled order
        let mut rng = Rng::new(11);
        let mut cells: Vec<[f32; 3]> = (0..50u32)
            .map(|c| crate::mesh::dequantize_point([c % 5 + 100, c / 5 % 5 + 300, c / 25], 9))
            .collect();
        for i in (1..cells.len()).rev() {
            cells.swap(i, rng.below(i as u64 + 1) as usize);
        }
        let normals = vec![[0.0, 0.0, 1.0]; 50];
        let f = predictor_features(&cells, &cells, &normals, 16, 8).unwrap();
        let mut ties = 0;
        for i in 0..50 {
            let row = &f.neighbours[i * 16..(i + 1) * 16];
            let dist = |j: u32| norm(sub(f64s(cells[j as usize]), f64s(cells[i])));
            let mut want: Vec<u32> = (0..50).filter(|&j| j != i as u32).collect();
            want.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
            assert_eq!(row[0], i as u32);
            assert_eq!(row[1..], want[..15], "vertex {i}");
            ties += usize::from(dist(want[14]) == dist(want[15]));
            for (c, &j) in row.iter().enumerate().skip(1) {
                assert_ne!(f.colour[i], f.colour[j as usize], "{i} {c}");
            }
        }
        assert!(ties > 10, "{ties}");
        assert!(f.colour.iter().all(|&c| (c as usize) < COLOURS));
    }

    /// Two points whose squared distances from the origin are one rounding
    /// apart (`pa`'s the smaller) but have the same `f64` root.
    const ROOT_TIE: [[f32; 3]; 2] = [
        [0.037_115_794, 0.023_888_31, 0.999_025_4],
        [0.340_914_13, 0.279_199_5, 0.897_677_66],
    ];

    #[test]
    fn distances_that_round_to_one_root_tie_by_index() {
        let [pb, pa] = ROOT_TIE;
        let x = [[0.0f32; 3], pb, pa];
        let d2 = |p: [f32; 3]| dot(f64s(p), f64s(p));
        assert!(d2(pa) < d2(pb) && sqrt64(d2(pa)) == sqrt64(d2(pb)));
        // by squared distance pa (2) comes first, by rounded distance pb (1)
        let tree = KdTree::new(&x).unwrap();
        assert_eq!(tree.nearest_k(x[0], 3)[1].0, 2);
        let mut row = Vec::new();
        nearest_sorted(&tree, x[0], 2, &mut row);
        assert_eq!(row, [(0, 0.0), (1, d2(pb))]);
        let normals = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let f = predictor_features(&x, &[pb, pa], &normals, 2, 1).unwrap();
        assert_eq!(f.neighbours[..2], [0, 1]);
        // the nearest sample of the origin is pb, whose normal is x
        assert_eq!(f.surface[3..6], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn features_do_not_change_when_the_mesh_moves() {
        let mut rng = Rng::new(5);
        let (v, p) = sphere(&mut rng, 300, 800);
        let n = p.clone();
        // a random rotation (Gram-Schmidt of normal vectors) and a shift
        let a = [0; 3].map(|_| [0; 3].map(|_| rng.next_normal() as f64));
        let e0 = scaled(a[0], 1.0 / norm(a[0]));
        let b = sub(a[1], scaled(e0, dot(a[1], e0)));
        let e1 = scaled(b, 1.0 / norm(b));
        let rot = [e0, e1, cross(e0, e1)];
        let shift = [0.3, -0.2, 0.1];
        let moved = |q: &[[f32; 3]], by: [f64; 3]| -> Vec<[f32; 3]> {
            q.iter()
                .map(|&x| core::array::from_fn(|r| (dot(rot[r], f64s(x)) + by[r]) as f32))
                .collect()
        };
        let f = predictor_features(&v, &p, &n, 16, 16).unwrap();
        let g = predictor_features(
            &moved(&v, shift),
            &moved(&p, shift),
            &moved(&n, [0.0; 3]),
            16,
            16,
        )
        .unwrap();
        assert_eq!(f.neighbours, g.neighbours);
        assert_eq!(f.neighbour_mask, g.neighbour_mask);
        assert_eq!(f.colour, g.colour);
        let close = |a: &[f32], b: &[f32], tol: f32| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs()))
        };
        assert!(close(&f.scale, &g.scale, 1e-5));
        assert!(close(&f.pair, &g.pair, 1e-4));
        assert!(close(&f.surface, &g.surface, 1e-4));
        // and they say something: on a sphere n is nearly the radial
        // direction, so a neighbour's offset lies below the tangent plane
        let below = (0..300 * 16)
            .filter(|&c| c % 16 != 0)
            .filter(|&c| f.pair[c * 9 + 2] < 0.02)
            .count();
        assert!(below > 300 * 15 * 9 / 10, "{below}");
    }
}
