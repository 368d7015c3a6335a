//! Morton codes of grid cells: the canonical vertex order of the octree,
//! the quantized mesh and the generated levels. Kept apart from
//! [`crate::octree`] so that [`crate::mesh`] can sort cells without
//! depending on the codec.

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

/// Gathers every third bit of `x` into the low 21 bits (inverse of `spread3`).
fn compact3(x: u64) -> u32 {
    let mut x = x & 0x1249_2492_4924_9249;
    x = (x | (x >> 2)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x >> 4)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x >> 8)) & 0x001f_0000_ff00_00ff;
    x = (x | (x >> 16)) & 0x001f_0000_0000_ffff;
    x = (x | (x >> 32)) & 0x1f_ffff;
    x as u32
}

/// The Morton code of a cell: bits interleaved with x the most significant
/// of each triple, so that code order is (parent order, child index). The
/// code of a node at level `d` is the leaf code shifted right by `3 (D - d)`.
pub fn morton_encode(q: [u32; 3]) -> u64 {
    (spread3(q[0]) << 2) | (spread3(q[1]) << 1) | spread3(q[2])
}

/// The cell of a Morton code (inverse of [`morton_encode`]).
pub fn morton_decode(code: u64) -> [u32; 3] {
    [compact3(code >> 2), compact3(code >> 1), compact3(code)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::octree::child_index;

    #[test]
    fn morton_order_puts_x_in_the_high_bit() {
        assert_eq!(morton_encode([1, 0, 0]), 4);
        assert_eq!(morton_encode([0, 1, 0]), 2);
        assert_eq!(morton_encode([0, 0, 1]), 1);
        assert_eq!(morton_encode([2, 0, 0]), 32);
        assert_eq!(morton_encode([0xffff; 3]), (1u64 << 48) - 1);
        assert_eq!(child_index([3, 2, 1]), 0b101);
        for q in [[0, 0, 0], [5, 9, 1023], [65535, 1, 40000]] {
            assert_eq!(morton_decode(morton_encode(q)), q);
        }
    }
}
