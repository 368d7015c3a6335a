//! `nexus-engine`: runs the shipped Nexus ONNX models with tract.
//!
//! A [`Bundle`] is a checked `manifest.json` plus model files (from a
//! directory or from memory); [`OnnxModel`] is one optimized tract plan with
//! checked input and output names and shapes; [`TopologyModels`] wraps the
//! topology autoencoder and denoiser of the issue-3 contract, and drives the
//! denoiser through `nexus_core::flow::sample_flow`.
//!
//! ```no_run
//! use nexus_engine::{Bundle, TopologyModels};
//! # fn main() -> Result<(), nexus_engine::EngineError> {
//! let models = TopologyModels::from_bundle(&Bundle::from_dir("models/topology-tiny".as_ref())?)?;
//! // Quantized cell centres in [-1, 1] and their faces.
//! let positions = [[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.0, 0.5, 0.0]];
//! let latents = models.encode(&positions, &[[0, 1, 2]])?;
//! let (edge, face) = models.decode(&latents, &positions)?;
//! let generated = models.generate_latents(&positions, 20, models.flow.sampler, 0)?;
//! # let _ = (edge, face, generated);
//! # Ok(())
//! # }
//! ```

pub mod bundle;
pub mod error;
pub mod model;
pub mod pipeline;
pub mod progress;
pub mod topology;
pub mod vertex;

pub use bundle::{Bundle, Dims, Manifest};
pub use error::EngineError;
pub use model::OnnxModel;
pub use pipeline::{GenerateOptions, Generated, Pipeline};
pub use progress::{Progress, Stage};
pub use topology::TopologyModels;
pub use vertex::VertexModels;
