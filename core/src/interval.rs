//! Spacetime intervals: the indicators that turn per-vertex embeddings into
//! edges and faces (paper, "Topology Generation"; DESIGN.md section 3).
//!
//! An embedding is `z = [s, t]`, a spatial half `s` and a temporal half `t`
//! of equal width, so every slice passed here has an even length and all
//! slices of one call have the same length. A mismatch is a caller bug: it
//! trips a `debug_assert!`, and in release builds the extra channels are
//! ignored (nothing panics).
//!
//! - 1st order ([`edge_interval`]): `|s_u - s_v|^2 - |t_u - t_v|^2`, an edge
//!   iff positive (space-like).
//! - 2nd order ([`face_interval`]): with `a = z_u - z_w`, `b = z_v - z_w`,
//!   `As^2 - At^2` where `As^2 = |a_s|^2 |b_s|^2 - (a_s . b_s)^2` (and the same
//!   for `t`), a face iff positive. Symmetric in `u, v, w` up to rounding.
//! - The ablation variants of the paper ([`IntervalKind`]) through
//!   [`edge_indicator`] and [`face_indicator`], signed so that positive always
//!   means "connected".
//!
//! # Precision
//!
//! Everything is accumulated in `f32`, in an order chosen to avoid needless
//! cancellation:
//! - spatial and temporal sums are kept apart (each a sum of non-negative
//!   squares, relative error at most about `width/2` ulps) and subtracted
//!   once at the end, so the absolute error of an edge interval is bounded
//!   by a few `width * f32::EPSILON * (|s_u - s_v|^2 + |t_u - t_v|^2)`;
//! - squared areas use Lagrange's identity
//!   `|a|^2 |b|^2 - (a.b)^2 = sum_{i<j} (a_i b_j - a_j b_i)^2`, a sum of
//!   non-negative terms, so a nearly degenerate triangle gets a small
//!   non-negative area instead of a large cancelled difference (error of
//!   order `eps * A * |a| |b|` rather than `eps * |a|^2 |b|^2`). It costs
//!   `O(width^2)` per triangle, which is cheap next to edge decoding.
//!
//! Values so large that squares overflow `f32` give infinities or NaN; a NaN
//! indicator is not positive, so it never connects anything.

use crate::math;

/// Which indicator family to use (paper, ablation "Minkowski loss",
/// "Euclidean (L2)" and "Spherical (cos)").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntervalKind {
    /// The paper's method: 1st and 2nd order spacetime intervals.
    #[default]
    Spacetime,
    /// Faces from the pseudo-Euclidean Gram determinant
    /// `[a,a][b,b] - [a,b]^2` with `[x,y] = <x_s,y_s> - <x_t,y_t>`; edges as
    /// in [`IntervalKind::Spacetime`].
    Minkowski,
    /// Euclidean distance and squared area, compared with thresholds.
    Euclidean,
    /// Cosine similarity, compared with thresholds.
    Spherical,
}

/// Default Euclidean edge threshold on `|z_u - z_v|^2` (a placeholder: see
/// [`IntervalOptions`]).
pub const DEFAULT_EUCLIDEAN_EDGE_THRESHOLD: f32 = 1.0;
/// Default Euclidean face threshold on the squared (Gram) area.
pub const DEFAULT_EUCLIDEAN_FACE_THRESHOLD: f32 = 1.0;
/// Default spherical edge threshold on the cosine.
pub const DEFAULT_SPHERICAL_EDGE_THRESHOLD: f32 = 0.5;
/// Default spherical face threshold on the mean pairwise cosine.
pub const DEFAULT_SPHERICAL_FACE_THRESHOLD: f32 = 0.5;

/// Thresholds of the ablation variants. Training learns them together with
/// the network (the paper: "compares ... with a learned threshold"), so a
/// model trained with one of these variants must ship its values; the
/// defaults are only placeholders for tests. The spacetime and Minkowski
/// indicators have no threshold (it stays at 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalOptions {
    /// Euclidean edge: connected iff `|z_u - z_v|^2 < euclidean_edge_threshold`.
    pub euclidean_edge_threshold: f32,
    /// Euclidean face: connected iff the squared area `A^2` (full-vector Gram
    /// determinant) is below this.
    pub euclidean_face_threshold: f32,
    /// Spherical edge: connected iff `cos(z_u, z_v) > spherical_edge_threshold`.
    pub spherical_edge_threshold: f32,
    /// Spherical face: connected iff the mean of the three pairwise cosines is
    /// above this.
    pub spherical_face_threshold: f32,
}

impl Default for IntervalOptions {
    fn default() -> Self {
        Self {
            euclidean_edge_threshold: DEFAULT_EUCLIDEAN_EDGE_THRESHOLD,
            euclidean_face_threshold: DEFAULT_EUCLIDEAN_FACE_THRESHOLD,
            spherical_edge_threshold: DEFAULT_SPHERICAL_EDGE_THRESHOLD,
            spherical_face_threshold: DEFAULT_SPHERICAL_FACE_THRESHOLD,
        }
    }
}

/// The two halves of an embedding.
fn halves(z: &[f32]) -> (&[f32], &[f32]) {
    z.split_at(z.len() / 2)
}

fn debug_check(zs: &[&[f32]]) {
    debug_assert!(zs[0].len() % 2 == 0, "embedding width must be even");
    debug_assert!(
        zs.iter().all(|z| z.len() == zs[0].len()),
        "embeddings must have the same width"
    );
}

/// `|x - y|^2`.
fn squared_distance(x: &[f32], y: &[f32]) -> f32 {
    x.iter().zip(y).map(|(a, b)| (a - b) * (a - b)).sum()
}

fn dot(x: &[f32], y: &[f32]) -> f32 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// `x - y` into `out` (cleared first).
fn difference(x: &[f32], y: &[f32], out: &mut [f32]) {
    for ((o, a), b) in out.iter_mut().zip(x).zip(y) {
        *o = a - b;
    }
}

/// `|a|^2 |b|^2 - (a.b)^2` by Lagrange's identity (never negative).
fn gram_area(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = 0.0f32;
    for i in 0..a.len().min(b.len()) {
        let (ai, bi) = (a[i], b[i]);
        for (aj, bj) in a[i + 1..].iter().zip(&b[i + 1..]) {
            let m = ai * bj - aj * bi;
            acc += m * m;
        }
    }
    acc
}

/// Squared spatial and temporal areas of the triangle `(u, v, w)`.
fn split_areas(zu: &[f32], zv: &[f32], zw: &[f32]) -> (f32, f32) {
    let (su, tu) = halves(zu);
    let (sv, tv) = halves(zv);
    let (sw, tw) = halves(zw);
    (
        pair_area(su, sv, sw, gram_area),
        pair_area(tu, tv, tw, gram_area),
    )
}

/// Applies `f` to `(x_u - x_w, x_v - x_w)` without allocating for the usual
/// widths (chunks of 64 channels are not enough for Lagrange's identity, so
/// wider inputs go through a heap buffer).
fn pair_area(xu: &[f32], xv: &[f32], xw: &[f32], f: fn(&[f32], &[f32]) -> f32) -> f32 {
    const STACK: usize = 64;
    let n = xu.len();
    if n <= STACK {
        let (mut a, mut b) = ([0.0f32; STACK], [0.0f32; STACK]);
        difference(xu, xw, &mut a[..n]);
        difference(xv, xw, &mut b[..n]);
        f(&a[..n], &b[..n])
    } else {
        let mut a = alloc::vec![0.0f32; n];
        let mut b = alloc::vec![0.0f32; n];
        difference(xu, xw, &mut a);
        difference(xv, xw, &mut b);
        f(&a, &b)
    }
}

/// The 1st order spacetime interval `|s_u - s_v|^2 - |t_u - t_v|^2`; an edge
/// iff positive.
pub fn edge_interval(zu: &[f32], zv: &[f32]) -> f32 {
    debug_check(&[zu, zv]);
    let (su, tu) = halves(zu);
    let (sv, tv) = halves(zv);
    squared_distance(su, sv) - squared_distance(tu, tv)
}

/// The 2nd order spacetime interval `As^2 - At^2` of the triangle
/// `(u, v, w)`; a face iff positive.
pub fn face_interval(zu: &[f32], zv: &[f32], zw: &[f32]) -> f32 {
    debug_check(&[zu, zv, zw]);
    let (s, t) = split_areas(zu, zv, zw);
    s - t
}

/// The Minkowski face indicator `[a,a][b,b] - [a,b]^2`.
fn minkowski_face(zu: &[f32], zv: &[f32], zw: &[f32]) -> f32 {
    let (su, tu) = halves(zu);
    let (sv, tv) = halves(zv);
    let (sw, tw) = halves(zw);
    let ss = |f: fn(&[f32], &[f32]) -> f32| (pair_area(su, sv, sw, f), pair_area(tu, tv, tw, f));
    // Each pseudo-Euclidean product keeps its spatial and temporal sums apart.
    let (aa_s, aa_t) = ss(|a, _| dot(a, a));
    let (bb_s, bb_t) = ss(|_, b| dot(b, b));
    let (ab_s, ab_t) = ss(dot);
    let (aa, bb, ab) = (aa_s - aa_t, bb_s - bb_t, ab_s - ab_t);
    aa * bb - ab * ab
}

/// `cos(x, y)`, 0 when either vector is zero, clamped to `[-1, 1]`.
fn cosine(x: &[f32], y: &[f32]) -> f32 {
    let (nx, ny) = (dot(x, x), dot(y, y));
    if nx == 0.0 || ny == 0.0 {
        return 0.0;
    }
    (dot(x, y) / (math::sqrt(nx) * math::sqrt(ny))).clamp(-1.0, 1.0)
}

/// The edge indicator of `kind`: positive means "connected".
/// `Spacetime` and `Minkowski` give [`edge_interval`]; `Euclidean` gives
/// `threshold - |z_u - z_v|^2`; `Spherical` gives `cos(z_u, z_v) - threshold`
/// (a zero vector has cosine 0 with everything).
pub fn edge_indicator(kind: IntervalKind, opts: &IntervalOptions, zu: &[f32], zv: &[f32]) -> f32 {
    debug_check(&[zu, zv]);
    match kind {
        IntervalKind::Spacetime | IntervalKind::Minkowski => edge_interval(zu, zv),
        IntervalKind::Euclidean => opts.euclidean_edge_threshold - squared_distance(zu, zv),
        IntervalKind::Spherical => cosine(zu, zv) - opts.spherical_edge_threshold,
    }
}

/// The face indicator of `kind`: positive means "connected".
/// `Spacetime` gives [`face_interval`]; `Minkowski` the pseudo-Euclidean Gram
/// determinant; `Euclidean` gives `threshold - A^2` with `A^2` the Gram
/// determinant of the full vectors; `Spherical` gives the mean of the three
/// pairwise cosines minus the threshold.
pub fn face_indicator(
    kind: IntervalKind,
    opts: &IntervalOptions,
    zu: &[f32],
    zv: &[f32],
    zw: &[f32],
) -> f32 {
    debug_check(&[zu, zv, zw]);
    match kind {
        IntervalKind::Spacetime => face_interval(zu, zv, zw),
        IntervalKind::Minkowski => minkowski_face(zu, zv, zw),
        IntervalKind::Euclidean => opts.euclidean_face_threshold - pair_area(zu, zv, zw, gram_area),
        IntervalKind::Spherical => {
            let mean = (cosine(zu, zv) + cosine(zu, zw) + cosine(zv, zw)) / 3.0;
            mean - opts.spherical_face_threshold
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;
    use proptest::prelude::*;

    /// Reference `<x, y>` in f64.
    fn dot64(x: &[f32], y: &[f32]) -> f64 {
        x.iter().zip(y).map(|(&a, &b)| a as f64 * b as f64).sum()
    }

    fn sub64(x: &[f32], y: &[f32]) -> Vec<f32> {
        x.iter().zip(y).map(|(a, b)| a - b).collect()
    }

    /// Brute-force Gram determinant `|a|^2|b|^2 - (a.b)^2` in f64.
    fn gram64(a: &[f32], b: &[f32]) -> f64 {
        dot64(a, a) * dot64(b, b) - dot64(a, b) * dot64(a, b)
    }

    fn face_ref(zu: &[f32], zv: &[f32], zw: &[f32]) -> f64 {
        let h = zu.len() / 2;
        let (a, b) = (sub64(zu, zw), sub64(zv, zw));
        gram64(&a[..h], &b[..h]) - gram64(&a[h..], &b[h..])
    }

    fn edge_ref(zu: &[f32], zv: &[f32]) -> f64 {
        let h = zu.len() / 2;
        let d = sub64(zu, zv);
        dot64(&d[..h], &d[..h]) - dot64(&d[h..], &d[h..])
    }

    #[test]
    fn edge_interval_by_hand() {
        // s: (1,2)-(0,0) -> 5; t: (3,0)-(1,1) -> 4 + 1 = 5 -> 0.
        assert_eq!(
            edge_interval(&[1.0, 2.0, 3.0, 0.0], &[0.0, 0.0, 1.0, 1.0]),
            0.0
        );
        // s: |(2,0)|^2 = 4, t: |(0,1)|^2 = 1 -> 3.
        assert_eq!(
            edge_interval(&[2.0, 0.0, 0.0, 1.0], &[0.0, 0.0, 0.0, 0.0]),
            3.0
        );
        assert_eq!(edge_interval(&[0.0, 0.0], &[1.0, 3.0]), 1.0 - 9.0);
    }

    #[test]
    fn face_interval_by_hand() {
        // Spatial triangle (0,0),(2,0),(0,3): |a|^2|b|^2-(a.b)^2 = (2*area)^2 = 36.
        // Temporal triangle (0,0),(1,0),(0,1): (2*0.5)^2 = 1.
        let zu = [2.0, 0.0, 1.0, 0.0];
        let zv = [0.0, 3.0, 0.0, 1.0];
        let zw = [0.0, 0.0, 0.0, 0.0];
        assert_eq!(face_interval(&zu, &zv, &zw), 35.0);
        // Collinear spatial part: As^2 = 0, so only -At^2 remains.
        let zu = [1.0, 1.0, 1.0, 0.0];
        let zv = [2.0, 2.0, 0.0, 2.0];
        assert_eq!(face_interval(&zu, &zv, &zw), -4.0);
    }

    #[test]
    fn minkowski_face_by_hand() {
        // a = ((2,0),(1,0)), b = ((0,3),(0,1)): [a,a] = 4-1 = 3, [b,b] = 9-1 = 8,
        // [a,b] = 0 - 0 = 0 -> 24.
        let zu = [2.0, 0.0, 1.0, 0.0];
        let zv = [0.0, 3.0, 0.0, 1.0];
        let zw = [0.0; 4];
        let o = IntervalOptions::default();
        assert_eq!(
            face_indicator(IntervalKind::Minkowski, &o, &zu, &zv, &zw),
            24.0
        );
        // a = ((1,1),(1,0)), b = ((1,0),(0,1)): [a,a]=1, [b,b]=0, [a,b]=1 -> -1.
        let zu = [1.0, 1.0, 1.0, 0.0];
        let zv = [1.0, 0.0, 0.0, 1.0];
        assert_eq!(
            face_indicator(IntervalKind::Minkowski, &o, &zu, &zv, &zw),
            -1.0
        );
        // Its edge indicator is the spacetime one.
        assert_eq!(
            edge_indicator(
                IntervalKind::Minkowski,
                &o,
                &[2.0, 0.0, 0.0, 1.0],
                &[0.0; 4]
            ),
            3.0
        );
    }

    #[test]
    fn euclidean_and_spherical_by_hand() {
        let o = IntervalOptions {
            euclidean_edge_threshold: 10.0,
            euclidean_face_threshold: 40.0,
            spherical_edge_threshold: 0.25,
            spherical_face_threshold: 0.5,
        };
        // |(1,2,3,0) - 0|^2 = 14 -> 10 - 14 = -4.
        let (zu, z0) = ([1.0, 2.0, 3.0, 0.0], [0.0; 4]);
        assert_eq!(edge_indicator(IntervalKind::Euclidean, &o, &zu, &z0), -4.0);
        // Full vectors a = (2,0,1,0), b = (0,3,0,1): |a|^2 = 5, |b|^2 = 10,
        // a.b = 0 -> A^2 = 50 -> 40 - 50 = -10.
        let (zu, zv) = ([2.0, 0.0, 1.0, 0.0], [0.0, 3.0, 0.0, 1.0]);
        assert_eq!(
            face_indicator(IntervalKind::Euclidean, &o, &zu, &zv, &z0),
            -10.0
        );
        // cos((1,0),(1,1)) = 1/sqrt(2).
        let c = edge_indicator(IntervalKind::Spherical, &o, &[1.0, 0.0], &[1.0, 1.0]);
        assert!((c - (core::f32::consts::FRAC_1_SQRT_2 - 0.25)).abs() < 1e-6);
        // A zero vector has cosine 0.
        assert_eq!(
            edge_indicator(IntervalKind::Spherical, &o, &[0.0, 0.0], &[1.0, 1.0]),
            -0.25
        );
        // (1,0),(0,1),(1,1): cosines 0, 1/sqrt2, 1/sqrt2 -> mean sqrt2/3.
        let f = face_indicator(
            IntervalKind::Spherical,
            &o,
            &[1.0, 0.0],
            &[0.0, 1.0],
            &[1.0, 1.0],
        );
        assert!((f - (core::f32::consts::SQRT_2 / 3.0 - 0.5)).abs() < 1e-6);
        // Spacetime kind is the plain interval.
        assert_eq!(
            face_indicator(IntervalKind::Spacetime, &o, &zu, &zv, &z0),
            face_interval(&zu, &zv, &z0)
        );
    }

    #[test]
    fn degenerate_triangle_area_is_not_negative() {
        // Nearly collinear spatial part: the Gram form would cancel to noise
        // of either sign; Lagrange's identity keeps it >= 0.
        let zu = [1.0, 1.000_000_1, 0.0, 0.0];
        let zv = [3.0, 3.000_000_3, 0.0, 0.0];
        let zw = [0.0; 4];
        assert!(face_interval(&zu, &zv, &zw) >= 0.0);
    }

    #[test]
    fn wide_embeddings_use_the_heap_path() {
        // 2 * 80 channels: beyond the stack buffer.
        let h = 80;
        let mut zu = alloc::vec![0.0f32; 2 * h];
        let mut zv = alloc::vec![0.0f32; 2 * h];
        zu[0] = 2.0;
        zv[1] = 3.0;
        zu[h] = 1.0;
        zv[h + 1] = 1.0;
        let zw = alloc::vec![0.0f32; 2 * h];
        assert_eq!(face_interval(&zu, &zv, &zw), 35.0);
    }

    fn embeddings(n: usize) -> impl Strategy<Value = (usize, Vec<f32>)> {
        (1usize..12)
            .prop_flat_map(move |h| (Just(h), proptest::collection::vec(-4.0f32..4.0, n * 2 * h)))
    }

    proptest! {
        #[test]
        fn edge_matches_reference_and_is_symmetric((h, z) in embeddings(2)) {
            let (zu, zv) = z.split_at(2 * h);
            let d = edge_interval(zu, zv);
            prop_assert_eq!(d, edge_interval(zv, zu));
            let r = edge_ref(zu, zv);
            let scale: f64 = zu.iter().chain(zv).map(|&x| (x as f64).powi(2)).sum::<f64>() + 1.0;
            prop_assert!((d as f64 - r).abs() <= 1e-5 * scale, "{} vs {}", d, r);
        }

        #[test]
        fn face_matches_reference_and_is_symmetric((h, z) in embeddings(3)) {
            let w = 2 * h;
            let (zu, zv, zw) = (&z[..w], &z[w..2 * w], &z[2 * w..]);
            let r = face_ref(zu, zv, zw);
            let scale = {
                let n: f64 = z.iter().map(|&x| (x as f64).powi(2)).sum::<f64>() + 1.0;
                n * n
            };
            let tol = 1e-5 * scale;
            for (a, b, c) in [(zu, zv, zw), (zv, zu, zw), (zu, zw, zv), (zw, zv, zu), (zv, zw, zu), (zw, zu, zv)] {
                let d = face_interval(a, b, c);
                prop_assert!((d as f64 - r).abs() <= tol, "{} vs {}", d, r);
            }
        }

        #[test]
        fn variants_match_reference((h, z) in embeddings(3)) {
            let w = 2 * h;
            let (zu, zv, zw) = (&z[..w], &z[w..2 * w], &z[2 * w..]);
            let o = IntervalOptions::default();
            let n: f64 = z.iter().map(|&x| (x as f64).powi(2)).sum::<f64>() + 1.0;
            // Minkowski: [x,y] = <x_s,y_s> - <x_t,y_t> on a = u-w, b = v-w.
            let (a, b) = (sub64(zu, zw), sub64(zv, zw));
            let pe = |x: &[f32], y: &[f32]| dot64(&x[..h], &y[..h]) - dot64(&x[h..], &y[h..]);
            let mink = pe(&a, &a) * pe(&b, &b) - pe(&a, &b).powi(2);
            let got = face_indicator(IntervalKind::Minkowski, &o, zu, zv, zw) as f64;
            prop_assert!((got - mink).abs() <= 1e-5 * n * n);
            // Euclidean.
            let e = o.euclidean_edge_threshold as f64 - dot64(&sub64(zu, zv), &sub64(zu, zv));
            let got = edge_indicator(IntervalKind::Euclidean, &o, zu, zv) as f64;
            prop_assert!((got - e).abs() <= 1e-5 * n);
            let f = o.euclidean_face_threshold as f64 - gram64(&a, &b);
            let got = face_indicator(IntervalKind::Euclidean, &o, zu, zv, zw) as f64;
            prop_assert!((got - f).abs() <= 1e-5 * n * n);
            // Spherical.
            let cos = |x: &[f32], y: &[f32]| {
                let d = (dot64(x, x) * dot64(y, y)).sqrt();
                if d == 0.0 { 0.0 } else { dot64(x, y) / d }
            };
            let got = edge_indicator(IntervalKind::Spherical, &o, zu, zv) as f64;
            prop_assert!((got - (cos(zu, zv) - 0.5)).abs() <= 1e-5);
            let mean = (cos(zu, zv) + cos(zu, zw) + cos(zv, zw)) / 3.0;
            let got = face_indicator(IntervalKind::Spherical, &o, zu, zv, zw) as f64;
            prop_assert!((got - (mean - 0.5)).abs() <= 1e-5);
            // Symmetry of every face indicator.
            for kind in [IntervalKind::Minkowski, IntervalKind::Euclidean, IntervalKind::Spherical] {
                let x = face_indicator(kind, &o, zu, zv, zw) as f64;
                let y = face_indicator(kind, &o, zw, zu, zv) as f64;
                prop_assert!((x - y).abs() <= 1e-5 * n * n);
            }
        }
    }
}
