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
//! - [`decode_surface`] keeps the faces that form a surface, by probability
//!   and, given the input points, their evidence; [`ensemble_embeddings`]
//!   pools the embeddings of several samples before any of these.
//! - [`features`]: the geometric inputs of the topology predictor (the
//!   network that outputs the embeddings), mirroring the training code.
//! - The inverse direction (a mesh's edges and faces) and the scores of a
//!   decoded topology against it are metrics: [`crate::metrics::mesh_topology`],
//!   [`crate::metrics::compare_topology`].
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
//!
//! [`edge_interval`]: crate::interval::edge_interval
//! [`face_interval`]: crate::interval::face_interval

use core::fmt;

use crate::surface::SurfaceError;

mod edges;
mod ensemble;
mod faces;
pub mod features;
mod select;
#[cfg(test)]
mod test_embeddings;

pub use edges::decode_edges;
pub use ensemble::ensemble_embeddings;
pub use faces::{decode_faces, decode_topology};
pub use select::decode_surface;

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

/// Errors of topology decoding.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum TopologyError {
    /// The embedding width is zero or odd (it must split into `[s, t]`).
    InvalidWidth(usize),
    /// The data length is not a multiple of the width.
    LengthNotMultiple {
        /// The data length, in `f32`s.
        len: usize,
        /// The embedding width it should be a multiple of.
        width: usize,
    },
    /// Edge and face embeddings describe different numbers of vertices.
    VertexCountMismatch {
        /// The vertex count of the edge embeddings.
        edge: usize,
        /// The vertex count of the face embeddings (of `positions` in
        /// [`decode_surface`]).
        face: usize,
    },
    /// A value is NaN or infinite.
    NonFinite {
        /// The vertex (row) of the first such value.
        vertex: usize,
        /// Its channel within the row.
        channel: usize,
    },
    /// An edge embedding is so large that its squared norm overflows.
    EmbeddingTooLarge {
        /// The first vertex whose squared norm overflows.
        vertex: usize,
    },
    /// More vertices than a `u32` index can address.
    TooManyVertices(usize),
    /// An edge refers to a vertex that does not exist.
    EdgeIndexOutOfRange {
        /// The edge, by its index in `edges`.
        edge: usize,
        /// The vertex index it refers to.
        index: u32,
        /// How many vertices the embeddings have.
        vertex_count: usize,
    },
    /// More edges than [`DecodeOptions::max_edges`].
    TooManyEdges {
        /// The cap that was passed.
        limit: usize,
    },
    /// More faces than [`DecodeOptions::max_faces`].
    TooManyFaces {
        /// The cap that was passed.
        limit: usize,
    },
    /// The triangle search took more than [`DecodeOptions::max_triangle_steps`].
    TooManyTriangleSteps {
        /// The cap that was passed.
        limit: u64,
    },
    /// [`ensemble_embeddings`] was given no sample.
    NoSamples,
    /// A sample of [`ensemble_embeddings`] differs in length from the first.
    SampleLengthMismatch {
        /// The sample, by its index in `samples`.
        sample: usize,
        /// Its length.
        len: usize,
        /// The length of the first sample.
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
    /// recovers faces that one missed edge would lose (ours, not the paper's).
    /// `None`: the paper's rule.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Topology;
    use crate::rng::Rng;
    use crate::topology::test_embeddings::all_faces_embedding;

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
}
