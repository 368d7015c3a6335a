//! The eight symmetries of the quantization grid about the up axis `y`: the
//! training augmentation `yaw8` (`training/nexus_training/data.py`) and the
//! symmetric ensembles of the round trip (ours, not the paper's).
//!
//! Each is a signed permutation that keeps `y`, so it maps cell centres onto
//! cell centres (the grid is symmetric about 0) and an image of a quantized
//! mesh is a quantized mesh, vertex order and faces unchanged. Symmetry `k`
//! (`0..8`, `0` the identity) swaps `x` and `z` when `k / 4 == 1`, then
//! negates `x` when bit 1 of `k` is set and `z` when bit 0 is: the order of
//! Python's `symmetry_matrices("yaw8")`, pinned by `tests/golden/symmetries.json`.

/// How many symmetries [`yaw_symmetry`] has.
pub const YAW_SYMMETRIES: usize = 8;

/// The image of `p` under symmetry `k` of the square about `y` (`k` is taken
/// modulo [`YAW_SYMMETRIES`]).
pub fn yaw_symmetry(k: usize, p: [f32; 3]) -> [f32; 3] {
    let k = k % YAW_SYMMETRIES;
    let (x, z) = if k / 4 == 1 {
        (p[2], p[0])
    } else {
        (p[0], p[2])
    };
    let sign = |bit: usize| if k & bit != 0 { -1.0 } else { 1.0 };
    [sign(2) * x, p[1], sign(1) * z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{dequantize_point, quantize_point};

    #[test]
    fn the_symmetries_are_distinct_keep_y_and_start_with_the_identity() {
        let p = [0.25, -0.5, 0.75];
        let images: alloc::vec::Vec<[f32; 3]> =
            (0..YAW_SYMMETRIES).map(|k| yaw_symmetry(k, p)).collect();
        assert_eq!(images[0], p);
        for (i, a) in images.iter().enumerate() {
            assert_eq!(a[1], p[1]);
            assert!(images[i + 1..].iter().all(|b| b != a), "{a:?} repeats");
        }
        assert_eq!(yaw_symmetry(YAW_SYMMETRIES + 3, p), images[3]);
    }

    #[test]
    fn a_cell_centre_maps_onto_a_cell_centre() {
        for depth in [1u8, 9, 16] {
            let n = 1u32 << depth;
            for cell in [[0, 1, 2], [n - 1, n / 2, 3], [n / 3, 0, n - 2]] {
                let c = dequantize_point(cell.map(|c| c % n), depth);
                for k in 0..YAW_SYMMETRIES {
                    let image = yaw_symmetry(k, c);
                    let back = dequantize_point(quantize_point(image, depth), depth);
                    assert_eq!(back, image, "depth {depth}, cell {cell:?}, symmetry {k}");
                }
            }
        }
    }
}
