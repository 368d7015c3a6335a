//! # nexus-core
//!
//! The deterministic half of Nexus (ACM TOG 2026): everything in the method
//! that is not a neural network. `no_std` + `alloc`, no I/O, no threads, no
//! global RNG: every random choice takes its source as an argument.
//!
//! ## Conventions
//!
//! These mirror `DESIGN.md` section 3 and are shared with the Python training
//! code and the JavaScript package, checked through `tests/golden/`.
//!
//! - **Normalization**: centre on the bounding-box centre, scale uniformly so
//!   the longest side spans `[-1, 1]` ([`mesh::normalize_positions`]).
//! - **Quantization** at depth `D` (1..=16, default 9):
//!   `q = clamp(floor((x + 1) / 2 * 2^D), 0, 2^D - 1)` per axis; the
//!   dequantized position is the cell centre `((q + 0.5) / 2^D) * 2 - 1`.
//!   Vertices in one cell merge, faces are remapped, degenerate and duplicate
//!   faces are dropped ([`mesh::quantize_mesh`]).
//! - **Octree**: a node at level `d` has coordinates `q >> (D - d)`; the root
//!   (level 0) is always occupied. Child index `k = 4*bx + 2*by + bz` from the
//!   child's low bits; bit `k` of the parent's occupancy byte marks child `k`.
//!   Nodes of a level are in Morton order (x the most significant bit of each
//!   triple), which is the canonical vertex order everywhere ([`octree`],
//!   [`morton`]).
//! - **Flow matching** (rectified flow, velocity prediction):
//!   `x_t = (1 - t) x0 + t e`, target `v = e - x0`; sampling integrates from
//!   `t = 1` (noise) to `t = 0`. Occupancy bits are analog bits `2b - 1`, read
//!   back with threshold 0; every parent keeps at least one child ([`flow`],
//!   [`occupancy`]).
//! - **Spacetime intervals**: an embedding is `z = [s, t]` with halves of
//!   equal width. Edge: `|s_u - s_v|^2 - |t_u - t_v|^2 > 0`. Face: the
//!   spatial minus the temporal squared area (Gram determinant) of
//!   `z_u - z_w, z_v - z_w`, positive, on a triangle of the edge graph
//!   ([`interval`], [`topology`]).
//! - **Symmetries**: the 8 signed permutations of `x` and `z` that keep `y`
//!   (the `yaw8` augmentation), in a fixed order ([`symmetry`]).
//!
//! ## Errors
//!
//! Bad data returns `Err` (one enum per module, wrapped by [`Error`]); no
//! function panics on user data. Caller bugs (mismatched slice lengths that a
//! safe wrapper has already checked) are `debug_assert!`s.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

extern crate alloc;
#[cfg(any(test, feature = "std"))]
extern crate std;

mod error;
pub mod flow;
pub mod interval;
mod math;
pub mod mesh;
pub mod metrics;
pub mod morton;
pub mod occupancy;
pub mod octree;
pub mod orient;
pub mod rng;
pub mod sample;
pub mod simplify;
pub mod spatial;
pub mod surface;
pub mod symmetry;
#[cfg(test)]
mod test_shapes;
pub mod topology;

pub use error::Error;
pub use mesh::Mesh;
pub use rng::Rng;
