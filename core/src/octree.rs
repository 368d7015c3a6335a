//! The exact octree codec (being written).

use core::fmt;

/// Errors of the octree codec and container.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum OctreeError {
    Unimplemented,
}

impl fmt::Display for OctreeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("not implemented")
    }
}

impl core::error::Error for OctreeError {}

/// Spreads the low 21 bits of `v` to every third bit.
fn spread3(v: u32) -> u64 {
    let mut x = (v as u64) & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// The Morton code of a cell: bits interleaved with x the most significant
/// of each triple, so that code order is (parent order, child index).
pub fn morton_encode(q: [u32; 3], depth: u8) -> u64 {
    let _ = depth;
    (spread3(q[0]) << 2) | (spread3(q[1]) << 1) | spread3(q[2])
}
