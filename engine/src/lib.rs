//! `nexus-engine`: runs the shipped Nexus ONNX models with tract.
//!
//! A [`Bundle`] is a checked `manifest.json` plus model files (from a
//! directory or from memory); [`OnnxModel`] is one optimized tract plan with
//! checked input and output names and shapes. [`VertexModels`] (condition
//! encoder and vertex denoiser) grow the vertex octree level by level;
//! [`TopologyPredictor`] (or [`TopologyModels`], the topology autoencoder
//! and denoiser) gives the embeddings that core decodes into faces;
//! [`Pipeline`] chains them: points with normals in, oriented mesh out.
//!
//! ```no_run
//! use nexus_engine::{Bundle, GenerateOptions, Pipeline};
//! # fn main() -> Result<(), nexus_engine::EngineError> {
//! let pipeline = Pipeline::from_bundle(&Bundle::from_dir("models/nexus-tiny".as_ref())?)?;
//! # let (points, normals): (Vec<[f32; 3]>, Vec<[f32; 3]>) = (vec![], vec![]);
//! let options = GenerateOptions { faces: Some(800), seed: 7, ..GenerateOptions::default() };
//! let generated = pipeline.generate(&points, &normals, &options, &mut |progress| {
//!     eprintln!("{:?} {}/{}", progress.stage, progress.step, progress.steps);
//!     true // false cancels
//! })?;
//! println!("{} faces", generated.mesh.faces.len());
//! # Ok(())
//! # }
//! ```
#![warn(missing_docs)]

pub mod bundle;
pub mod contract;
pub mod error;
pub mod model;
pub mod pipeline;
pub mod points;
pub mod predictor;
pub mod progress;
pub mod topology;
pub mod vertex;

pub use bundle::{Bundle, Dims, Manifest};
pub use contract::ModelKind;
pub use error::EngineError;
pub use model::OnnxModel;
pub use pipeline::{GenerateOptions, Generated, Pipeline, TopologySource};
pub use predictor::TopologyPredictor;
pub use progress::{Progress, Stage};
pub use topology::TopologyModels;
pub use vertex::VertexModels;
