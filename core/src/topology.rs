//! Topology decoding: per-vertex spacetime embeddings to edges and faces
//! (paper, "Topology Generation", Inference; DESIGN.md section 3 "Decoding").
//!
//! - Edges ([`decode_edges`]): every pair `i < j` whose 1st order interval
//!   ([`edge_interval`]) is positive, computed tile by tile as a matrix
//!   product with `d(u,v) = n_u + n_v - 2 z_u^T J z_v`, `n = |s|^2 - |t|^2`,
//!   `J = diag(I, -I)`. Only upper-triangle tiles are visited and memory stays
//!   `O(V * width)` plus the edges found; no `V x V` matrix exists.
//! - Faces ([`decode_faces`]): the triangles of the sparse edge graph
//!   (degree-ordered forward algorithm) with a positive 2nd order interval
//!   ([`face_interval`]).
//! - [`decode_topology`] runs both, then the options of [`DecodeOptions`]:
//!   a face budget, a cap of faces per edge, and faces by probability
//!   (`σ(face) Π σ(edge)` above a minimum, with the pairs above that
//!   probability as the candidate edges).
//! - [`mesh_topology`] is the inverse direction (a mesh's edges and faces),
//!   and [`compare_topology`] scores a decoded topology against it.
//!
//! # Numerics of the matrix-product identity
//!
//! `n_u + n_v - 2 z_u^T J z_v` equals the direct formula exactly in real
//! arithmetic, but in `f32` it cancels: its error grows with
//! `|z_u|^2 + |z_v|^2` rather than with the (possibly much smaller)
//! difference `z_u - z_v`. The decoder therefore carries a rigorous (and
//! generous) error bound `b_u + b_v`, `b_u = (4 width + 64) eps (|z_u|^2 +
//! f32::MIN_POSITIVE)`: a pair whose product-form value is within the bound
//! of 0 is recomputed with the direct formula. The decoded edge set is thus
//! exactly `{ (i, j) : i < j, edge_interval(z_i, z_j) > 0 }`, and the fast
//! path costs nothing extra on pairs clearly away from 0.
//!
//! # Untrusted input
//!
//! Embeddings and edge lists may come from anywhere (a network, a file).
//! Every length, width and index is checked and reported as a
//! [`TopologyError`]; NaN and infinite values are rejected with the vertex
//! index. Edge embeddings whose squared norm exceeds `f32::MAX / 4` are
//! rejected too ([`TopologyError::EmbeddingTooLarge`]), since their interval
//! overflows. Output sizes are capped by [`DecodeOptions`], so a hostile
//! embedding cannot make the decoder allocate without bound. Face decoding
//! runs in `O(E^1.5)` time for `E` edges, itself capped by `max_edges`.

use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

use crate::interval::{edge_interval, face_interval};
use crate::math::log_sigmoid64;
use crate::surface::{
    nearest_vertices, select_surface_from, EarScore, Evidence, SurfaceError, SurfaceOptions,
};

/// Default cap on decoded edges: 8 Mi pairs (64 MiB as `[u32; 2]`), far more
/// than an artist mesh has (a 100k-vertex mesh has about 300k edges).
pub const DEFAULT_MAX_EDGES: usize = 8 << 20;
/// Default cap on decoded faces: 8 Mi triangles (96 MiB as `[u32; 3]`).
pub const DEFAULT_MAX_FACES: usize = 8 << 20;
/// Default cap on the steps of the triangle search: 256 Mi, about a second;
/// a 100k-vertex artist mesh takes a few million, a 4,000-vertex clique
/// (every pair an edge) 10^10.
pub const DEFAULT_MAX_TRIANGLE_STEPS: u64 = 256 << 20;
/// Default tile: 128 rows by 128 columns, whose panels (with `width = 32`,
/// 16 KiB each) stay in L1.
pub const DEFAULT_TILE: usize = 128;
/// The largest tile honoured; larger requests are clamped.
pub const MAX_TILE: usize = 1 << 16;

/// Rows of a register micro-tile.
const MR: usize = 4;
/// Columns of a register micro-tile (two SSE or one AVX vector).
const NR: usize = 8;

/// Errors of topology decoding.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum TopologyError {
    /// The embedding width is zero or odd (it must split into `[s, t]`).
    InvalidWidth(usize),
    /// The data length is not a multiple of the width.
    LengthNotMultiple { len: usize, width: usize },
    /// Edge and face embeddings describe different numbers of vertices.
    VertexCountMismatch { edge: usize, face: usize },
    /// A value is NaN or infinite.
    NonFinite { vertex: usize, channel: usize },
    /// An edge embedding is so large that its squared norm overflows.
    EmbeddingTooLarge { vertex: usize },
    /// More vertices than a `u32` index can address.
    TooManyVertices(usize),
    /// An edge refers to a vertex that does not exist.
    EdgeIndexOutOfRange {
        edge: usize,
        index: u32,
        vertex_count: usize,
    },
    /// More edges than [`DecodeOptions::max_edges`].
    TooManyEdges { limit: usize },
    /// More faces than [`DecodeOptions::max_faces`].
    TooManyFaces { limit: usize },
    /// The triangle search took more than [`DecodeOptions::max_triangle_steps`].
    TooManyTriangleSteps { limit: u64 },
    /// [`ensemble_embeddings`] was given no sample.
    NoSamples,
    /// A sample of [`ensemble_embeddings`] differs in length from the first.
    SampleLengthMismatch {
        sample: usize,
        len: usize,
        expected: usize,
    },
    /// [`DecodeOptions::min_face_probability`] is not in `(0, 1)`.
    InvalidFaceProbability(f64),
    /// [`decode_surface`]'s positions or options are unusable.
    Surface(SurfaceError),
}

impl fmt::Display for TopologyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TopologyError::InvalidWidth(w) => {
                write!(f, "embedding width {w} is not a positive even number")
            }
            TopologyError::LengthNotMultiple { len, width } => write!(
                f,
                "embedding data of length {len} is not a multiple of the width {width}"
            ),
            TopologyError::VertexCountMismatch { edge, face } => write!(
                f,
                "edge embeddings have {edge} vertices but face embeddings have {face}"
            ),
            TopologyError::NonFinite { vertex, channel } => write!(
                f,
                "vertex {vertex} has a NaN or infinite value in channel {channel}"
            ),
            TopologyError::EmbeddingTooLarge { vertex } => write!(
                f,
                "the edge embedding of vertex {vertex} is too large: its squared norm overflows f32"
            ),
            TopologyError::TooManyVertices(n) => {
                write!(f, "{n} vertices exceed the u32 index range")
            }
            TopologyError::EdgeIndexOutOfRange {
                edge,
                index,
                vertex_count,
            } => write!(
                f,
                "edge {edge} refers to vertex {index}, but there are {vertex_count} vertices"
            ),
            TopologyError::TooManyEdges { limit } => {
                write!(f, "more than {limit} edges decoded (the limit)")
            }
            TopologyError::TooManyFaces { limit } => {
                write!(f, "more than {limit} faces decoded (the limit)")
            }
            TopologyError::TooManyTriangleSteps { limit } => write!(
                f,
                "the edges form too many triangles to test (more than {limit} steps): the edge embeddings join far too many pairs"
            ),
            TopologyError::NoSamples => write!(f, "no embedding sample to ensemble"),
            TopologyError::InvalidFaceProbability(p) => write!(
                f,
                "the minimum face probability {p} is not strictly between 0 and 1"
            ),
            TopologyError::Surface(e) => write!(f, "{e}"),
            TopologyError::SampleLengthMismatch {
                sample,
                len,
                expected,
            } => write!(
                f,
                "embedding sample {sample} has length {len}, the first has {expected}"
            ),
        }
    }
}

impl core::error::Error for TopologyError {}

/// Caps and tuning of the decoders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeOptions {
    /// Most edges [`decode_edges`] may return before failing with
    /// [`TopologyError::TooManyEdges`].
    pub max_edges: usize,
    /// Most faces [`decode_faces`] may return before failing with
    /// [`TopologyError::TooManyFaces`].
    pub max_faces: usize,
    /// Most steps (list comparisons) the triangle search of the edge graph
    /// may take before failing with [`TopologyError::TooManyTriangleSteps`]:
    /// its time grows as E^1.5, whatever `max_faces` says.
    pub max_triangle_steps: u64,
    /// Rows (and columns) per cache tile of the edge decoder; rounded up to a
    /// multiple of 8 and clamped to `8..=MAX_TILE`. Does not change results.
    pub tile: usize,
    /// A face budget F for [`decode_topology`]: of the decoded edges only the
    /// `3F/2` of largest interval are kept (a closed mesh has E = 3F/2), and
    /// of their faces the `F` of largest interval. `None`: every positive one.
    pub budget: Option<usize>,
    /// At most this many faces on any edge (before `budget`), kept greedily
    /// in descending order of likelihood: the intervals are the trained
    /// logits, so a face scores `log σ(d(u,v,w)) + Σ log σ(d(edge))` over its
    /// three edges. `Some(2)` makes the faces edge-manifold; `None` keeps
    /// non-manifold topology (the paper's).
    pub faces_per_edge: Option<usize>,
    /// Keep a triangle when its probability `σ(d(u,v,w)) Π σ(d(edge))` (the
    /// score of `faces_per_edge`, as a probability) exceeds this, instead of
    /// requiring all four intervals positive; its edges then come from every
    /// pair with `σ(d) >` this, and an edge of negative interval is returned
    /// when a kept face uses it. All four positive means a probability above
    /// `1/16`, so `Some(1.0 / 16.0)` keeps every face the default keeps and
    /// recovers faces that one missed edge would lose (ours, not the paper's:
    /// `training/README.md`, "Face probability"). `None`: the paper's rule.
    pub min_face_probability: Option<f64>,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            max_edges: DEFAULT_MAX_EDGES,
            max_faces: DEFAULT_MAX_FACES,
            max_triangle_steps: DEFAULT_MAX_TRIANGLE_STEPS,
            tile: DEFAULT_TILE,
            budget: None,
            faces_per_edge: None,
            min_face_probability: None,
        }
    }
}

/// A mesh's connectivity: canonical edges `[i, j]` with `i < j` and faces
/// `[i, j, k]`, each list sorted lexicographically. Decoded faces are sorted
/// with `i < j < k` (no winding yet: see [`crate::orient`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Topology {
    pub edges: Vec<[u32; 2]>,
    pub faces: Vec<[u32; 3]>,
}

/// Precision, recall and F1 of one predicted set against the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
}

/// Edge and face [`Scores`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopologyScores {
    pub edge: Scores,
    pub face: Scores,
}

/// Checks `width` and `len` and returns the vertex count.
fn vertex_count(len: usize, width: usize) -> Result<usize, TopologyError> {
    if width == 0 || width % 2 != 0 {
        return Err(TopologyError::InvalidWidth(width));
    }
    if len % width != 0 {
        return Err(TopologyError::LengthNotMultiple { len, width });
    }
    let v = len / width;
    if v > u32::MAX as usize {
        return Err(TopologyError::TooManyVertices(v));
    }
    Ok(v)
}

fn check_finite(data: &[f32], width: usize) -> Result<(), TopologyError> {
    match data.iter().position(|x| !x.is_finite()) {
        Some(p) => Err(TopologyError::NonFinite {
            vertex: p / width,
            channel: p % width,
        }),
        None => Ok(()),
    }
}

/// The tile actually used for `opts.tile`.
fn effective_tile(tile: usize) -> usize {
    tile.clamp(NR, MAX_TILE).next_multiple_of(NR)
}

/// Pools `K` samples of embeddings (each `[V, width]`, vertex-major, `[s, t]`
/// halves) into one `[V, K * width]`: per vertex `[s_1 .. s_K, t_1 .. t_K] /
/// sqrt(K)`, which the decoders take with width `K * width`.
///
/// The 1st order interval is a sum over channels, so the pooled edge
/// interval is exactly the mean of the samples' edge intervals; the 2nd
/// order interval of the pooled embedding is the triangle's area in the
/// joined space instead (not the mean of the samples' faces). `K` identical
/// samples pool to the intervals of one. Averaging the decoded intervals of a
/// few generated latents suppresses the edges that only some samples put
/// there (ours, not the paper's: `training/README.md`, "Ensembles").
pub fn ensemble_embeddings(samples: &[&[f32]], width: usize) -> Result<Vec<f32>, TopologyError> {
    let first = samples.first().ok_or(TopologyError::NoSamples)?;
    let v = vertex_count(first.len(), width)?;
    for (i, z) in samples.iter().enumerate() {
        check_finite(z, width)?;
        if z.len() != first.len() {
            return Err(TopologyError::SampleLengthMismatch {
                sample: i,
                len: z.len(),
                expected: first.len(),
            });
        }
    }
    if samples.len() == 1 {
        return Ok(first.to_vec());
    }
    let h = width / 2;
    let scale = 1.0 / crate::math::sqrt(samples.len() as f32);
    let mut out = Vec::with_capacity(v * width * samples.len());
    for i in 0..v {
        for half in [0..h, h..width] {
            for z in samples {
                out.extend(z[i * width..][half.clone()].iter().map(|x| x * scale));
            }
        }
    }
    Ok(out)
}

/// Per-vertex quantities of the edge decoder.
struct EdgePrep {
    /// `n = |s|^2 - |t|^2` per vertex.
    n: Vec<f32>,
    /// The error bound `b` per vertex.
    b: Vec<f32>,
    /// `n + b`, padded with `-inf` to a whole number of micro-tiles.
    nb: Vec<f32>,
    /// Rows in blocks of `MR`, laid out `[block][channel][row]`.
    a: Vec<f32>,
    /// `2 J z` in panels of `NR` columns, laid out `[panel][channel][col]`.
    bp: Vec<f32>,
}

fn prepare_edges(z: &[f32], width: usize, v: usize) -> Result<EdgePrep, TopologyError> {
    let h = width / 2;
    // Generous rigorous bound on the product-form error plus the direct
    // formula's error (both are a few `width * eps * (|z_u|^2 + |z_v|^2)`).
    let factor = (4 * width + 64) as f32 * f32::EPSILON;
    let padded = v.next_multiple_of(NR);
    let mut n = Vec::with_capacity(v);
    let mut b = Vec::with_capacity(v);
    let mut nb = alloc::vec![f32::NEG_INFINITY; padded];
    for (i, zi) in z.chunks_exact(width).enumerate() {
        let (s, t) = zi.split_at(h);
        let ss: f32 = s.iter().map(|x| x * x).sum();
        let tt: f32 = t.iter().map(|x| x * x).sum();
        let m = ss + tt;
        if m > f32::MAX / 4.0 {
            return Err(TopologyError::EmbeddingTooLarge { vertex: i });
        }
        let bi = factor * (m + f32::MIN_POSITIVE);
        n.push(ss - tt);
        b.push(bi);
        nb[i] = (ss - tt) + bi;
    }
    let mut a = alloc::vec![0.0f32; padded * width];
    let mut bp = alloc::vec![0.0f32; padded * width];
    for (i, zi) in z.chunks_exact(width).enumerate() {
        let (blk, r) = (i / MR, i % MR);
        let (pan, c) = (i / NR, i % NR);
        for (k, &x) in zi.iter().enumerate() {
            a[blk * width * MR + k * MR + r] = x;
            let jx = if k < h { 2.0 * x } else { -2.0 * x };
            bp[pan * width * NR + k * NR + c] = jx;
        }
    }
    Ok(EdgePrep { n, b, nb, a, bp })
}

/// The `MR x NR` block of `z_r^T (2 J z_c)`: `a` is `[channel][row]`, `b` is
/// `[channel][col]`, both `width` channels long.
///
/// Kept out of line: inlined, LLVM splits `acc` into scalars for the
/// threshold code that follows and the loop stops vectorizing.
#[inline(never)]
fn micro_tile(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    *acc = [[0.0f32; NR]; MR];
    for (ak, bk) in a.chunks_exact(MR).zip(b.chunks_exact(NR)) {
        // Fixed-size copies let LLVM keep `acc` in registers and vectorize
        // over the columns (the conversions cannot fail: exact chunks).
        let ak: [f32; MR] = ak.try_into().unwrap_or([0.0; MR]);
        let bk: [f32; NR] = bk.try_into().unwrap_or([0.0; NR]);
        for (row, x) in acc.iter_mut().zip(ak) {
            for (o, y) in row.iter_mut().zip(bk) {
                *o += x * y;
            }
        }
    }
}

/// All pairs `i < j` with [`edge_interval`]`(z_i, z_j) > 0`, sorted, from
/// `edge` (vertex-major, `width` channels per vertex). See the module docs
/// for the numerics and the input contract.
pub fn decode_edges(
    edge: &[f32],
    width: usize,
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 2]>, TopologyError> {
    edges_above(edge, width, 0.0, opts)
}

/// All pairs `i < j` with `edge_interval(z_i, z_j) > threshold` (finite),
/// sorted: [`decode_edges`] at another threshold.
fn edges_above(
    edge: &[f32],
    width: usize,
    threshold: f32,
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 2]>, TopologyError> {
    let v = vertex_count(edge.len(), width)?;
    check_finite(edge, width)?;
    let prep = prepare_edges(edge, width, v)?;
    let tile = effective_tile(opts.tile);
    let panels = v.div_ceil(NR);
    let mut edges: Vec<[u32; 2]> = Vec::new();
    // Pairs of the current row tile, as `i << 32 | j`, sorted before output.
    let mut pending: Vec<u64> = Vec::new();
    let mut acc = [[0.0f32; NR]; MR];
    let mut it = 0;
    while it < v {
        let it_end = (it + tile).min(v);
        pending.clear();
        // Column tiles from the diagonal on: the upper triangle only.
        let mut pt = it / NR;
        while pt < panels {
            let pt_end = (pt + tile / NR).min(panels);
            for blk in it / MR..it_end.div_ceil(MR) {
                let a = &prep.a[blk * width * MR..(blk + 1) * width * MR];
                let i0 = blk * MR;
                let nba = &prep.nb[i0..i0 + MR];
                // Panels entirely left of the block's first row hold no `j > i`.
                for p in pt.max(i0 / NR)..pt_end {
                    let bpan = &prep.bp[p * width * NR..(p + 1) * width * NR];
                    micro_tile(a, bpan, &mut acc);
                    let nbb = &prep.nb[p * NR..p * NR + NR];
                    let mut mask = 0u32;
                    for r in 0..MR {
                        for c in 0..NR {
                            let hit = acc[r][c] < (nba[r] + nbb[c]) - threshold;
                            mask |= (hit as u32) << (r * NR + c);
                        }
                    }
                    while mask != 0 {
                        let bit = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let (i, j) = (i0 + bit / NR, p * NR + bit % NR);
                        if j <= i || j >= v {
                            continue;
                        }
                        let dot2 = acc[bit / NR][bit % NR];
                        if edge_above(&prep, edge, width, threshold, (i, j), dot2) {
                            if edges.len() + pending.len() >= opts.max_edges {
                                return Err(TopologyError::TooManyEdges {
                                    limit: opts.max_edges,
                                });
                            }
                            pending.push(((i as u64) << 32) | j as u64);
                        }
                    }
                }
            }
            pt = pt_end;
        }
        pending.sort_unstable();
        edges.extend(pending.iter().map(|&k| [(k >> 32) as u32, k as u32]));
        it = it_end;
    }
    Ok(edges)
}

/// Whether the candidate pair `(i, j)` with product `2 z_i^T J z_j = dot2`
/// has an interval above `threshold`: decided by the product form when it is
/// clear of the error bound, by the direct formula otherwise.
#[inline]
fn edge_above(
    prep: &EdgePrep,
    z: &[f32],
    width: usize,
    threshold: f32,
    (i, j): (usize, usize),
    dot2: f32,
) -> bool {
    let d = (prep.n[i] + prep.n[j]) - dot2 - threshold;
    let bound = prep.b[i] + prep.b[j];
    if d > bound {
        true
    } else if d < -bound {
        false
    } else {
        let zi = &z[i * width..(i + 1) * width];
        let zj = &z[j * width..(j + 1) * width];
        edge_interval(zi, zj) > threshold
    }
}

/// The triangles `[i, j, k]` (`i < j < k`, sorted) of the graph `edges` whose
/// 2nd order interval `face_interval(z_i, z_j, z_k)` is positive, from `face`
/// (vertex-major, `width` channels per vertex). `edges` may be in any order,
/// either direction, with duplicates; self-loops are ignored. The interval is
/// always evaluated on the sorted triple, so the result does not depend on
/// the order of `edges`.
pub fn decode_faces(
    face: &[f32],
    width: usize,
    edges: &[[u32; 2]],
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 3]>, TopologyError> {
    let z = |q: u32| &face[q as usize * width..(q as usize + 1) * width];
    triangles_where(face, width, edges, opts, |t| {
        face_interval(z(t[0]), z(t[1]), z(t[2])) > 0.0
    })
}

/// The sorted triangles of the graph `edges` (checked against the vertices
/// of `face`) for which `keep` holds.
fn triangles_where(
    face: &[f32],
    width: usize,
    edges: &[[u32; 2]],
    opts: &DecodeOptions,
    keep: impl Fn(&[u32; 3]) -> bool,
) -> Result<Vec<[u32; 3]>, TopologyError> {
    let v = vertex_count(face.len(), width)?;
    check_finite(face, width)?;
    for (e, pair) in edges.iter().enumerate() {
        if let Some(&index) = pair.iter().find(|&&i| i as usize >= v) {
            return Err(TopologyError::EdgeIndexOutOfRange {
                edge: e,
                index,
                vertex_count: v,
            });
        }
    }
    let mut keys: Vec<u64> = edges
        .iter()
        .filter(|p| p[0] != p[1])
        .map(|p| {
            let (i, j) = (p[0].min(p[1]), p[0].max(p[1]));
            ((i as u64) << 32) | j as u64
        })
        .collect();
    keys.sort_unstable();
    keys.dedup();
    let mut degree = alloc::vec![0u32; v];
    for &k in &keys {
        degree[(k >> 32) as usize] += 1;
        degree[k as u32 as usize] += 1;
    }
    // Orient each edge from the lower (degree, index) to the higher.
    let rank = |x: u32| (degree[x as usize], x);
    let forward = |k: u64| {
        let (i, j) = ((k >> 32) as u32, k as u32);
        if rank(i) < rank(j) {
            (i, j)
        } else {
            (j, i)
        }
    };
    let mut start = alloc::vec![0usize; v + 1];
    for &k in &keys {
        start[forward(k).0 as usize + 1] += 1;
    }
    for x in 0..v {
        start[x + 1] += start[x];
    }
    let mut fill = start.clone();
    let mut adj = alloc::vec![0u32; keys.len()];
    for &k in &keys {
        let (from, to) = forward(k);
        adj[fill[from as usize]] = to;
        fill[from as usize] += 1;
    }
    for x in 0..v {
        adj[start[x]..start[x + 1]].sort_unstable();
    }
    let mut faces = Vec::new();
    let mut steps = 0u64;
    for u in 0..v {
        let fu = &adj[start[u]..start[u + 1]];
        for &w in fu {
            let fw = &adj[start[w as usize]..start[w as usize + 1]];
            // Sorted-list intersection of the two forward neighbourhoods.
            steps += (fu.len() + fw.len()) as u64;
            if steps > opts.max_triangle_steps {
                return Err(TopologyError::TooManyTriangleSteps {
                    limit: opts.max_triangle_steps,
                });
            }
            let (mut x, mut y) = (0, 0);
            while x < fu.len() && y < fw.len() {
                match fu[x].cmp(&fw[y]) {
                    core::cmp::Ordering::Less => x += 1,
                    core::cmp::Ordering::Greater => y += 1,
                    core::cmp::Ordering::Equal => {
                        let mut tri = [u as u32, w, fu[x]];
                        tri.sort_unstable();
                        if keep(&tri) {
                            if faces.len() >= opts.max_faces {
                                return Err(TopologyError::TooManyFaces {
                                    limit: opts.max_faces,
                                });
                            }
                            faces.push(tri);
                        }
                        x += 1;
                        y += 1;
                    }
                }
            }
        }
    }
    faces.sort_unstable();
    Ok(faces)
}

/// Edges and faces from edge and face embeddings of the same vertices.
/// Widths and lengths of both are checked before any decoding.
pub fn decode_topology(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    opts: &DecodeOptions,
) -> Result<Topology, TopologyError> {
    shared_vertex_count(edge, edge_width, face, face_width)?;
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let zf = |i: u32| &face[i as usize * face_width..(i as usize + 1) * face_width];
    let face_log_p = |f: &[u32; 3]| face_log_probability(edge, edge_width, face, face_width, f);
    let min_probability = match opts.min_face_probability {
        Some(p) if !(p > 0.0 && p < 1.0) => return Err(TopologyError::InvalidFaceProbability(p)),
        p => p,
    };
    let mut edges = match min_probability {
        None => decode_edges(edge, edge_width, opts)?,
        Some(p) => edges_above(edge, edge_width, candidate_threshold(p), opts)?,
    };
    if let Some(budget) = opts.budget {
        edges = strongest(edges, budget.saturating_mul(3) / 2, |e| {
            edge_interval(ze(e[0]), ze(e[1]))
        });
    }
    let mut faces = match min_probability {
        None => decode_faces(face, face_width, &edges, opts)?,
        Some(p) => {
            let min_log_p = libm::log(p);
            triangles_where(face, face_width, &edges, opts, |f| {
                face_log_p(f) > min_log_p
            })?
        }
    };
    if let Some(cap) = opts.faces_per_edge {
        faces = cap_faces_per_edge(faces, cap, face_log_p);
    }
    if let Some(budget) = opts.budget {
        faces = strongest(faces, budget, |f| {
            face_interval(zf(f[0]), zf(f[1]), zf(f[2]))
        });
    }
    if min_probability.is_some() {
        // A candidate below 0 stays only as the edge of a kept face.
        let mut used: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
        used.sort_unstable();
        used.dedup();
        edges.retain(|e| edge_interval(ze(e[0]), ze(e[1])) > 0.0 || used.binary_search(e).is_ok());
    }
    Ok(Topology { edges, faces })
}

/// Edges and faces that form a surface: the candidate faces (triangles of
/// the pairs with `σ(d) > fill_probability` whose probability `σ(face) Π
/// σ(edge)` exceeds it) go through [`select_surface`], scored by their
/// log-probability, the first pass taking those above
/// `surface.min_probability`. `opts` gives the caps and the face budget; its
/// `faces_per_edge` and `min_face_probability` are not used (the surface
/// has at most two faces per edge, and its own probabilities). The edges
/// are those of the kept faces.
///
/// With `evidence` (the input points), each vertex's
/// `surface.neighbour_edges` nearest vertices join the candidate edges, and
/// a face scores `max(log p, log min_learned_probability)` plus its
/// [`Evidence`] log-likelihood; hole filling then offers the boundary's
/// ears whose log-likelihood is above `log min_probability`.
#[allow(clippy::too_many_arguments)]
pub fn decode_surface(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    positions: &[[f32; 3]],
    opts: &DecodeOptions,
    surface: &SurfaceOptions,
    evidence: Option<&Evidence>,
) -> Result<Topology, TopologyError> {
    let ve = shared_vertex_count(edge, edge_width, face, face_width)?;
    if positions.len() != ve {
        return Err(TopologyError::VertexCountMismatch {
            edge: ve,
            face: positions.len(),
        });
    }
    surface.check().map_err(TopologyError::Surface)?;
    let (main, fill) = (surface.min_probability, surface.fill_probability);
    let fill = fill.min(main);
    let floor = surface.min_learned_probability;
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let face_log_p = |f: &[u32; 3]| face_log_probability(edge, edge_width, face, face_width, f);
    let mut candidate_edges = strongest_edges_per_vertex(
        edges_above(edge, edge_width, candidate_threshold(fill), opts)?,
        ve,
        surface.candidates_per_vertex,
        |e| edge_interval(ze(e[0]), ze(e[1])),
    );
    // Non-finite positions give no neighbours here; select_surface_from
    // refuses them below.
    let geometry = evidence.map(|ev| {
        let (near, spacing) = nearest_vertices(positions, surface.neighbour_edges);
        candidate_edges.extend(near);
        candidate_edges.sort_unstable();
        candidate_edges.dedup();
        ev.face_scorer(positions, spacing, surface)
    });
    let log_floor = if geometry.is_some() {
        libm::log(floor)
    } else {
        f64::NEG_INFINITY
    };
    let min_log_p = libm::log(fill);
    // A candidate passes the fill floor on each part: the learned one first
    // (cheap), then the evidence; it scores their sum.
    // The candidate graph has a bounded degree, so its triangles grow with
    // the vertices, not the budget: the cap of the threshold decoding would
    // refuse a budget's worth of extra vertices.
    let per_vertex = surface.candidates_per_vertex + surface.neighbour_edges;
    let bounded = DecodeOptions {
        max_faces: opts
            .max_faces
            .max(positions.len().saturating_mul(per_vertex * per_vertex / 2)),
        ..*opts
    };
    let candidates = triangles_where(face, face_width, &candidate_edges, &bounded, |f| {
        face_log_p(f).max(log_floor) > min_log_p
    })?;
    // (face, score, whether the first pass may take it: its learned part
    // above `main`); the score adds the evidence, which only orders
    let log_main = libm::log(main);
    let mut scored: Vec<([u32; 3], f64, bool)> = candidates
        .iter()
        .filter_map(|f| {
            let learned = face_log_p(f).max(log_floor);
            let first = learned >= log_main;
            match &geometry {
                None => Some((*f, learned, first)),
                Some(g) => {
                    let e = g(f);
                    (e > min_log_p).then_some((*f, learned + e, first))
                }
            }
        })
        .collect();
    let cap = surface
        .candidates_per_vertex
        .saturating_mul(positions.len());
    if scored.len() > cap {
        // the likeliest `cap` (ties: the earlier candidate), in candidate order
        let mut order: Vec<usize> = (0..scored.len()).collect();
        order.select_nth_unstable_by(cap, |&a, &b| {
            scored[b].1.total_cmp(&scored[a].1).then(a.cmp(&b))
        });
        order.truncate(cap);
        order.sort_unstable();
        scored = order.into_iter().map(|i| scored[i]).collect();
    }
    let candidates: Vec<[u32; 3]> = scored.iter().map(|c| c.0).collect();
    let scores: Vec<f64> = scored.iter().map(|c| c.1).collect();
    let first: Vec<bool> = scored.iter().map(|c| c.2).collect();
    // an ear is no candidate: it must pass the first pass's floor on the
    // evidence alone (the floor of candidates let a face across the inside
    // of a pot through)
    let ear_score = geometry.as_ref().map(|g| {
        move |f: &[u32; 3]| {
            let e = g(f);
            (e > log_main).then_some(e)
        }
    });
    let mut faces = select_surface_from(
        positions,
        &candidates,
        &scores,
        &first,
        opts.budget,
        surface,
        ear_score.as_ref().map(|f| f as EarScore),
    )
    .map_err(TopologyError::Surface)?;
    faces.sort_unstable();
    let mut edges: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
    edges.sort_unstable();
    edges.dedup();
    Ok(Topology { edges, faces })
}

/// The vertex count of edge and face embeddings, which must agree.
fn shared_vertex_count(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
) -> Result<usize, TopologyError> {
    let ve = vertex_count(edge.len(), edge_width)?;
    let vf = vertex_count(face.len(), face_width)?;
    if ve != vf {
        return Err(TopologyError::VertexCountMismatch { edge: ve, face: vf });
    }
    Ok(ve)
}

/// `log σ(d(u,v,w)) + Σ log σ(d(edge))` over its three edges: the
/// log-probability of face `f`, the intervals being the trained logits.
fn face_log_probability(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    f: &[u32; 3],
) -> f64 {
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let zf = |i: u32| &face[i as usize * face_width..(i as usize + 1) * face_width];
    let log_p = |x: f32| log_sigmoid64(x as f64);
    log_p(face_interval(zf(f[0]), zf(f[1]), zf(f[2])))
        + face_edges(f)
            .iter()
            .map(|e| log_p(edge_interval(ze(e[0]), ze(e[1]))))
            .sum::<f64>()
}

/// The edges among the `k` strongest (by `score`, ties: the lower index
/// pair) of either of their vertices, in input order: weak embeddings put
/// most pairs above a low threshold, and their triangles grow as V^3.
fn strongest_edges_per_vertex(
    edges: Vec<[u32; 2]>,
    vertices: usize,
    k: usize,
    score: impl Fn(&[u32; 2]) -> f32,
) -> Vec<[u32; 2]> {
    let mut degree = vec![0usize; vertices];
    for e in &edges {
        degree[e[0] as usize] += 1;
        degree[e[1] as usize] += 1;
    }
    if degree.iter().all(|&d| d <= k) {
        return edges;
    }
    let scores: Vec<f32> = edges.iter().map(&score).collect();
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); vertices];
    for (n, e) in edges.iter().enumerate() {
        incident[e[0] as usize].push(n);
        incident[e[1] as usize].push(n);
    }
    let mut keep = vec![false; edges.len()];
    for list in &mut incident {
        list.sort_unstable_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        for &n in list.iter().take(k) {
            keep[n] = true;
        }
    }
    edges
        .into_iter()
        .zip(keep)
        .filter_map(|(e, kept)| kept.then_some(e))
        .collect()
}

/// The candidate edges' interval threshold for [`DecodeOptions::min_face_probability`]
/// `p`: each factor of a face probability above `p` is above `p`, so its
/// edges have `d > logit(p)`; a little below that, so that rounding loses no
/// candidate (the faces are then tested exactly).
fn candidate_threshold(p: f64) -> f32 {
    let logit = libm::log(p) - libm::log1p(-p);
    (logit - 1e-3 * (1.0 + logit.abs())) as f32
}

/// The three edges of a face `[i, j, k]`: `[i, j]`, `[j, k]`, `[i, k]`
/// (canonical, `i < j`, when the face is sorted).
fn face_edges(f: &[u32; 3]) -> [[u32; 2]; 3] {
    [[f[0], f[1]], [f[1], f[2]], [f[0], f[2]]]
}

/// Indices of `scores` from the largest score down; on equal scores (or
/// NaN) the earlier index first.
fn descending<S: PartialOrd>(scores: &[S]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        scores[b]
            .partial_cmp(&scores[a])
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    order
}

/// Of sorted faces, those kept by a greedy pass in descending `score` (ties:
/// the earlier face first) that accepts a face while each of its edges has
/// fewer than `cap` accepted faces; in their original (sorted) order.
fn cap_faces_per_edge(
    faces: Vec<[u32; 3]>,
    cap: usize,
    score: impl Fn(&[u32; 3]) -> f64,
) -> Vec<[u32; 3]> {
    let mut edges: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
    edges.sort_unstable();
    edges.dedup();
    let slot = |e: [u32; 2]| edges.binary_search(&e).unwrap_or(0);
    let scores: Vec<f64> = faces.iter().map(&score).collect();
    let mut count = alloc::vec![0usize; edges.len()];
    let mut kept = Vec::with_capacity(faces.len());
    for i in descending(&scores) {
        let slots = face_edges(&faces[i]).map(slot);
        if slots.iter().all(|&s| count[s] < cap) {
            slots.iter().for_each(|&s| count[s] += 1);
            kept.push(i);
        }
    }
    kept.sort_unstable();
    kept.into_iter().map(|i| faces[i]).collect()
}

/// The `keep` items of largest score, in their original (sorted) order; on
/// equal scores the earlier item wins.
fn strongest<T: Copy>(items: Vec<T>, keep: usize, score: impl Fn(&T) -> f32) -> Vec<T> {
    if items.len() <= keep {
        return items;
    }
    let scores: Vec<f32> = items.iter().map(&score).collect();
    let mut kept = descending(&scores)[..keep].to_vec();
    kept.sort_unstable();
    kept.into_iter().map(|i| items[i]).collect()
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
    use proptest::prelude::*;

    /// Brute-force edges by the direct formula.
    fn brute_edges(z: &[f32], w: usize) -> Vec<[u32; 2]> {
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
    fn edge64(z: &[f32], w: usize, i: usize, j: usize) -> f64 {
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
    fn assert_edges_follow_the_sign(edges: &[[u32; 2]], v: usize, d: impl Fn(usize, usize) -> f64) {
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
    fn brute_faces(z: &[f32], w: usize, edges: &[[u32; 2]]) -> Vec<[u32; 3]> {
        let v = z.len() / w;
        let has = |i: usize, j: usize| edges.contains(&[i as u32, j as u32]);
        let zz = |i: usize| &z[i * w..(i + 1) * w];
        let mut out = Vec::new();
        for i in 0..v {
            for j in i + 1..v {
                for k in j + 1..v {
                    if has(i, j)
                        && has(j, k)
                        && has(i, k)
                        && face_interval(zz(i), zz(j), zz(k)) > 0.0
                    {
                        out.push([i as u32, j as u32, k as u32]);
                    }
                }
            }
        }
        out
    }

    /// Random embeddings with the temporal half scaled by `t_scale`.
    fn random_embeddings(rng: &mut Rng, v: usize, w: usize, t_scale: f32, offset: f32) -> Vec<f32> {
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

    fn icosahedron() -> Vec<[u32; 3]> {
        crate::test_shapes::icosahedron().1
    }

    /// Uninformative embeddings (every interval 0: each face has probability
    /// 1/16) for `v` vertices.
    fn flat_embeddings(v: usize) -> Vec<f32> {
        alloc::vec![0.0; v * 8]
    }

    #[test]
    fn evidence_alone_recovers_a_sphere_from_uninformative_embeddings() {
        let (positions, truth) = crate::test_shapes::icosphere();
        let mesh = crate::Mesh {
            positions: positions.clone(),
            faces: truth.clone(),
        };
        let s = crate::sample::sample_surface(&mesh, 4000, &mut Rng::new(3)).unwrap();
        let evidence = Evidence::new(&s.points, &s.normals).unwrap();
        let z = flat_embeddings(positions.len());
        let decode = |evidence: Option<&Evidence>| {
            decode_surface(
                &z,
                8,
                &z,
                8,
                &positions,
                &DecodeOptions::default(),
                &SurfaceOptions::default(),
                evidence,
            )
            .unwrap()
        };
        let with = decode(Some(&evidence));
        let scores = compare_topology(&with, &mesh_topology(&truth));
        assert!(scores.face.f1 > 0.95, "{scores:?}");
        // the intervals alone say nothing here
        let without = compare_topology(&decode(None), &mesh_topology(&truth));
        assert!(without.face.f1 < 0.5, "{without:?}");
        // a bad option is an error, not a panic
        let err = decode_surface(
            &z,
            8,
            &z,
            8,
            &positions,
            &DecodeOptions::default(),
            &SurfaceOptions {
                evidence_scale: f64::NAN,
                ..SurfaceOptions::default()
            },
            Some(&evidence),
        )
        .unwrap_err();
        assert!(matches!(
            err,
            TopologyError::Surface(SurfaceError::InvalidOption {
                name: "evidence_scale",
                ..
            })
        ));
    }

    fn octahedron() -> Vec<[u32; 3]> {
        // Vertices +x, -x, +y, -y, +z, -z: every face takes one of each pair.
        let mut f = Vec::new();
        for x in [0, 1] {
            for y in [2, 3] {
                for z in [4, 5] {
                    f.push([x, y, z]);
                }
            }
        }
        f
    }

    /// Edge embeddings that realize exactly `edges` on `v` vertices:
    /// `s_u = a e_u` gives `|s_u - s_v|^2 = 2a^2` for every pair; each non-edge
    /// `{u, w}` owns a temporal channel with `t_u = 1`, `t_w = -1`, and each
    /// vertex a private channel with `sqrt(M - m_u)` (`m_u` its non-edges,
    /// `M` their maximum). Then `|t_u - t_w|^2 = 2M + 2 [uw is a non-edge]`,
    /// and with `2a^2 = 2M + 1` every edge has interval +1, every non-edge -1.
    fn realize_edges(v: usize, edges: &[[u32; 2]]) -> (Vec<f32>, usize) {
        let mut non_edges = Vec::new();
        for i in 0..v {
            for j in i + 1..v {
                if !edges.contains(&[i as u32, j as u32]) {
                    non_edges.push((i, j));
                }
            }
        }
        let mut m = alloc::vec![0usize; v];
        for &(i, j) in &non_edges {
            m[i] += 1;
            m[j] += 1;
        }
        let mm = m.iter().copied().max().unwrap_or(0);
        let h = v.max(non_edges.len() + v);
        let w = 2 * h;
        let mut z = alloc::vec![0.0f32; v * w];
        let a = crate::math::sqrt(mm as f32 + 0.5);
        for u in 0..v {
            z[u * w + u] = a;
            z[u * w + h + non_edges.len() + u] = crate::math::sqrt((mm - m[u]) as f32);
        }
        for (c, &(i, j)) in non_edges.iter().enumerate() {
            z[i * w + h + c] = 1.0;
            z[j * w + h + c] = -1.0;
        }
        (z, w)
    }

    /// Face embeddings with only a spatial part in general position: every
    /// triangle gets a positive interval.
    fn all_faces_embedding(rng: &mut Rng, v: usize) -> (Vec<f32>, usize) {
        let w = 8;
        let mut z = alloc::vec![0.0f32; v * w];
        for (p, x) in z.iter_mut().enumerate() {
            if p % w < w / 2 {
                *x = rng.next_normal();
            }
        }
        (z, w)
    }

    #[test]
    fn a_budget_keeps_the_strongest_edges_and_faces() {
        // every pair is an edge and every triangle a face, of varied strength
        let mut rng = Rng::new(4);
        let (z, w) = all_faces_embedding(&mut rng, 12);
        let row = |i: u32| &z[i as usize * w..(i as usize + 1) * w];
        let edge_score = |e: &[u32; 2]| edge_interval(row(e[0]), row(e[1]));
        let face_score = |f: &[u32; 3]| face_interval(row(f[0]), row(f[1]), row(f[2]));
        let all = decode_topology(&z, w, &z, w, &DecodeOptions::default()).unwrap();
        assert_eq!(all.edges.len(), 66);
        for budget in [0usize, 5, 30, 1000] {
            let opts = DecodeOptions {
                budget: Some(budget),
                ..DecodeOptions::default()
            };
            let t = decode_topology(&z, w, &z, w, &opts).unwrap();
            assert_eq!(t.edges.len(), all.edges.len().min(budget * 3 / 2));
            assert!(t.edges.windows(2).all(|p| p[0] < p[1]), "sorted");
            let weakest = t.edges.iter().map(edge_score).fold(f32::INFINITY, f32::min);
            for e in all.edges.iter().filter(|e| !t.edges.contains(e)) {
                assert!(edge_score(e) <= weakest, "{e:?} left out");
            }
            // the faces: the strongest `budget` of the kept edges' faces
            let within = decode_faces(&z, w, &t.edges, &DecodeOptions::default()).unwrap();
            assert_eq!(t.faces.len(), within.len().min(budget));
            assert!(t.faces.iter().all(|f| within.contains(f)));
            let weakest = t.faces.iter().map(face_score).fold(f32::INFINITY, f32::min);
            for f in within.iter().filter(|f| !t.faces.contains(f)) {
                assert!(face_score(f) <= weakest, "{f:?} left out");
            }
        }
        let unbounded = DecodeOptions {
            budget: Some(usize::MAX),
            ..DecodeOptions::default()
        };
        assert_eq!(decode_topology(&z, w, &z, w, &unbounded).unwrap(), all);
    }

    #[test]
    fn a_face_cap_per_edge_keeps_the_strongest_faces_of_each_edge() {
        // every triangle of 12 vertices is a face: each edge has 10
        let mut rng = Rng::new(5);
        let (z, w) = all_faces_embedding(&mut rng, 12);
        let row = |i: u32| &z[i as usize * w..(i as usize + 1) * w];
        // the likelihood of a face under independent logistic indicators
        let p = |x: f32| 1.0 / (1.0 + libm::exp(-(x as f64)));
        let score = |f: &[u32; 3]| {
            let e = |a: u32, b: u32| p(edge_interval(row(a), row(b)));
            p(face_interval(row(f[0]), row(f[1]), row(f[2])))
                * e(f[0], f[1])
                * e(f[1], f[2])
                * e(f[0], f[2])
        };
        let all = decode_topology(&z, w, &z, w, &DecodeOptions::default()).unwrap();
        assert_eq!(all.faces.len(), 220);
        for cap in [0usize, 1, 2, 3] {
            let opts = DecodeOptions {
                faces_per_edge: Some(cap),
                ..DecodeOptions::default()
            };
            let t = decode_topology(&z, w, &z, w, &opts).unwrap();
            assert_eq!(t.edges, all.edges, "edges are not capped");
            assert!(t.faces.windows(2).all(|p| p[0] < p[1]), "sorted");
            let on = |e: [u32; 2], faces: &[[u32; 3]]| -> Vec<[u32; 3]> {
                let has = |f: &[u32; 3]| f.contains(&e[0]) && f.contains(&e[1]);
                faces.iter().copied().filter(has).collect()
            };
            for e in &all.edges {
                assert!(on(*e, &t.faces).len() <= cap, "{e:?} over {cap}");
            }
            // greedy: a face left out has an edge full of stronger faces
            for f in all.faces.iter().filter(|f| !t.faces.contains(f)) {
                let blocked = face_edges(f).iter().any(|e| {
                    let kept = on(*e, &t.faces);
                    kept.len() == cap && kept.iter().all(|g| score(g) >= score(f))
                });
                assert!(blocked, "{f:?} left out at cap {cap}");
            }
            assert!(cap == 0 || !t.faces.is_empty());
        }
        let loose = DecodeOptions {
            faces_per_edge: Some(10),
            ..DecodeOptions::default()
        };
        assert_eq!(decode_topology(&z, w, &z, w, &loose).unwrap(), all);
    }

    #[test]
    fn a_manifold_mesh_survives_a_cap_of_two_faces_per_edge() {
        for (faces, v) in [(octahedron(), 6), (icosahedron(), 12)] {
            let truth = mesh_topology(&faces);
            let (ze, we) = realize_edges(v, &truth.edges);
            let mut rng = Rng::new(7);
            let (zf, wf) = all_faces_embedding(&mut rng, v);
            let opts = DecodeOptions {
                faces_per_edge: Some(2),
                ..DecodeOptions::default()
            };
            assert_eq!(decode_topology(&ze, we, &zf, wf, &opts).unwrap(), truth);
        }
    }

    fn check_realized(faces: &[[u32; 3]], v: usize) {
        let truth = mesh_topology(faces);
        let (ze, we) = realize_edges(v, &truth.edges);
        let mut rng = Rng::new(7);
        let (zf, wf) = all_faces_embedding(&mut rng, v);
        let topo = decode_topology(&ze, we, &zf, wf, &DecodeOptions::default()).unwrap();
        assert_eq!(topo, truth);
        let s = compare_topology(&topo, &truth);
        assert_eq!((s.edge.f1, s.face.f1), (1.0, 1.0));
    }

    #[test]
    fn decodes_an_octahedron() {
        let t = mesh_topology(&octahedron());
        // 6 vertices, each adjacent to all but its antipode: 15 - 3 = 12.
        assert_eq!(t.edges.len(), 12);
        assert_eq!(t.faces.len(), 8);
        check_realized(&octahedron(), 6);
    }

    #[test]
    fn decodes_an_icosahedron() {
        let t = mesh_topology(&icosahedron());
        assert_eq!((t.edges.len(), t.faces.len()), (30, 20));
        check_realized(&icosahedron(), 12);
    }

    #[test]
    fn decodes_an_irregular_open_mesh() {
        // A fan of 4 triangles around vertex 0 plus a detached triangle and
        // an isolated vertex 8: irregular degrees need the padding channels.
        let faces = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 6, 7]];
        check_realized(&faces, 9);
    }

    #[test]
    fn face_embedding_rejects_chosen_triangles() {
        // K4 on the unit square; t_2 = (0, 2), t_3 = (2, 0). Triangles with
        // both 2 and 3 have At^2 = 2^4 = 16 > As^2 = (2 * 0.5)^2 = 1.
        let zf = [
            0.0, 0.0, 0.0, 0.0, //
            1.0, 0.0, 0.0, 0.0, //
            1.0, 1.0, 0.0, 2.0, //
            0.0, 1.0, 2.0, 0.0,
        ];
        let edges = [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]];
        let faces = decode_faces(&zf, 4, &edges, &DecodeOptions::default()).unwrap();
        assert_eq!(faces, [[0, 1, 2], [0, 1, 3]]);
        // Edge lists in any direction, with duplicates and self-loops.
        let messy = [
            [3, 2],
            [1, 0],
            [2, 0],
            [0, 3],
            [2, 1],
            [3, 1],
            [1, 0],
            [2, 2],
        ];
        let again = decode_faces(&zf, 4, &messy, &DecodeOptions::default()).unwrap();
        assert_eq!(again, faces);
    }

    #[test]
    fn random_embeddings_match_brute_force() {
        let mut rng = Rng::new(1);
        for &(v, w, ts) in &[
            (1, 2, 1.0),
            (2, 2, 1.0),
            (37, 4, 1.2),
            (150, 32, 1.6),
            (203, 10, 1.3),
        ] {
            let z = random_embeddings(&mut rng, v, w, ts, 0.0);
            let want = brute_edges(&z, w);
            for tile in [1, 8, 13, 64, 1000] {
                let opts = DecodeOptions {
                    tile,
                    ..DecodeOptions::default()
                };
                let got = decode_edges(&z, w, &opts).unwrap();
                assert_eq!(got, want, "v {v} w {w} tile {tile}");
            }
            // Against the f64 direct formula wherever it is clear of 0.
            let got = decode_edges(&z, w, &DecodeOptions::default()).unwrap();
            assert_edges_follow_the_sign(&got, v, |i, j| edge64(&z, w, i, j));
        }
    }

    #[test]
    fn cancellation_prone_embeddings_match_brute_force() {
        // A large common offset makes the product form cancel badly: the
        // error bound must send those pairs to the direct formula.
        let mut rng = Rng::new(2);
        for offset in [100.0, 3.0e3] {
            let z = random_embeddings(&mut rng, 120, 16, 1.0, offset);
            assert_eq!(
                decode_edges(&z, 16, &DecodeOptions::default()).unwrap(),
                brute_edges(&z, 16)
            );
        }
        // Many exact ties (d = 0): equal spatial and temporal distances.
        let z: Vec<f32> = (0..64)
            .flat_map(|i| {
                let x = (i % 8) as f32;
                [x, 1.0, x, -1.0]
            })
            .collect();
        assert_eq!(
            decode_edges(&z, 4, &DecodeOptions::default()).unwrap(),
            brute_edges(&z, 4)
        );
        assert!(brute_edges(&z, 4).is_empty());
    }

    #[test]
    fn random_faces_match_brute_force() {
        let mut rng = Rng::new(3);
        let ze = random_embeddings(&mut rng, 60, 8, 1.25, 0.0);
        let edges = decode_edges(&ze, 8, &DecodeOptions::default()).unwrap();
        let zf = random_embeddings(&mut rng, 60, 6, 0.8, 0.0);
        let faces = decode_faces(&zf, 6, &edges, &DecodeOptions::default()).unwrap();
        let want = brute_faces(&zf, 6, &edges);
        assert!(
            want.len() > 20,
            "too few faces to be a test: {}",
            want.len()
        );
        assert_eq!(faces, want);
    }

    #[test]
    fn strongest_edges_keep_the_top_k_of_either_vertex() {
        // a star around 0 with scores by the leaf's index, and one edge 1-2
        let edges: Vec<[u32; 2]> = (1..6).map(|j| [0, j]).chain([[1, 2]]).collect();
        let score = |e: &[u32; 2]| if e[0] == 0 { e[1] as f32 } else { 0.5 };
        // k = 2: vertex 0 keeps 0-5 and 0-4; each leaf keeps its own edges
        let got = strongest_edges_per_vertex(edges.clone(), 6, 2, score);
        assert_eq!(got, edges, "every edge is in the top 2 of a leaf");
        // k = 1: a leaf of degree 1 keeps its one edge; 1 and 2 keep 0-1 and 0-2
        // over 1-2, and 0 keeps 0-5, so 1-2 goes
        let got = strongest_edges_per_vertex(edges.clone(), 6, 1, score);
        assert_eq!(got, vec![[0, 1], [0, 2], [0, 3], [0, 4], [0, 5]]);
        // k = 0 keeps nothing
        assert!(strongest_edges_per_vertex(edges, 6, 0, score).is_empty());
    }

    #[test]
    fn edges_above_a_threshold_match_brute_force() {
        let mut rng = Rng::new(11);
        let z = random_embeddings(&mut rng, 70, 8, 1.1, 0.0);
        for threshold in [-3.0f32, -0.5, 0.0, 1.5] {
            let got = edges_above(&z, 8, threshold, &DecodeOptions::default()).unwrap();
            assert_edges_follow_the_sign(&got, 70, |i, j| edge64(&z, 8, i, j) - threshold as f64);
        }
    }

    #[test]
    fn a_face_probability_matches_brute_force_and_keeps_the_default_faces() {
        let mut rng = Rng::new(13);
        let (v, we, wf) = (40, 8, 6);
        let ze = random_embeddings(&mut rng, v, we, 1.1, 0.0);
        let zf = random_embeddings(&mut rng, v, wf, 0.9, 0.0);
        let row = |z: &[f32], w: usize, i: usize| z[i * w..(i + 1) * w].to_vec();
        let sigma = |x: f32| 1.0 / (1.0 + libm::exp(-(x as f64)));
        let d = |i: usize, j: usize| edge_interval(&row(&ze, we, i), &row(&ze, we, j));
        let min = 1.0 / 16.0;
        // every triangle of every pair, tested by its probability directly
        let mut faces = Vec::new();
        for i in 0..v {
            for j in i + 1..v {
                for k in j + 1..v {
                    let f = face_interval(&row(&zf, wf, i), &row(&zf, wf, j), &row(&zf, wf, k));
                    if sigma(f) * sigma(d(i, j)) * sigma(d(j, k)) * sigma(d(i, k)) > min {
                        faces.push([i as u32, j as u32, k as u32]);
                    }
                }
            }
        }
        let mut edges = brute_edges(&ze, we);
        edges.extend(faces.iter().flat_map(face_edges));
        edges.sort_unstable();
        edges.dedup();
        let opts = DecodeOptions {
            min_face_probability: Some(min),
            ..DecodeOptions::default()
        };
        let got = decode_topology(&ze, we, &zf, wf, &opts).unwrap();
        assert_eq!(got, Topology { edges, faces });
        let plain = decode_topology(&ze, we, &zf, wf, &DecodeOptions::default()).unwrap();
        assert!(plain.faces.iter().all(|f| got.faces.contains(f)));
        let recovered = got
            .edges
            .iter()
            .filter(|e| d(e[0] as usize, e[1] as usize) <= 0.0);
        assert!(recovered.count() > 0 && got.faces.len() > plain.faces.len() + 5);
        // the cap then keeps a subset, at most two faces an edge
        let capped = DecodeOptions {
            faces_per_edge: Some(2),
            ..opts
        };
        let c = decode_topology(&ze, we, &zf, wf, &capped).unwrap();
        assert!(c.faces.iter().all(|f| got.faces.contains(f)) && !c.faces.is_empty());
        for e in &c.edges {
            let on = c
                .faces
                .iter()
                .filter(|f| f.contains(&e[0]) && f.contains(&e[1]));
            assert!(on.count() <= 2, "{e:?}");
        }
        for bad in [0.0, 1.0, -0.5, 2.0, f64::NAN] {
            let opts = DecodeOptions {
                min_face_probability: Some(bad),
                ..DecodeOptions::default()
            };
            let err = decode_topology(&ze, we, &zf, wf, &opts).unwrap_err();
            assert!(
                matches!(err, TopologyError::InvalidFaceProbability(_)),
                "{bad}"
            );
        }
    }

    #[test]
    fn an_ensemble_averages_the_edge_intervals() {
        let mut rng = Rng::new(5);
        let (v, w) = (23, 8);
        let samples: Vec<Vec<f32>> = (0..3)
            .map(|_| random_embeddings(&mut rng, v, w, 1.3, 0.0))
            .collect();
        let refs: Vec<&[f32]> = samples.iter().map(|z| z.as_slice()).collect();
        let pooled = ensemble_embeddings(&refs, w).unwrap();
        assert_eq!(pooled.len(), v * 3 * w);
        for i in 0..v {
            for j in i + 1..v {
                let mean = samples.iter().map(|z| edge64(z, w, i, j)).sum::<f64>() / 3.0;
                let got = edge64(&pooled, 3 * w, i, j);
                assert!(
                    (got - mean).abs() < 1e-4 * (1.0 + mean.abs()),
                    "{i} {j}: {got} {mean}"
                );
            }
        }
        // The decoded edges are those of a positive mean interval.
        let edges = decode_edges(&pooled, 3 * w, &DecodeOptions::default()).unwrap();
        assert_edges_follow_the_sign(&edges, v, |i, j| {
            samples.iter().map(|z| edge64(z, w, i, j)).sum::<f64>()
        });
    }

    #[test]
    fn an_ensemble_of_one_embedding_repeated_is_that_embedding() {
        let mut rng = Rng::new(6);
        let (v, w) = (17, 6);
        let z = random_embeddings(&mut rng, v, w, 1.2, 0.0);
        let pooled = ensemble_embeddings(&[&z, &z, &z, &z], w).unwrap();
        let zz = |e: &[f32], c: usize, i: usize| e[i * c..(i + 1) * c].to_vec();
        for (i, j, k) in [(0, 1, 2), (3, 9, 16), (4, 5, 11)] {
            let one = face_interval(&zz(&z, w, i), &zz(&z, w, j), &zz(&z, w, k));
            let four = face_interval(
                &zz(&pooled, 4 * w, i),
                &zz(&pooled, 4 * w, j),
                &zz(&pooled, 4 * w, k),
            );
            assert!(
                (one - four).abs() <= 1e-4 * (1.0 + one.abs()),
                "{one} {four}"
            );
            let e1 = edge_interval(&zz(&z, w, i), &zz(&z, w, j));
            let e4 = edge_interval(&zz(&pooled, 4 * w, i), &zz(&pooled, 4 * w, j));
            assert!((e1 - e4).abs() <= 1e-4 * (1.0 + e1.abs()), "{e1} {e4}");
        }
        assert_eq!(ensemble_embeddings(&[&z], w).unwrap(), z);
    }

    #[test]
    fn an_ensemble_rejects_bad_samples() {
        let z = [0.0f32; 8];
        assert_eq!(ensemble_embeddings(&[], 4), Err(TopologyError::NoSamples));
        assert_eq!(
            ensemble_embeddings(&[&z, &z[..4]], 4),
            Err(TopologyError::SampleLengthMismatch {
                sample: 1,
                len: 4,
                expected: 8
            })
        );
        assert_eq!(
            ensemble_embeddings(&[&z], 3),
            Err(TopologyError::InvalidWidth(3))
        );
        let nan = [0.0, f32::NAN, 0.0, 0.0];
        assert!(matches!(
            ensemble_embeddings(&[&z[..4], &nan], 4),
            Err(TopologyError::NonFinite {
                vertex: 0,
                channel: 1
            })
        ));
    }

    #[test]
    fn rejects_bad_widths_and_lengths() {
        let o = DecodeOptions::default();
        assert_eq!(
            decode_edges(&[0.0; 6], 3, &o),
            Err(TopologyError::InvalidWidth(3))
        );
        assert_eq!(
            decode_edges(&[], 0, &o),
            Err(TopologyError::InvalidWidth(0))
        );
        assert_eq!(
            decode_edges(&[0.0; 6], 4, &o),
            Err(TopologyError::LengthNotMultiple { len: 6, width: 4 })
        );
        assert_eq!(
            decode_faces(&[0.0; 5], 2, &[], &o),
            Err(TopologyError::LengthNotMultiple { len: 5, width: 2 })
        );
        assert_eq!(
            decode_topology(&[0.0; 8], 4, &[0.0; 12], 4, &o),
            Err(TopologyError::VertexCountMismatch { edge: 2, face: 3 })
        );
        assert_eq!(
            decode_topology(&[0.0; 8], 4, &[0.0; 12], 5, &o),
            Err(TopologyError::InvalidWidth(5))
        );
        // Empty input is fine: no vertices, no edges.
        assert_eq!(decode_topology(&[], 4, &[], 2, &o), Ok(Topology::default()));
    }

    #[cfg(target_pointer_width = "64")]
    #[test]
    fn rejects_too_many_vertices() {
        let v = u32::MAX as usize + 1;
        assert_eq!(
            vertex_count(v * 2, 2),
            Err(TopologyError::TooManyVertices(v))
        );
        assert_eq!(vertex_count((v - 1) * 2, 2), Ok(v - 1));
    }

    #[test]
    fn rejects_non_finite_and_huge_values() {
        let o = DecodeOptions::default();
        let mut z = [0.0f32; 12];
        z[7] = f32::NAN;
        assert_eq!(
            decode_edges(&z, 4, &o),
            Err(TopologyError::NonFinite {
                vertex: 1,
                channel: 3
            })
        );
        z[7] = f32::INFINITY;
        assert_eq!(
            decode_faces(&z, 2, &[], &o),
            Err(TopologyError::NonFinite {
                vertex: 3,
                channel: 1
            })
        );
        assert_eq!(
            decode_topology(&[0.0; 12], 4, &z, 4, &o),
            Err(TopologyError::NonFinite {
                vertex: 1,
                channel: 3
            })
        );
        z[7] = 3.0e19;
        assert_eq!(
            decode_edges(&z, 4, &o),
            Err(TopologyError::EmbeddingTooLarge { vertex: 1 })
        );
        // Huge face values are allowed: their interval overflows harmlessly.
        assert!(decode_faces(&z, 4, &[[0, 1], [1, 2], [0, 2]], &o).is_ok());
    }

    #[test]
    fn rejects_bad_edge_indices() {
        let o = DecodeOptions::default();
        assert_eq!(
            decode_faces(&[0.0; 6], 2, &[[0, 1], [2, 3]], &o),
            Err(TopologyError::EdgeIndexOutOfRange {
                edge: 1,
                index: 3,
                vertex_count: 3
            })
        );
        assert_eq!(
            decode_faces(&[], 2, &[[0, 0]], &o),
            Err(TopologyError::EdgeIndexOutOfRange {
                edge: 0,
                index: 0,
                vertex_count: 0
            })
        );
    }

    #[test]
    fn enforces_limits() {
        // Spatial spread only: every pair is an edge, every triangle a face.
        let mut rng = Rng::new(4);
        let (z, w) = all_faces_embedding(&mut rng, 10);
        let all = decode_edges(&z, w, &DecodeOptions::default()).unwrap();
        assert_eq!(all.len(), 45);
        let tight = |max_edges, max_faces| DecodeOptions {
            max_edges,
            max_faces,
            tile: 8,
            ..DecodeOptions::default()
        };
        assert_eq!(decode_edges(&z, w, &tight(45, 0)).map(|e| e.len()), Ok(45));
        assert_eq!(
            decode_edges(&z, w, &tight(44, 0)),
            Err(TopologyError::TooManyEdges { limit: 44 })
        );
        assert_eq!(
            decode_faces(&z, w, &all, &tight(0, 120)).map(|f| f.len()),
            Ok(120)
        );
        assert_eq!(
            decode_faces(&z, w, &all, &tight(0, 119)),
            Err(TopologyError::TooManyFaces { limit: 119 })
        );
        assert_eq!(
            decode_topology(&z, w, &z, w, &tight(10, 10)),
            Err(TopologyError::TooManyEdges { limit: 10 })
        );
        // the triangle search is bounded however few faces it finds
        let steps = |max_triangle_steps| DecodeOptions {
            max_triangle_steps,
            ..DecodeOptions::default()
        };
        assert_eq!(
            decode_faces(&z, w, &all, &steps(10_000)).map(|f| f.len()),
            Ok(120)
        );
        assert_eq!(
            decode_faces(&z, w, &all, &steps(10)),
            Err(TopologyError::TooManyTriangleSteps { limit: 10 })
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

    proptest! {
        #[test]
        fn decode_matches_brute_force(
            h in 1usize..6,
            v in 0usize..30,
            seed in any::<u64>(),
            ts in 0.5f32..2.0,
            tile in 1usize..40,
        ) {
            let w = 2 * h;
            let mut rng = Rng::new(seed);
            let ze = random_embeddings(&mut rng, v, w, ts, 0.0);
            let opts = DecodeOptions { tile, ..DecodeOptions::default() };
            let edges = decode_edges(&ze, w, &opts).unwrap();
            prop_assert_eq!(&edges, &brute_edges(&ze, w));
            let zf = random_embeddings(&mut rng, v, w, ts, 0.0);
            let faces = decode_faces(&zf, w, &edges, &opts).unwrap();
            prop_assert_eq!(&faces, &brute_faces(&zf, w, &edges));
            // The inverse sees at least the decoded faces' edges.
            let back = mesh_topology(&faces);
            prop_assert_eq!(&back.faces, &faces);
            prop_assert!(back.edges.iter().all(|e| edges.binary_search(e).is_ok()));
        }
    }
}
