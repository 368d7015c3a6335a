//! `nexus-engine`: runs the shipped Nexus ONNX models with tract.
//!
//! A [`Bundle`] is a checked `manifest.json` plus model files (from a
//! directory or from memory); [`OnnxModel`] is one optimized tract plan with
//! checked input and output names and shapes; [`TopologyModels`] wraps the
//! topology autoencoder and denoiser of the issue-3 contract, and drives the
//! denoiser through `nexus_core::flow::sample_flow`.

pub mod bundle;
pub mod error;
pub mod model;
pub mod topology;

pub use bundle::{Bundle, Dims, Manifest};
pub use error::EngineError;
pub use model::OnnxModel;
pub use topology::TopologyModels;
