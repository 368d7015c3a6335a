//! Occupancy readers of coarse-to-fine generation: analog child bits, as the
//! vertex denoiser predicts them, back to occupancy bytes ([`Selection`]),
//! and the denoiser's `near` input ([`child_distances`]). Apart from the
//! exact codec ([`crate::octree`]), which needs neither the model's readout
//! nor the nearest-neighbour search ([`crate::spatial`]).

use alloc::vec::Vec;

use crate::math;
use crate::morton::{morton_decode, morton_encode};
use crate::octree::node_centre;
use crate::spatial::KdTree;

/// For each node of level `level - 1` and each child bit `k`, the distance
/// from the child's centre at `level` to the nearest point of `tree`, in
/// units of the child's cell side `2 / 2^level`; row-major `[N, 8]`.
///
/// This is the vertex denoiser's `near` input: a direct, local view of the
/// point cloud at every level (Python: `geometry.child_distances`). The
/// squared distance is taken in f64 and rounded to f32 once.
pub fn child_distances(parents: &[[u32; 3]], level: u8, tree: &KdTree) -> Vec<f32> {
    let scale = f64::from(1u32 << level.min(31)) / 2.0;
    let mut out = Vec::with_capacity(parents.len() * 8);
    for &q in parents {
        let first_child = morton_encode(q) << 3;
        for k in 0..8u64 {
            let child = morton_decode(first_child | k);
            let (_, d2) = tree.nearest(node_centre(child, level));
            out.push((math::sqrt64(d2) * scale) as f32);
        }
    }
    out
}

/// Reads analog child bits `[N, 8]` back to occupancy bytes (threshold 0).
/// Every parent keeps at least one child: if no value is positive, the
/// child with the largest value is set (the first on ties; NaN counts as
/// smallest).
pub fn occupancy_from_analog(values: &[f32]) -> Vec<u8> {
    debug_assert!(values.len() % 8 == 0);
    values
        .chunks_exact(8)
        .map(|row| {
            let byte = (0..8)
                .filter(|&k| row[k] > 0.0)
                .fold(0u8, |b, k| b | 1 << k);
            if byte == 0 {
                1 << largest(row)
            } else {
                byte
            }
        })
        .collect()
}

/// Reads analog child bits `[N, 8]` back to occupancy bytes keeping the
/// model's expected child count, at most `max_nodes`: with
/// `p = clamp((v + 1) / 2, 0, 1)` and `K = min(round(sum p), max_nodes)`,
/// every parent keeps its largest child (as in [`occupancy_from_analog`]),
/// then the `K - N` largest other values are added (the lower index on
/// ties, NaN never), so `max(N, K)` children in all.
///
/// Why: one Euler step returns about `E[bits] = 2p - 1`, so threshold 0
/// keeps only the children with `p > 1/2` and undershoots wherever the model
/// is unsure, while the expected count overshoots as errors compound over
/// the levels. A level never needs more nodes than the vertices asked for,
/// so `max_nodes` (the face budget's vertices) caps it. Python:
/// `vertex/sample.py`'s `budget_mask`.
pub fn occupancy_expected_count(values: &[f32], max_nodes: usize) -> Vec<u8> {
    debug_assert!(values.len() % 8 == 0);
    let parents = values.len() / 8;
    let expected: f64 = values
        .iter()
        .filter(|v| !v.is_nan())
        .map(|&v| f64::from(((v + 1.0) / 2.0).clamp(0.0, 1.0)))
        .sum();
    let keep = (math::floor64(expected + 0.5) as usize).min(max_nodes);
    let mut bytes: Vec<u8> = values
        .chunks_exact(8)
        .map(|row| 1 << largest(row))
        .collect();
    let mut rest: Vec<usize> = (0..values.len())
        .filter(|&i| bytes[i / 8] & 1 << (i % 8) == 0 && !values[i].is_nan())
        .collect();
    // stable: equal values keep index order
    rest.sort_by(|&a, &b| {
        values[b]
            .partial_cmp(&values[a])
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    for &i in rest.iter().take(keep.saturating_sub(parents)) {
        bytes[i / 8] |= 1 << (i % 8);
    }
    bytes
}

/// The index of a row's largest value: the first on ties, NaN smallest.
fn largest(row: &[f32]) -> usize {
    let mut best = 0;
    for k in 1..row.len() {
        if row[k] > row[best] || row[best].is_nan() && !row[k].is_nan() {
            best = k;
        }
    }
    best
}

/// How analog child bits become occupancy: the bundle's
/// `sampler.vertex.selection` (`"threshold"` or `"budget"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Selection {
    /// Bits above 0: [`occupancy_from_analog`].
    #[default]
    Threshold,
    /// The expected count of the likeliest children, at most the budget's
    /// vertices per level: [`occupancy_expected_count`].
    Budget,
}

impl Selection {
    /// The manifest name of each selection.
    pub const NAMES: [&'static str; 2] = ["threshold", "budget"];

    /// The selection of a manifest name; `None` for an unknown one.
    pub fn from_name(name: &str) -> Option<Selection> {
        match name {
            "threshold" => Some(Selection::Threshold),
            "budget" => Some(Selection::Budget),
            _ => None,
        }
    }

    /// The manifest name, one of [`Selection::NAMES`].
    pub fn name(self) -> &'static str {
        match self {
            Selection::Threshold => "threshold",
            Selection::Budget => "budget",
        }
    }

    /// Occupancy bytes of analog child bits `[N, 8]`; `max_nodes` is the
    /// budget's vertex count (unused by [`Selection::Threshold`]).
    pub fn occupancy(self, values: &[f32], max_nodes: usize) -> Vec<u8> {
        match self {
            Selection::Threshold => occupancy_from_analog(values),
            Selection::Budget => occupancy_expected_count(values, max_nodes),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    #[test]
    fn child_distances_are_in_child_cells_and_in_bit_order() {
        // the root's children are the octants: centres at +-0.5, side 1
        let tree = KdTree::new(&[[0.5, 0.5, 0.5]]).unwrap();
        let d = child_distances(&[[0, 0, 0]], 1, &tree);
        assert_eq!(d.len(), 8);
        assert_eq!(d[7], 0.0);
        assert!((d[0] - 3f32.sqrt()).abs() < 1e-6);
        // bit 4 is +x: it differs from the point in y and z
        assert!((d[4] - 2f32.sqrt()).abs() < 1e-6);
        // level 3 children of node (1, 2, 3) of level 2: side 0.25
        let p = [0.1f32, -0.2, 0.7];
        let tree = KdTree::new(&[p]).unwrap();
        let d = child_distances(&[[1, 2, 3]], 3, &tree);
        for (k, &got) in d.iter().enumerate() {
            let k = k as u32;
            let c = node_centre([2 + (k >> 2 & 1), 4 + (k >> 1 & 1), 6 + (k & 1)], 3);
            let want = (0..3).map(|a| (c[a] - p[a]).powi(2)).sum::<f32>().sqrt() / 0.25;
            assert!((got - want).abs() < 1e-5, "bit {k}: {got} vs {want}");
        }
    }

    #[test]
    fn analog_readback_keeps_one_child() {
        let mut v = vec![-1.0f32; 16];
        v[3] = 0.5;
        v[8 + 6] = -0.1;
        v[8 + 2] = -0.2;
        assert_eq!(occupancy_from_analog(&v), vec![1 << 3, 1 << 6]);
        let mut nan = vec![f32::NAN; 8];
        nan[5] = -3.0;
        assert_eq!(occupancy_from_analog(&nan), vec![1 << 5]);
        assert_eq!(occupancy_from_analog(&[f32::NAN; 8]), vec![1]);
    }

    #[test]
    fn expected_count_keeps_the_likeliest() {
        // p = 1/2 on the first row: 4 expected children, the largest of each
        // row first, then the first two others of the first row on ties
        let mut v = vec![0.0f32; 8];
        v.extend([-1.0f32; 8]);
        assert_eq!(occupancy_expected_count(&v, usize::MAX), vec![0b0111, 1]);
        assert_eq!(occupancy_expected_count(&v, 3), vec![0b0011, 1]);
        assert_eq!(occupancy_expected_count(&v, 0), vec![1, 1]);
        assert_eq!(occupancy_from_analog(&v), vec![1, 1]);
        // p = 0.3 on the first row: 2.4 -> 2, one child per parent
        let mut v = vec![-0.4f32; 8];
        v.extend([-1.0f32; 8]);
        assert_eq!(occupancy_expected_count(&v, usize::MAX), vec![1, 1]);
        // 2.35 expected: one per parent, each its largest; NaN adds nothing
        let mut v = vec![-1.0f32; 16];
        v[2] = 0.2;
        v[8 + 7] = 0.9;
        v[8 + 1] = 0.6;
        v[5] = f32::NAN;
        assert_eq!(
            occupancy_expected_count(&v, usize::MAX),
            vec![1 << 2, 1 << 7]
        );
        // 3.2 expected: the third child is the largest of the rest
        v[4] = 0.7;
        assert_eq!(
            occupancy_expected_count(&v, usize::MAX),
            vec![1 << 4, 1 << 7 | 1 << 1]
        );
        assert_eq!(occupancy_expected_count(&[f32::NAN; 8], 9), vec![1]);
        for name in Selection::NAMES {
            assert_eq!(Selection::from_name(name).map(Selection::name), Some(name));
        }
        assert_eq!(Selection::from_name("median"), None);
    }
}
