//! The exact octree codec: vertex cells to occupancy bytes per level and back.
//!
//! A node at level `d` (`0..=D`) has coordinates `q >> (D - d)`. The root,
//! level 0, is always occupied. An occupied node of level `d - 1` owns one
//! occupancy byte whose bit `k = 4*bx + 2*by + bz` marks its child with low
//! bits `(bx, by, bz)`. Nodes of a level are in Morton order (x the most
//! significant bit of each triple), which is the order (parent, child index).
//! [`Octree::levels`]`[d]` holds the bytes of the occupied nodes of level `d`,
//! `d = 0..D`, so it has one byte for the root and the leaves own none.
//!
//! The container ([`Octree::to_bytes`], [`Octree::from_bytes`]) is, all
//! integers little-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `NXOT` |
//! | 4 | 1 | version, 1 |
//! | 5 | 1 | depth `D`, 1..=16 |
//! | 6 | 2 | reserved, 0 |
//! | 8 | 4 | vertex (leaf) count |
//! | 12 | 4 D | byte count of each level `0..D` |
//! | 12 + 4 D | ... | the level bytes, level 0 first |
//!
//! [`Octree::from_bytes`] is safe for untrusted input: every count is checked
//! against the bytes it describes before anything is allocated, and a bad
//! header, truncation, trailing bytes or inconsistent counts give an
//! [`OctreeError`], never a panic.

use alloc::vec::Vec;
use core::fmt;

use crate::mesh::{check_depth, dequantize_point, MeshError, MAX_DEPTH};
use crate::morton::{morton_decode, morton_encode};

/// The container's magic bytes.
pub const MAGIC: [u8; 4] = *b"NXOT";
/// The container version this crate writes and reads.
pub const VERSION: u8 = 1;
const HEADER_LEN: usize = 12;

/// Errors of the octree codec and container.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum OctreeError {
    /// The depth is outside `1..=16`.
    InvalidDepth(u8),
    /// A cell coordinate does not fit the grid of this depth.
    CellOutOfRange {
        /// The first such cell's index in the input.
        cell: usize,
        /// The depth encoded at.
        depth: u8,
    },
    /// There are no cells to encode.
    Empty,
    /// The container does not start with `NXOT`.
    BadMagic,
    /// The container version is not 1.
    UnsupportedVersion(u8),
    /// The reserved header field is not zero.
    BadReserved,
    /// The input ends before the `needed` bytes it announces.
    Truncated {
        /// The bytes needed, as far as the header and level table say.
        needed: u64,
        /// The input's length.
        available: usize,
    },
    /// Bytes follow the last level.
    TrailingBytes(usize),
    /// The number of levels does not match the depth.
    LevelCount {
        /// The levels present, or the level asked of [`Octree::level_tokens`].
        levels: usize,
        /// The octree's depth.
        depth: u8,
    },
    /// A level's byte count differs from its parent level's child count.
    InconsistentLevel {
        /// The level, 0 the root.
        level: usize,
        /// Its byte count.
        bytes: usize,
        /// The children its parent level marks.
        expected: u64,
    },
    /// An occupied node has no occupied child.
    EmptyNode {
        /// The level, 0 the root.
        level: usize,
        /// The node's index in the level, Morton order.
        node: usize,
    },
    /// The stated vertex count differs from the leaves the levels describe.
    VertexCount {
        /// The header's count.
        stated: u64,
        /// The leaves of the last level.
        actual: u64,
    },
}

impl fmt::Display for OctreeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OctreeError::InvalidDepth(d) => {
                write!(f, "octree depth {d} is outside 1..={MAX_DEPTH}")
            }
            OctreeError::CellOutOfRange { cell, depth } => {
                write!(f, "cell {cell} lies outside the 2^{depth} grid")
            }
            OctreeError::Empty => f.write_str("an octree needs at least one vertex"),
            OctreeError::BadMagic => f.write_str("not an octree container (bad magic)"),
            OctreeError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "octree container version {v} is not supported (expected {VERSION})"
                )
            }
            OctreeError::BadReserved => f.write_str("octree container reserved field is not zero"),
            OctreeError::Truncated { needed, available } => write!(
                f,
                "octree container truncated: needs {needed} bytes, has {available}"
            ),
            OctreeError::TrailingBytes(n) => {
                write!(f, "octree container has {n} trailing bytes")
            }
            OctreeError::LevelCount { levels, depth } => {
                write!(f, "octree has {levels} levels but depth {depth}")
            }
            OctreeError::InconsistentLevel {
                level,
                bytes,
                expected,
            } => write!(
                f,
                "octree level {level} has {bytes} bytes but its parents have {expected} children"
            ),
            OctreeError::EmptyNode { level, node } => {
                write!(f, "octree node {node} of level {level} has no children")
            }
            OctreeError::VertexCount { stated, actual } => write!(
                f,
                "octree container states {stated} vertices but its levels hold {actual}"
            ),
        }
    }
}

impl core::error::Error for OctreeError {}

impl From<MeshError> for OctreeError {
    fn from(e: MeshError) -> Self {
        match e {
            MeshError::InvalidDepth(d) => OctreeError::InvalidDepth(d),
            _ => OctreeError::Empty,
        }
    }
}

/// The child index `k = 4*bx + 2*by + bz` of a node from its coordinates.
pub fn child_index(q: [u32; 3]) -> u8 {
    (((q[0] & 1) << 2) | ((q[1] & 1) << 1) | (q[2] & 1)) as u8
}

/// A vertex octree: the occupancy bytes of each level, in Morton order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Octree {
    /// The quantization depth D, which is also the number of levels.
    pub depth: u8,
    /// `levels[d]` for `d = 0..depth`: one byte per occupied node of level `d`.
    pub levels: Vec<Vec<u8>>,
}

/// Sorts Morton codes of `bits` significant bits: an LSD radix sort with all
/// digit histograms taken in one pass and digits of at most 12 bits, far
/// faster than a comparison sort on 10^6-vertex inputs.
fn sort_codes(codes: &mut Vec<u64>, bits: u32) {
    if codes.windows(2).all(|w| w[0] <= w[1]) {
        return;
    }
    if codes.len() < 256 {
        codes.sort_unstable();
        return;
    }
    const MAX_DIGIT: u32 = 12;
    let passes = bits.div_ceil(MAX_DIGIT) as usize;
    let digit = bits.div_ceil(passes as u32);
    let mask = (1u64 << digit) - 1;
    let mut counts = alloc::vec![0usize; passes << digit];
    for &c in codes.iter() {
        for p in 0..passes {
            counts[(p << digit) + ((c >> (p as u32 * digit)) & mask) as usize] += 1;
        }
    }
    let mut buf = alloc::vec![0u64; codes.len()];
    for p in 0..passes {
        let shift = p as u32 * digit;
        let offsets = &mut counts[p << digit..(p + 1) << digit];
        let mut sum = 0;
        for c in offsets.iter_mut() {
            let n = *c;
            *c = sum;
            sum += n;
        }
        for &c in codes.iter() {
            let d = ((c >> shift) & mask) as usize;
            buf[offsets[d]] = c;
            offsets[d] += 1;
        }
        core::mem::swap(codes, &mut buf);
    }
}

/// Encodes vertex cells of a `2^depth` grid. Duplicates merge and the input
/// order does not matter.
pub fn encode_octree(cells: &[[u32; 3]], depth: u8) -> Result<Octree, OctreeError> {
    check_depth(depth)?;
    if cells.is_empty() {
        return Err(OctreeError::Empty);
    }
    let limit = 1u32 << depth;
    if let Some(cell) = cells.iter().position(|q| q.iter().any(|&c| c >= limit)) {
        return Err(OctreeError::CellOutOfRange { cell, depth });
    }
    let mut codes: Vec<u64> = cells.iter().map(|&q| morton_encode(q)).collect();
    sort_codes(&mut codes, 3 * depth as u32);
    codes.dedup();
    Ok(encode_sorted_codes(codes, depth))
}

/// Builds the levels from sorted unique leaf codes, finest level first: the
/// parents of a level are its codes shifted by 3, already sorted, so each
/// level costs one linear pass.
fn encode_sorted_codes(mut codes: Vec<u64>, depth: u8) -> Octree {
    let mut levels = alloc::vec![Vec::new(); depth as usize];
    for level in (0..depth as usize).rev() {
        let mut bytes = Vec::with_capacity(codes.len() / 2 + 1);
        let mut parents = 0;
        let mut i = 0;
        while i < codes.len() {
            let parent = codes[i] >> 3;
            let mut byte = 0u8;
            while i < codes.len() && codes[i] >> 3 == parent {
                byte |= 1 << (codes[i] & 7);
                i += 1;
            }
            bytes.push(byte);
            // Reuse the code buffer for the parent level in place.
            codes[parents] = parent;
            parents += 1;
        }
        codes.truncate(parents);
        levels[level] = bytes;
    }
    Octree { depth, levels }
}

impl Octree {
    /// Checks the structure: the depth, one root byte, each level holding
    /// exactly as many bytes as its parents have children, no empty node.
    /// Returns the number of leaves.
    pub fn validate(&self) -> Result<u64, OctreeError> {
        check_depth(self.depth)?;
        if self.levels.len() != self.depth as usize {
            return Err(OctreeError::LevelCount {
                levels: self.levels.len(),
                depth: self.depth,
            });
        }
        let mut expected = 1u64;
        for (level, bytes) in self.levels.iter().enumerate() {
            if bytes.len() as u64 != expected {
                return Err(OctreeError::InconsistentLevel {
                    level,
                    bytes: bytes.len(),
                    expected,
                });
            }
            if let Some(node) = bytes.iter().position(|&b| b == 0) {
                return Err(OctreeError::EmptyNode { level, node });
            }
            expected = bytes.iter().map(|b| b.count_ones() as u64).sum();
        }
        Ok(expected)
    }

    /// The number of vertices (leaves).
    pub fn vertex_count(&self) -> usize {
        self.levels
            .last()
            .map_or(0, |l| l.iter().map(|b| b.count_ones() as usize).sum())
    }

    /// The Morton codes of the occupied nodes of `level` (`0..=depth`).
    ///
    /// # Panics
    /// If `level > depth` (a caller bug).
    pub fn level_codes(&self, level: usize) -> Vec<u64> {
        assert!(level <= self.depth as usize, "level {level} > depth");
        let mut codes = alloc::vec![0u64];
        for bytes in &self.levels[..level] {
            codes = expand_children(&codes, bytes);
        }
        codes
    }

    /// Decodes the vertex cells, in Morton order.
    pub fn decode(&self) -> Result<Vec<[u32; 3]>, OctreeError> {
        self.validate()?;
        Ok(self
            .level_codes(self.depth as usize)
            .into_iter()
            .map(morton_decode)
            .collect())
    }

    /// The model's token view of level `level` (`1..=depth`): one token per
    /// occupied parent of level `level - 1`, with its coordinates and the
    /// occupancy byte of its 8 children.
    pub fn level_tokens(&self, level: usize) -> Result<LevelTokens, OctreeError> {
        self.validate()?;
        if level == 0 || level > self.depth as usize {
            return Err(OctreeError::LevelCount {
                levels: level,
                depth: self.depth,
            });
        }
        Ok(LevelTokens {
            level: level as u8,
            depth: self.depth,
            parents: self
                .level_codes(level - 1)
                .into_iter()
                .map(morton_decode)
                .collect(),
            occupancy: self.levels[level - 1].clone(),
        })
    }

    /// The container bytes (see the module doc).
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload: usize = self.levels.iter().map(Vec::len).sum();
        let mut out = Vec::with_capacity(HEADER_LEN + 4 * self.levels.len() + payload);
        out.extend_from_slice(&MAGIC);
        out.push(VERSION);
        out.push(self.depth);
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(self.vertex_count() as u32).to_le_bytes());
        for level in &self.levels {
            out.extend_from_slice(&(level.len() as u32).to_le_bytes());
        }
        for level in &self.levels {
            out.extend_from_slice(level);
        }
        out
    }

    /// Parses and validates a container. Safe for untrusted input.
    pub fn from_bytes(bytes: &[u8]) -> Result<Octree, OctreeError> {
        let truncated = |needed: u64| OctreeError::Truncated {
            needed,
            available: bytes.len(),
        };
        if bytes.len() < 4 {
            return Err(if MAGIC.starts_with(bytes) {
                truncated(HEADER_LEN as u64)
            } else {
                OctreeError::BadMagic
            });
        }
        if bytes[..4] != MAGIC {
            return Err(OctreeError::BadMagic);
        }
        if bytes.len() < HEADER_LEN {
            return Err(truncated(HEADER_LEN as u64));
        }
        if bytes[4] != VERSION {
            return Err(OctreeError::UnsupportedVersion(bytes[4]));
        }
        let depth = bytes[5];
        check_depth(depth)?;
        if bytes[6] != 0 || bytes[7] != 0 {
            return Err(OctreeError::BadReserved);
        }
        let stated = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as u64;
        let table_end = HEADER_LEN + 4 * depth as usize;
        if bytes.len() < table_end {
            return Err(truncated(table_end as u64));
        }
        let counts: Vec<u64> = bytes[HEADER_LEN..table_end]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64)
            .collect();
        // At most 16 counts below 2^32 each: the sum cannot overflow.
        let needed = table_end as u64 + counts.iter().sum::<u64>();
        if (bytes.len() as u64) < needed {
            return Err(truncated(needed));
        }
        if (bytes.len() as u64) > needed {
            return Err(OctreeError::TrailingBytes(
                (bytes.len() as u64 - needed) as usize,
            ));
        }
        let mut levels = Vec::with_capacity(depth as usize);
        let mut at = table_end;
        for &n in &counts {
            levels.push(bytes[at..at + n as usize].to_vec());
            at += n as usize;
        }
        let octree = Octree { depth, levels };
        let actual = octree.validate()?;
        if actual != stated {
            return Err(OctreeError::VertexCount { stated, actual });
        }
        Ok(octree)
    }
}

/// The codes of the occupied children of `codes` given their occupancy bytes,
/// in Morton order.
///
/// # Panics
/// If `bytes` is shorter than `codes` (a caller bug).
pub fn expand_children(codes: &[u64], bytes: &[u8]) -> Vec<u64> {
    let count: usize = bytes.iter().map(|b| b.count_ones() as usize).sum();
    let mut out = Vec::with_capacity(count);
    for (&code, &byte) in codes.iter().zip(bytes) {
        let mut b = byte;
        while b != 0 {
            let k = b.trailing_zeros() as u64;
            out.push((code << 3) | k);
            b &= b - 1;
        }
    }
    out
}

/// The vertex model's view of one level: occupied parents and their children.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelTokens {
    /// The level whose occupancy the tokens carry (`1..=depth`).
    pub level: u8,
    /// The octree's depth D.
    pub depth: u8,
    /// Integer coordinates of the parents at level `level - 1`, Morton order.
    pub parents: Vec<[u32; 3]>,
    /// The occupancy byte of each parent.
    pub occupancy: Vec<u8>,
}

impl LevelTokens {
    /// Parent centres in the common normalized frame `[-1, 1]^3`, the same
    /// for every level (the vertex model's RoPE input).
    pub fn parent_centres(&self) -> Vec<[f32; 3]> {
        let parent_level = self.level - 1;
        self.parents
            .iter()
            .map(|&q| node_centre(q, parent_level))
            .collect()
    }

    /// The child bits as analog bits `2b - 1`, `[N, 8]` row-major, bit `k`
    /// in column `k`.
    pub fn analog_bits(&self) -> Vec<f32> {
        self.occupancy
            .iter()
            .flat_map(|&b| (0..8).map(move |k| if b >> k & 1 == 1 { 1.0 } else { -1.0 }))
            .collect()
    }
}

/// The centre of a node of `level` in `[-1, 1]^3`; level 0 is the origin.
pub fn node_centre(q: [u32; 3], level: u8) -> [f32; 3] {
    if level == 0 {
        return [0.0; 3];
    }
    dequantize_point(q, level)
}

/// The integer coordinates of the children of `parents` given their
/// occupancy bytes, in Morton order when the parents are: the next level's
/// nodes during coarse-to-fine generation.
///
/// # Panics
/// If `occupancy` is shorter than `parents` (a caller bug).
pub fn child_cells(parents: &[[u32; 3]], occupancy: &[u8]) -> Vec<[u32; 3]> {
    let codes: Vec<u64> = parents.iter().map(|&q| morton_encode(q)).collect();
    expand_children(&codes, occupancy)
        .into_iter()
        .map(morton_decode)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupancy::{occupancy_expected_count, occupancy_from_analog};
    use alloc::vec;
    use proptest::prelude::*;

    #[test]
    fn two_vertices_by_hand() {
        // Depth 2, cells (0,0,0) and (3,1,2): level 1 nodes (0,0,0) -> k 0
        // and (1,0,1) -> k 5; children of (1,0,1): (3,1,2) has low bits
        // (1,1,0) -> k 6.
        let o = encode_octree(&[[3, 1, 2], [0, 0, 0], [3, 1, 2]], 2).unwrap();
        assert_eq!(
            o.levels,
            vec![vec![0b0010_0001], vec![0b0000_0001, 0b0100_0000]]
        );
        assert_eq!(o.decode().unwrap(), vec![[0, 0, 0], [3, 1, 2]]);
        let t = o.level_tokens(2).unwrap();
        assert_eq!(t.parents, vec![[0, 0, 0], [1, 0, 1]]);
        assert_eq!(t.parent_centres()[1], [0.5, -0.5, 0.5]);
        assert_eq!(
            &t.analog_bits()[8..],
            &[-1., -1., -1., -1., -1., -1., 1., -1.]
        );
        assert_eq!(
            child_cells(&t.parents, &t.occupancy),
            vec![[0, 0, 0], [3, 1, 2]]
        );
    }

    #[test]
    fn encode_rejects_bad_input() {
        assert_eq!(encode_octree(&[], 9), Err(OctreeError::Empty));
        assert_eq!(
            encode_octree(&[[0; 3]], 0),
            Err(OctreeError::InvalidDepth(0))
        );
        assert_eq!(
            encode_octree(&[[0; 3]], 17),
            Err(OctreeError::InvalidDepth(17))
        );
        assert_eq!(
            encode_octree(&[[0; 3], [0, 4, 0]], 2),
            Err(OctreeError::CellOutOfRange { cell: 1, depth: 2 })
        );
    }

    fn sample_octree() -> Octree {
        encode_octree(&[[1, 2, 3], [7, 7, 7], [0, 0, 1], [4, 0, 6]], 3).unwrap()
    }

    #[test]
    fn container_rejects_every_malformation() {
        let o = sample_octree();
        let bytes = o.to_bytes();
        assert_eq!(Octree::from_bytes(&bytes).unwrap(), o);
        let with = |f: &dyn Fn(&mut Vec<u8>)| {
            let mut b = bytes.clone();
            f(&mut b);
            Octree::from_bytes(&b)
        };
        assert_eq!(
            Octree::from_bytes(b""),
            Err(OctreeError::Truncated {
                needed: 12,
                available: 0
            })
        );
        assert_eq!(
            Octree::from_bytes(b"NX"),
            Err(OctreeError::Truncated {
                needed: 12,
                available: 2
            })
        );
        assert_eq!(Octree::from_bytes(b"PLY!"), Err(OctreeError::BadMagic));
        assert_eq!(with(&|b| b[0] = b'X'), Err(OctreeError::BadMagic));
        assert_eq!(with(&|b| b[4] = 2), Err(OctreeError::UnsupportedVersion(2)));
        assert_eq!(with(&|b| b[5] = 0), Err(OctreeError::InvalidDepth(0)));
        assert_eq!(with(&|b| b[5] = 200), Err(OctreeError::InvalidDepth(200)));
        assert_eq!(with(&|b| b[6] = 1), Err(OctreeError::BadReserved));
        assert_eq!(
            with(&|b| b[8] = 9),
            Err(OctreeError::VertexCount {
                stated: 9,
                actual: 4
            })
        );
        assert_eq!(
            with(&|b| b.truncate(b.len() - 1)),
            Err(OctreeError::Truncated {
                needed: bytes.len() as u64,
                available: bytes.len() - 1
            })
        );
        assert_eq!(
            with(&|b| b.truncate(14)),
            Err(OctreeError::Truncated {
                needed: 24,
                available: 14
            })
        );
        assert_eq!(with(&|b| b.push(0)), Err(OctreeError::TrailingBytes(1)));
        // A count of 2^32 - 1 must not allocate: it is checked against the length.
        assert!(matches!(
            with(&|b| b[12..16].copy_from_slice(&u32::MAX.to_le_bytes())),
            Err(OctreeError::Truncated { .. })
        ));
        // Move a byte between levels: the counts disagree with the parents.
        assert!(matches!(
            with(&|b| {
                b[12] = 2;
                b[16] -= 1;
            }),
            Err(OctreeError::InconsistentLevel { level: 0, .. })
        ));
        // An empty node.
        let last = bytes.len() - 1;
        assert_eq!(
            with(&|b| b[last] = 0),
            Err(OctreeError::EmptyNode { level: 2, node: 3 })
        );
    }

    #[test]
    fn tokens_reject_bad_levels() {
        let o = sample_octree();
        assert!(o.level_tokens(0).is_err());
        assert!(o.level_tokens(4).is_err());
        assert_eq!(o.level_tokens(1).unwrap().parents, vec![[0, 0, 0]]);
    }

    proptest! {
        #[test]
        fn codec_round_trip_is_exact(
            depth in 1u8..=16,
            raw in proptest::collection::vec(proptest::array::uniform3(any::<u32>()), 1..300),
        ) {
            let cells: Vec<[u32; 3]> = raw.iter().map(|q| q.map(|c| c % (1 << depth))).collect();
            let o = encode_octree(&cells, depth).unwrap();
            let decoded = o.decode().unwrap();
            // The decoded set is the input set, sorted by Morton code, unique.
            let mut expected = cells.clone();
            expected.sort_by_key(|&q| morton_encode(q));
            expected.dedup();
            prop_assert_eq!(&decoded, &expected);
            // Container round trip.
            prop_assert_eq!(Octree::from_bytes(&o.to_bytes()).unwrap(), o.clone());
            // Expanding the token view level by level regrows the leaves.
            let mut nodes = vec![[0u32; 3]];
            for level in 1..=depth as usize {
                let t = o.level_tokens(level).unwrap();
                prop_assert_eq!(&t.parents, &nodes);
                prop_assert_eq!(occupancy_from_analog(&t.analog_bits()), t.occupancy.clone());
                prop_assert_eq!(occupancy_expected_count(&t.analog_bits(), usize::MAX), t.occupancy.clone());
                nodes = child_cells(&t.parents, &t.occupancy);
            }
            prop_assert_eq!(nodes, decoded);
        }

        #[test]
        fn container_decoder_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            let mut b = bytes;
            if b.len() >= 6 && b[0] % 2 == 0 {
                b[..4].copy_from_slice(&MAGIC);
                b[4] = VERSION;
            }
            let _ = Octree::from_bytes(&b);
        }
    }
}
