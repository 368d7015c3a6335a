//! The one error type of the engine.

use std::fmt;

use nexus_core::flow::FlowError;
use nexus_core::mesh::MeshError;

/// Everything that can go wrong loading a bundle or running its models.
/// Every message is one line and names the file or model involved.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum EngineError {
    /// A file could not be read (other than not existing).
    Io {
        /// The file, as displayed.
        path: String,
        /// The `std::io::Error`'s text.
        message: String,
    },
    /// A file the bundle needs is absent.
    MissingFile {
        /// Its path, or its name in the bundle when read from memory.
        file: String,
    },
    /// A file is larger than [`crate::bundle::MAX_FILE_BYTES`].
    FileTooLarge {
        /// Its path, or its name in the bundle when read from memory.
        file: String,
        /// The limit in bytes.
        limit: u64,
    },
    /// A model file's bytes do not hash to the manifest's sha256.
    HashMismatch {
        /// The model file's name in the manifest.
        file: String,
        /// The manifest's sha256, as written there.
        expected: String,
        /// The sha256 of the bytes read, lower-case hex.
        actual: String,
    },
    /// `manifest.json` is not valid JSON of the expected shape.
    InvalidManifest {
        /// What is wrong, in words.
        message: String,
    },
    /// The manifest's `format` is not the one this engine reads.
    FormatVersion {
        /// The manifest's `format`.
        found: String,
        /// The `format` this engine reads.
        expected: String,
    },
    /// The manifest's `dims` are inconsistent or out of range.
    InvalidDims {
        /// Which dim is wrong and why, in words.
        message: String,
    },
    /// The manifest lists no model under this name.
    MissingModel {
        /// The model's name in the manifest.
        model: String,
    },
    /// These options need a model that was not loaded: the bundle came
    /// without its file (`Bundle::from_available_files`), or has none.
    ModelNotLoaded {
        /// The model's name in the manifest.
        model: String,
    },
    /// tract could not parse, analyse or optimize the ONNX file.
    Onnx {
        /// The model's name in the manifest.
        model: String,
        /// tract's error chain, on one line.
        message: String,
    },
    /// The ONNX graph's or the manifest's input/output names are not the
    /// expected ones.
    WrongNames {
        /// The model's name in the manifest.
        model: String,
        /// Which names, such as `"ONNX inputs"` or `"inputs given"`.
        kind: &'static str,
        /// The names expected, in order: the manifest's, the contract's or the
        /// model's.
        expected: Vec<String>,
        /// The names found, in order: the graph's, the manifest's or the caller's.
        found: Vec<String>,
    },
    /// A manifest tensor shape does not fit the contract or the dims.
    WrongSpec {
        /// The model's name in the manifest.
        model: String,
        /// The tensor's name.
        tensor: String,
        /// The two shapes that disagree, in words.
        message: String,
    },
    /// A tensor passed to (or returned by) a model has the wrong shape.
    ShapeMismatch {
        /// The model's name in the manifest.
        model: String,
        /// The tensor's name.
        tensor: String,
        /// The manifest's shape, each symbol bound so far shown as `name=value`.
        expected: String,
        /// The tensor's actual shape.
        found: Vec<usize>,
    },
    /// tract failed while running the model.
    Run {
        /// The model's name in the manifest.
        model: String,
        /// tract's error chain, on one line.
        message: String,
    },
    /// A model output is not f32.
    OutputType {
        /// The model's name in the manifest.
        model: String,
        /// The output's name.
        tensor: String,
    },
    /// An input is larger than the documented limit.
    TooLarge {
        /// What was measured, such as `"the point count"`.
        what: &'static str,
        /// Its size.
        size: usize,
        /// The largest size allowed.
        limit: usize,
    },
    /// The mesh given to the encoder has no faces.
    NoFaces,
    /// The mesh data is invalid (non-finite positions, face index out of range).
    Mesh(MeshError),
    /// Not one normal per point.
    NormalCount {
        /// How many points were given.
        points: usize,
        /// How many normals were given.
        normals: usize,
    },
    /// A flat buffer does not have the length its shape needs.
    Length {
        /// Which buffer, such as `"the normals"`.
        what: &'static str,
        /// The length its shape needs.
        expected: usize,
        /// Its actual length.
        found: usize,
    },
    /// The sampler name in the manifest is unknown.
    UnknownSampler {
        /// The name as given.
        name: String,
    },
    /// The child selection name is unknown.
    UnknownSelection {
        /// The name as given.
        name: String,
    },
    /// The flow sampler failed (zero steps, non-finite noise or velocity).
    Flow(FlowError),
    /// The progress callback asked to stop.
    Cancelled,
    /// Fewer input points than the pipeline needs.
    TooFewPoints {
        /// How many points were given.
        found: usize,
        /// How many are needed.
        min: usize,
    },
    /// The input points cannot be used (all at one position, ...).
    Points(nexus_core::sample::SampleError),
    /// A k-d tree of points could not be built (none, or not finite).
    Spatial(nexus_core::metrics::MetricsError),
    /// All input points are at one position.
    NoExtent,
    /// An octree depth outside `1..=max`.
    Depth {
        /// The depth asked for.
        depth: u8,
        /// The vertex models' octree depth, the deepest they can grow.
        max: u8,
    },
    /// A face budget outside `1..=max`.
    FaceBudget {
        /// The budget asked for.
        faces: u64,
        /// The largest budget allowed.
        max: u32,
    },
    /// A topology sample count outside `1..=max`.
    TopologySamples {
        /// The count asked for.
        samples: usize,
        /// The largest count allowed.
        max: usize,
    },
    /// A count of yaw symmetries outside `1..=max`.
    Symmetries {
        /// The count asked for.
        symmetries: usize,
        /// [`nexus_core::symmetry::YAW_SYMMETRIES`].
        max: usize,
    },
    /// A minimum face probability outside `(0, 1)`.
    FaceProbability {
        /// The probability asked for.
        probability: f64,
    },
    /// A cover factor that is not a positive finite number.
    Cover {
        /// The factor asked for, in median vertex spacings.
        factor: f32,
    },
    /// A cover asked of vertices that no model generated.
    CoverWithoutModels,
    /// A vertex source other than `farthest` and `learned`.
    UnknownVertexSource {
        /// The name as given.
        name: String,
    },
    /// A topology source other than `predictor` and `latent`.
    UnknownTopologySource {
        /// The name as given.
        name: String,
    },
    /// The topology predictor's features cannot be computed from these
    /// vertices and points.
    Features(nexus_core::topology::features::FeatureError),
    /// A cap of faces per edge asked of the surface decoding, which keeps at
    /// most two by construction.
    FacesPerEdgeWithSurface,
    /// A surface decoding option out of its range, or its evidence unusable.
    Surface(nexus_core::surface::SurfaceError),
    /// The models generated too few vertices or no face.
    NothingGenerated {
        /// How many vertices the models generated.
        vertices: usize,
    },
    /// Decoding or orienting the generated topology failed (a cap was hit).
    Decode(nexus_core::topology::TopologyError),
    /// Orienting the decoded faces failed.
    Orient(nexus_core::orient::OrientError),
    /// Simplifying the decoded mesh failed.
    Simplify(nexus_core::simplify::SimplifyError),
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EngineError::Io { path, message } => write!(f, "reading {path}: {message}"),
            EngineError::MissingFile { file } => write!(f, "missing bundle file {file}"),
            EngineError::FileTooLarge { file, limit } => {
                write!(f, "bundle file {file} is larger than the limit of {limit} bytes")
            }
            EngineError::HashMismatch {
                file,
                expected,
                actual,
            } => write!(
                f,
                "sha256 mismatch for {file}: manifest says {expected}, file has {actual}"
            ),
            EngineError::InvalidManifest { message } => {
                write!(f, "invalid manifest.json: {message}")
            }
            EngineError::FormatVersion { found, expected } => write!(
                f,
                "bundle format {found:?} is not supported (this engine reads {expected:?})"
            ),
            EngineError::InvalidDims { message } => write!(f, "invalid bundle dims: {message}"),
            EngineError::ModelNotLoaded { model } => write!(
                f,
                "the bundle was loaded without the model {model}, which these options need"
            ),
            EngineError::MissingModel { model } => {
                write!(f, "the bundle manifest lists no model {model}")
            }
            EngineError::Onnx { model, message } => {
                write!(f, "model {model}: invalid ONNX: {}", one_line(message))
            }
            EngineError::WrongNames {
                model,
                kind,
                expected,
                found,
            } => write!(
                f,
                "model {model}: {kind} are {found:?}, expected {expected:?}"
            ),
            EngineError::WrongSpec {
                model,
                tensor,
                message,
            } => write!(f, "model {model}: tensor {tensor}: {message}"),
            EngineError::ShapeMismatch {
                model,
                tensor,
                expected,
                found,
            } => write!(
                f,
                "model {model}: tensor {tensor} has shape {found:?}, expected {expected}"
            ),
            EngineError::Run { model, message } => {
                write!(f, "model {model} failed: {}", one_line(message))
            }
            EngineError::OutputType { model, tensor } => {
                write!(f, "model {model}: output {tensor} is not float32")
            }
            EngineError::TooLarge { what, size, limit } => {
                write!(f, "{what} is {size}, above the limit of {limit}")
            }
            EngineError::NoFaces => f.write_str("the mesh has no faces to encode"),
            EngineError::Mesh(e) => write!(f, "invalid mesh: {e}"),
            EngineError::NormalCount { points, normals } => write!(
                f,
                "{normals} normals for {points} points: give one normal per point"
            ),
            EngineError::Length {
                what,
                expected,
                found,
            } => write!(f, "{what} has {found} values, expected {expected}"),
            EngineError::UnknownSampler { name } => write!(
                f,
                "unknown sampler {name:?} (expected euler, heun or dpm-solver-2)"
            ),
            EngineError::UnknownSelection { name } => write!(
                f,
                "unknown child selection {name:?} (expected threshold or budget)"
            ),
            EngineError::Flow(e) => write!(f, "flow sampling: {e}"),
            EngineError::Cancelled => f.write_str("cancelled"),
            EngineError::TooFewPoints { found, min } => {
                write!(f, "{found} input points, at least {min} are needed")
            }
            EngineError::Points(e) => write!(f, "invalid input points: {e}"),
            EngineError::Spatial(e) => write!(f, "invalid input points: {e}"),
            EngineError::NoExtent => f.write_str(
                "invalid input points: all points are at one position (the cloud has no extent)",
            ),
            EngineError::Depth { depth, max } => {
                write!(f, "depth {depth} is outside 1..={max}")
            }
            EngineError::FaceBudget { faces, max } => {
                write!(f, "face budget {faces} is outside 1..={max}")
            }
            EngineError::TopologySamples { samples, max } => {
                write!(f, "{samples} topology samples is outside 1..={max}")
            }
            EngineError::Symmetries { symmetries, max } => {
                write!(f, "{symmetries} symmetries is outside 1..={max}")
            }
            EngineError::Surface(e) => write!(f, "the surface decoding: {e}"),
            EngineError::FacesPerEdgeWithSurface => f.write_str(
                "faces per edge applies to the threshold decoding; the surface decoding keeps at most two",
            ),
            EngineError::FaceProbability { probability } => write!(
                f,
                "the minimum face probability {probability} is not strictly between 0 and 1"
            ),
            EngineError::Cover { factor } => write!(
                f,
                "the cover factor {factor} is not a positive number of vertex spacings"
            ),
            EngineError::CoverWithoutModels => f.write_str(
                "the cover fills the gaps of the learned vertices; farthest point sampling leaves none",
            ),
            EngineError::UnknownVertexSource { name } => write!(
                f,
                "unknown vertex source {name:?} (farthest or learned)"
            ),
            EngineError::UnknownTopologySource { name } => write!(
                f,
                "unknown topology source {name:?} (predictor or latent)"
            ),
            EngineError::Features(e) => write!(f, "the topology predictor's features: {e}"),
            EngineError::NothingGenerated { vertices } => write!(
                f,
                "the models generated no faces ({vertices} vertices); try another seed or a larger face budget"
            ),
            EngineError::Decode(e) => write!(f, "decoding the topology: {e}"),
            EngineError::Orient(e) => write!(f, "orienting the faces: {e}"),
            EngineError::Simplify(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for EngineError {}

impl From<MeshError> for EngineError {
    fn from(e: MeshError) -> Self {
        EngineError::Mesh(e)
    }
}

impl From<nexus_core::sample::SampleError> for EngineError {
    fn from(e: nexus_core::sample::SampleError) -> Self {
        EngineError::Points(e)
    }
}

impl From<nexus_core::metrics::MetricsError> for EngineError {
    fn from(e: nexus_core::metrics::MetricsError) -> Self {
        EngineError::Spatial(e)
    }
}

impl From<nexus_core::topology::TopologyError> for EngineError {
    fn from(e: nexus_core::topology::TopologyError) -> Self {
        EngineError::Decode(e)
    }
}

impl From<nexus_core::orient::OrientError> for EngineError {
    fn from(e: nexus_core::orient::OrientError) -> Self {
        EngineError::Orient(e)
    }
}

impl From<nexus_core::simplify::SimplifyError> for EngineError {
    fn from(e: nexus_core::simplify::SimplifyError) -> Self {
        EngineError::Simplify(e)
    }
}

impl From<nexus_core::topology::features::FeatureError> for EngineError {
    fn from(e: nexus_core::topology::features::FeatureError) -> Self {
        EngineError::Features(e)
    }
}

impl From<FlowError> for EngineError {
    fn from(e: FlowError) -> Self {
        EngineError::Flow(e)
    }
}

/// tract's error chains span lines; the engine's messages are one line.
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The full `{:?}` chain of an anyhow-style tract error, on one line.
pub(crate) fn tract_message(e: &tract_onnx::prelude::TractError) -> String {
    one_line(&format!("{e:#}"))
}
