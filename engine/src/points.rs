//! The input points as every stage reads them: checked, normalized (the
//! bounding-box centre at the origin, the longest side spanning `[-1, 1]`),
//! unit normals, and at most the bundle's count of them, a seeded uniform
//! subset. Its own module, so that the vertex stage and the pipeline both
//! call it without the vertex stage calling back into the orchestrator.

use nexus_core::mesh::{check_finite, Bounds, Normalization};
use nexus_core::Rng;

use crate::error::EngineError;

/// Fewest input points: below this a point cloud says too little of a shape.
pub const MIN_POINTS: usize = 16;

/// Most input points (positions and normals are 24 bytes a point).
pub const MAX_POINTS: usize = 1 << 25;

/// Salt of the point subset's random stream ("points" in ASCII), apart
/// from the topology noise's and the vertex noise's.
pub const POINT_STREAM: u64 = 0x706f_696e_7473;

/// Points ready for the condition encoder.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedPoints {
    /// Maps the input frame to the normalized one.
    pub normalization: Normalization,
    /// The kept points, normalized; the condition encoder's come first.
    pub points: Vec<[f32; 3]>,
    /// Their normals, unit length.
    pub normals: Vec<[f32; 3]>,
}

/// One normal per point, and every coordinate of both finite.
pub fn check_points_and_normals(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
) -> Result<(), EngineError> {
    if points.len() != normals.len() {
        return Err(EngineError::NormalCount {
            points: points.len(),
            normals: normals.len(),
        });
    }
    check_finite(points)?;
    check_finite(normals)?;
    Ok(())
}

/// `MIN_POINTS..=MAX_POINTS` points: checked before points are sampled
/// (so a huge `--points` allocates nothing) and again when they are given.
pub fn check_point_count(count: usize) -> Result<(), EngineError> {
    if count < MIN_POINTS {
        return Err(EngineError::TooFewPoints {
            found: count,
            min: MIN_POINTS,
        });
    }
    if count > MAX_POINTS {
        return Err(EngineError::TooLarge {
            what: "the point count",
            size: count,
            limit: MAX_POINTS,
        });
    }
    Ok(())
}

/// Checks the points, normalizes them, makes the normals unit length and
/// keeps at most `keep` of them (a seeded choice), as [`Pipeline::generate`](crate::Pipeline::generate)
/// does; the first `lead` of the kept ones are a uniform subset of them (the
/// condition encoder's points when `near` reads more).
pub fn prepare_points(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    keep: usize,
    lead: usize,
    seed: u64,
) -> Result<PreparedPoints, EngineError> {
    check_points_and_normals(points, normals)?;
    check_point_count(points.len())?;
    let normalization = Normalization::of(points)?;
    let side = Bounds::of(points).map_or(0.0, |b| b.longest_side());
    if !(side > 0.0 && (2.0 / side).is_finite()) {
        return Err(EngineError::NoExtent);
    }
    let keep = keep.min(points.len());
    let mut rng = Rng::new(seed ^ POINT_STREAM);
    let kept = choose(points.len(), keep, &mut rng);
    let first = choose(kept.len(), lead, &mut rng);
    let mut is_first = vec![false; kept.len()];
    first.iter().for_each(|&i| is_first[i] = true);
    let rest = (0..kept.len()).filter(|&i| !is_first[i]);
    let chosen: Vec<usize> = first.iter().copied().chain(rest).map(|i| kept[i]).collect();
    let p = chosen
        .iter()
        .map(|&i| normalization.apply(points[i]))
        .collect();
    let n = chosen.iter().map(|&i| unit(normals[i])).collect();
    Ok(PreparedPoints {
        normalization,
        points: p,
        normals: n,
    })
}

/// `k` distinct indices of `0..n`, uniformly, in increasing order (a partial
/// Fisher-Yates shuffle over a sparse map, so `O(k)` memory for huge `n`).
fn choose(n: usize, k: usize, rng: &mut Rng) -> Vec<usize> {
    if k >= n {
        return (0..n).collect();
    }
    let mut swapped = std::collections::HashMap::with_capacity(k);
    let mut out = Vec::with_capacity(k);
    for i in 0..k {
        let j = i + rng.below((n - i) as u64) as usize;
        let at_j = *swapped.get(&j).unwrap_or(&j);
        let at_i = *swapped.get(&i).unwrap_or(&i);
        swapped.insert(j, at_i);
        out.push(at_j);
    }
    out.sort_unstable();
    out
}

fn unit(n: [f32; 3]) -> [f32; 3] {
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 {
        [n[0] / len, n[1] / len, n[2] / len]
    } else {
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choose_is_a_uniform_subset_without_repeats() {
        let mut rng = Rng::new(7);
        let picked = choose(1_000_000_000, 500, &mut rng);
        assert_eq!(picked.len(), 500);
        assert!(picked.windows(2).all(|w| w[0] < w[1]));
        assert!(picked.iter().all(|&i| i < 1_000_000_000));
        assert_eq!(choose(10, 20, &mut rng), (0..10).collect::<Vec<_>>());
        // Every index of a small range is equally likely: 20000 draws of 2 of 4.
        let mut counts = [0u32; 4];
        for _ in 0..20_000 {
            for i in choose(4, 2, &mut rng) {
                counts[i] += 1;
            }
        }
        assert!(
            counts.iter().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
    }

    /// Points along x at 0..n, normals +z: a point's x is its input index.
    fn line(n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let p = (0..n).map(|i| [i as f32, (i % 3) as f32, 0.0]).collect();
        (p, vec![[0.0, 0.0, 2.0]; n])
    }

    fn input_indices(prepared: &PreparedPoints, n: usize) -> Vec<usize> {
        let (p, _) = line(n);
        let norm = Normalization::of(&p).unwrap();
        prepared
            .points
            .iter()
            .map(|q| {
                (0..n)
                    .min_by(|&a, &b| {
                        let d = |i: usize| (norm.apply(p[i])[0] - q[0]).abs();
                        d(a).total_cmp(&d(b))
                    })
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn prepared_points_lead_with_a_uniform_subset_of_the_kept_ones() {
        let n = 200;
        let (p, nrm) = line(n);
        // lead = keep: the kept points in input order (the reading of bundles without near_points)
        let same = prepare_points(&p, &nrm, 50, 50, 3).unwrap();
        let idx = input_indices(&same, n);
        assert!(idx.windows(2).all(|w| w[0] < w[1]), "{idx:?}");
        assert!(same.normals.iter().all(|v| *v == [0.0, 0.0, 1.0]));
        // lead < keep: the same kept set, the first 10 a sorted subset, then the others sorted
        let led = prepare_points(&p, &nrm, 50, 10, 3).unwrap();
        let li = input_indices(&led, n);
        let mut sorted = li.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, idx);
        assert!(li[..10].windows(2).all(|w| w[0] < w[1]));
        assert!(li[10..].windows(2).all(|w| w[0] < w[1]));
        // the lead is not just the first kept ones: over seeds every kept rank leads about as often
        let mut leads = [0u32; 16];
        for seed in 0..4000 {
            let pr = prepare_points(&p[..16], &nrm[..16], 16, 8, seed).unwrap();
            for i in &input_indices(&pr, 16)[..8] {
                leads[*i] += 1;
            }
        }
        assert!(
            leads.iter().all(|&c| (1_800..2_200).contains(&c)),
            "{leads:?}"
        );
    }

    #[test]
    fn unit_normals() {
        assert_eq!(unit([0.0, 3.0, 4.0]), [0.0, 0.6, 0.8]);
        assert_eq!(unit([0.0; 3]), [0.0; 3]);
    }
}
