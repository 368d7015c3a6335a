//! `nexus-wasm`: the WebAssembly bindings of Nexus (wasm-bindgen).
//!
//! It binds the useful parts of `nexus-core` and `nexus-formats` (mesh files,
//! surface sampling, the octree codec, topology decoding, orientation,
//! metrics) and of `nexus-engine` (model bundles from bytes, the topology
//! models and the generation pipeline). The JavaScript package in `web/`
//! wraps these raw exports; use that, not this crate, from an application.
//!
//! Conventions at the boundary:
//! - positions are flat `Float32Array`s `[x0, y0, z0, x1, ...]`, triangles
//!   flat `Uint32Array`s `[a0, b0, c0, a1, ...]`; data is copied in and out;
//! - every error is a JS `Error` whose message is the Rust error's
//!   `Display` (one line);
//! - library code does not panic on user data. Should a panic happen
//!   anyway, the hook installed at start-up prints it with `console.error`
//!   and keeps the message for [`take_panic_message`], so the JS layer can
//!   turn the `WebAssembly.RuntimeError` it sees into an `Error` that says
//!   what went wrong. An instance that panicked must be replaced: the JS
//!   layer does that.
//!
//! Build with `-C target-feature=+simd128` (`.cargo/config.toml` sets it):
//! tract's matrix kernels are about twice as fast with it.
#![warn(missing_docs)]

mod convert;
mod engine;
mod files;
mod geometry;
mod octree;
mod panic;
mod topology;

pub use engine::{ModelBundle, Pipeline, TopologyModels};
pub use files::{read_mesh, write_mesh};
pub use geometry::{
    chamfer_distance, evaluate_meshes, farthest_point_sampling, mesh_info, normalize, orient_faces,
    sample_surface, MAX_SAMPLES,
};
pub use octree::{decode_octree, encode_octree};
pub use panic::{take_panic_message, test_panic};
pub use topology::decode_topology;

use wasm_bindgen::prelude::*;

/// The version of this crate (and of the workspace).
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}
