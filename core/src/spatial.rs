//! Exact nearest-neighbour search over 3D points ([`KdTree`]), apart from the
//! metrics since the sampler, the surface evidence and the occupancy readers
//! use it too. Its errors stay [`MetricsError`]s.

use alloc::vec::Vec;

use crate::mesh::{check_finite, MeshError};
use crate::metrics::MetricsError;

/// Largest number of points in a leaf of the [`KdTree`].
const MAX_LEAF: usize = 12;

/// A point of the tree with its index in the input.
#[derive(Clone, Copy, Debug)]
struct Entry {
    p: [f32; 3],
    index: u32,
}

/// A k-d tree over 3D points for exact nearest-neighbour queries.
///
/// The tree is implicit and complete: node `i` has children `2i + 1` and
/// `2i + 2`, a node over `lo..hi` splits at `mid = lo + (hi - lo) / 2` on the
/// axis of largest extent (median by `select_nth_unstable`), and all leaves
/// sit at the same depth with at most 12 points. The points are
/// stored reordered in one flat array, so only the split planes are kept per
/// node. Build is `O(N log N)`.
#[derive(Clone, Debug)]
pub struct KdTree {
    entries: Vec<Entry>,
    /// Split coordinate of each internal node.
    splits: Vec<f32>,
    /// Split axis of each internal node.
    axes: Vec<u8>,
    /// Number of internal levels; nodes at this depth are leaves.
    depth: u32,
}

fn dist2(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d: [f64; 3] = core::array::from_fn(|k| a[k] as f64 - b[k] as f64);
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

impl KdTree {
    /// A tree over `points`; `Err` when empty or not finite.
    pub fn new(points: &[[f32; 3]]) -> Result<KdTree, MetricsError> {
        Self::named(points, "input")
    }

    pub(crate) fn named(points: &[[f32; 3]], which: &'static str) -> Result<KdTree, MetricsError> {
        if points.is_empty() {
            return Err(MetricsError::EmptyPoints { which });
        }
        if points.len() > u32::MAX as usize {
            return Err(MetricsError::TooManyPoints(points.len()));
        }
        if let Err(MeshError::NonFinite { vertex }) = check_finite(points) {
            return Err(MetricsError::NonFinite {
                which,
                index: vertex,
            });
        }
        let mut depth = 0;
        while points.len().div_ceil(1 << depth) > MAX_LEAF {
            depth += 1;
        }
        let internal = (1usize << depth) - 1;
        let mut tree = KdTree {
            entries: points
                .iter()
                .enumerate()
                .map(|(i, &p)| Entry { p, index: i as u32 })
                .collect(),
            splits: alloc::vec![0.0; internal],
            axes: alloc::vec![0; internal],
            depth,
        };
        tree.build(0, 0, points.len(), 0);
        Ok(tree)
    }

    fn build(&mut self, node: usize, lo: usize, hi: usize, level: u32) {
        if level == self.depth {
            return;
        }
        let range = &mut self.entries[lo..hi];
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for e in range.iter() {
            for k in 0..3 {
                min[k] = min[k].min(e.p[k]);
                max[k] = max[k].max(e.p[k]);
            }
        }
        let extent = |k: usize| max[k] as f64 - min[k] as f64;
        let axis = (1..3).fold(0, |best, k| if extent(k) > extent(best) { k } else { best });
        let mid = (hi - lo) / 2;
        range.select_nth_unstable_by(mid, |a, b| a.p[axis].total_cmp(&b.p[axis]));
        self.splits[node] = range[mid].p[axis];
        self.axes[node] = axis as u8;
        let mid = lo + mid;
        self.build(2 * node + 1, lo, mid, level + 1);
        self.build(2 * node + 2, mid, hi, level + 1);
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Always false: a tree has at least one point.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The input index of the point nearest to `q` and its squared distance.
    /// Ties between equally near points go to any one of them. `q` should
    /// be finite; for a NaN query the answer is some point, distance NaN or
    /// infinite.
    pub fn nearest(&self, q: [f32; 3]) -> (usize, f64) {
        let first = self.entries[0];
        let mut best = Best((first.index, dist2(q, first.p)));
        self.search(0, 0, self.entries.len(), 0, q, &mut best);
        (best.0 .0 as usize, best.0 .1)
    }

    /// The input indices of the `k` points nearest to `q` with their squared
    /// distances, nearest first (fewer when the tree has fewer points).
    ///
    /// The order is total and independent of the tree's shape: by squared
    /// distance (`f64`, from the `f32` coordinates), ties by input index, and
    /// the `k` returned are the first `k` points of that order (so a tie at
    /// the `k`-th goes to the lower indices): an order that the training
    /// code reproduces, so the predictor's features
    /// ([`crate::topology::features`]) are built on it. A query with NaN or
    /// infinite coordinates gets no points.
    pub fn nearest_k(&self, q: [f32; 3], k: usize) -> Vec<(usize, f64)> {
        let mut best = BestK {
            k,
            found: Vec::with_capacity(k + 1),
        };
        if k > 0 {
            self.search(0, 0, self.entries.len(), 0, q, &mut best);
        }
        best.found
            .into_iter()
            .map(|(i, d)| (i as usize, d))
            .collect()
    }

    fn search(
        &self,
        node: usize,
        lo: usize,
        hi: usize,
        level: u32,
        q: [f32; 3],
        best: &mut impl Found,
    ) {
        if level == self.depth {
            for e in &self.entries[lo..hi] {
                best.offer(e.index, dist2(q, e.p));
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let axis = self.axes[node] as usize;
        // Points left of `mid` have coordinate <= split, right ones >= split,
        // so the far side is at least |diff| away on this axis alone.
        let diff = q[axis] as f64 - self.splits[node] as f64;
        let (left, right) = ((2 * node + 1, lo, mid), (2 * node + 2, mid, hi));
        let (near, far) = if diff < 0.0 {
            (left, right)
        } else {
            (right, left)
        };
        self.search(near.0, near.1, near.2, level + 1, q, best);
        // Every far point has a squared distance of at least `diff^2` (the
        // rounded sums of squares are monotone), so this skips none it wants.
        if best.wants(diff * diff) {
            self.search(far.0, far.1, far.2, level + 1, q, best);
        }
    }
}

/// What a [`KdTree`] search keeps of the points it visits.
trait Found {
    /// Whether a point at squared distance `d2` (or farther) could still be
    /// kept: the far side of a split is searched only then.
    fn wants(&self, d2: f64) -> bool;
    fn offer(&mut self, index: u32, d2: f64);
}

/// The nearest point so far.
struct Best((u32, f64));

impl Found for Best {
    fn wants(&self, d2: f64) -> bool {
        d2 < self.0 .1
    }
    fn offer(&mut self, index: u32, d2: f64) {
        if d2 < self.0 .1 {
            self.0 = (index, d2);
        }
    }
}

/// `(d2, index)` before `(e2, other)` in the order of [`KdTree::nearest_k`].
#[inline]
fn before(d2: f64, index: u32, e2: f64, other: u32) -> bool {
    d2 < e2 || (d2 == e2 && index < other)
}

/// The `k` first points so far in the order of [`KdTree::nearest_k`]
/// (squared distance, then index), in that order.
struct BestK {
    k: usize,
    found: Vec<(u32, f64)>,
}

impl Found for BestK {
    fn wants(&self, d2: f64) -> bool {
        // A point exactly as far as the k-th may still have a lower index.
        self.found.len() < self.k || self.found.last().is_some_and(|&(_, last)| d2 <= last)
    }
    fn offer(&mut self, index: u32, d2: f64) {
        let keep = if self.found.len() < self.k {
            d2 < f64::INFINITY // neither NaN nor infinite
        } else {
            self.found
                .last()
                .is_some_and(|&(j, last)| before(d2, index, last, j))
        };
        if keep {
            let at = self
                .found
                .partition_point(|&(j, e2)| before(e2, j, d2, index));
            self.found.insert(at, (index, d2));
            self.found.truncate(self.k);
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    //! Brute-force references, shared with the metrics' tests.
    use super::*;
    use alloc::vec;
    use proptest::prelude::*;

    pub(crate) fn brute_nearest(points: &[[f32; 3]], q: [f32; 3]) -> f64 {
        points
            .iter()
            .map(|&p| {
                let d: [f64; 3] = core::array::from_fn(|k| q[k] as f64 - p[k] as f64);
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            })
            .min_by(f64::total_cmp)
            .unwrap()
    }

    /// The first `k` points by (squared distance, index), by sorting them all.
    fn brute_nearest_k(points: &[[f32; 3]], q: [f32; 3], k: usize) -> Vec<(usize, f64)> {
        let mut all: Vec<(usize, f64)> = points
            .iter()
            .enumerate()
            .map(|(i, &p)| (i, dist2(q, p)))
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        all.truncate(k);
        all
    }

    #[test]
    fn nearest_k_breaks_ties_by_index_on_a_grid() {
        // A 7 x 7 x 7 grid of depth-9 cell centres in a scrambled order: every
        // point has 6 neighbours at one distance, 12 at the next, ... so the
        // k-th is almost always a tie, settled by index only.
        let side = 7u32;
        let mut points: Vec<[f32; 3]> = (0..side * side * side)
            .map(|c| {
                let q = [c / (side * side), c / side % side, c % side];
                crate::mesh::dequantize_point(q.map(|a| a + 250), 9)
            })
            .collect();
        let mut rng = crate::rng::Rng::new(7);
        for i in (1..points.len()).rev() {
            points.swap(i, rng.below(i as u64 + 1) as usize);
        }
        let tree = KdTree::new(&points).unwrap();
        let mut ties = 0;
        for (i, &q) in points.iter().enumerate() {
            for k in [1, 2, 7, 16, 19, 27, 40] {
                let got = tree.nearest_k(q, k);
                assert_eq!(got, brute_nearest_k(&points, q, k), "point {i}, k {k}");
                assert_eq!(got[0], (i, 0.0));
                let next = brute_nearest_k(&points, q, k + 1);
                ties += usize::from(next.len() > k && next[k].1 == next[k - 1].1);
            }
        }
        assert!(ties > points.len() * 3, "{ties} ties at the k-th");
        // a query off the grid, equally far from the 8 corners of a cell
        let c = points[0];
        let h = 1.0 / 512.0;
        let q = [c[0] + h, c[1] + h, c[2] + h];
        assert_eq!(tree.nearest_k(q, 5), brute_nearest_k(&points, q, 5));
        assert!(tree.nearest_k([f32::NAN, 0.0, 0.0], 3).is_empty());
    }

    pub(crate) fn point() -> impl Strategy<Value = [f32; 3]> {
        prop_oneof![
            // A coarse grid: many duplicates and exact ties.
            proptest::array::uniform3(-3i8..3).prop_map(|p| p.map(f32::from)),
            proptest::array::uniform3(-10.0f32..10.0),
        ]
    }

    proptest! {
        #[test]
        fn kd_tree_matches_brute_force(
            points in proptest::collection::vec(point(), 1..300),
            queries in proptest::collection::vec(point(), 1..30),
        ) {
            let tree = KdTree::new(&points).unwrap();
            prop_assert_eq!(tree.len(), points.len());
            for &q in queries.iter().chain(points.iter().take(20)) {
                let (i, d) = tree.nearest(q);
                prop_assert_eq!(d, brute_nearest(&points, q));
                prop_assert_eq!(d, brute_nearest(&points[i..=i], q));
            }
        }

        #[test]
        fn nearest_k_matches_brute_force(
            points in proptest::collection::vec(point(), 1..300),
            queries in proptest::collection::vec(point(), 1..10),
            k in 0usize..20,
        ) {
            let tree = KdTree::new(&points).unwrap();
            for &q in &queries {
                // exactly the first k by (squared distance, index)
                prop_assert_eq!(tree.nearest_k(q, k), brute_nearest_k(&points, q, k));
            }
        }

        #[test]
        fn kd_tree_on_all_equal_points(
            p in point(),
            n in 1usize..200,
            q in point(),
        ) {
            let points = vec![p; n];
            let tree = KdTree::new(&points).unwrap();
            let (i, d) = tree.nearest(q);
            prop_assert!(i < n);
            prop_assert_eq!(d, brute_nearest(&points, q));
        }
    }
}
