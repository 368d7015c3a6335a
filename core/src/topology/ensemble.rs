//! Pooling of several samples' embeddings into one, so that the decoders
//! see the mean of their edge intervals.

use alloc::vec::Vec;

use super::{check_finite, vertex_count, TopologyError};

/// Pools `K` samples of embeddings (each `[V, width]`, vertex-major, `[s, t]`
/// halves) into one `[V, K * width]`: per vertex `[s_1 .. s_K, t_1 .. t_K] /
/// sqrt(K)`, which the decoders take with width `K * width`.
///
/// The 1st order interval is a sum over channels, so the pooled edge
/// interval is exactly the mean of the samples' edge intervals; the 2nd
/// order interval of the pooled embedding is the triangle's area in the
/// joined space instead (not the mean of the samples' faces). `K` identical
/// samples pool to the intervals of one. Averaging the decoded intervals of a
/// few generated latents suppresses the edges that only some samples put
/// there (ours, not the paper's).
pub fn ensemble_embeddings(samples: &[&[f32]], width: usize) -> Result<Vec<f32>, TopologyError> {
    let first = samples.first().ok_or(TopologyError::NoSamples)?;
    let v = vertex_count(first.len(), width)?;
    for (i, z) in samples.iter().enumerate() {
        check_finite(z, width)?;
        if z.len() != first.len() {
            return Err(TopologyError::SampleLengthMismatch {
                sample: i,
                len: z.len(),
                expected: first.len(),
            });
        }
    }
    if samples.len() == 1 {
        return Ok(first.to_vec());
    }
    let h = width / 2;
    let scale = 1.0 / crate::math::sqrt(samples.len() as f32);
    let mut out = Vec::with_capacity(v * width * samples.len());
    for i in 0..v {
        for half in [0..h, h..width] {
            for z in samples {
                out.extend(z[i * width..][half.clone()].iter().map(|x| x * scale));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interval::{edge_interval, face_interval};
    use crate::rng::Rng;
    use crate::topology::test_embeddings::{
        assert_edges_follow_the_sign, edge64, random_embeddings,
    };
    use crate::topology::{decode_edges, DecodeOptions};

    #[test]
    fn an_ensemble_averages_the_edge_intervals() {
        let mut rng = Rng::new(5);
        let (v, w) = (23, 8);
        let samples: Vec<Vec<f32>> = (0..3)
            .map(|_| random_embeddings(&mut rng, v, w, 1.3, 0.0))
            .collect();
        let refs: Vec<&[f32]> = samples.iter().map(|z| z.as_slice()).collect();
        let pooled = ensemble_embeddings(&refs, w).unwrap();
        assert_eq!(pooled.len(), v * 3 * w);
        for i in 0..v {
            for j in i + 1..v {
                let mean = samples.iter().map(|z| edge64(z, w, i, j)).sum::<f64>() / 3.0;
                let got = edge64(&pooled, 3 * w, i, j);
                assert!(
                    (got - mean).abs() < 1e-4 * (1.0 + mean.abs()),
                    "{i} {j}: {got} {mean}"
                );
            }
        }
        // The decoded edges are those of a positive mean interval.
        let edges = decode_edges(&pooled, 3 * w, &DecodeOptions::default()).unwrap();
        assert_edges_follow_the_sign(&edges, v, |i, j| {
            samples.iter().map(|z| edge64(z, w, i, j)).sum::<f64>()
        });
    }

    #[test]
    fn an_ensemble_of_one_embedding_repeated_is_that_embedding() {
        let mut rng = Rng::new(6);
        let (v, w) = (17, 6);
        let z = random_embeddings(&mut rng, v, w, 1.2, 0.0);
        let pooled = ensemble_embeddings(&[&z, &z, &z, &z], w).unwrap();
        let zz = |e: &[f32], c: usize, i: usize| e[i * c..(i + 1) * c].to_vec();
        for (i, j, k) in [(0, 1, 2), (3, 9, 16), (4, 5, 11)] {
            let one = face_interval(&zz(&z, w, i), &zz(&z, w, j), &zz(&z, w, k));
            let four = face_interval(
                &zz(&pooled, 4 * w, i),
                &zz(&pooled, 4 * w, j),
                &zz(&pooled, 4 * w, k),
            );
            assert!(
                (one - four).abs() <= 1e-4 * (1.0 + one.abs()),
                "{one} {four}"
            );
            let e1 = edge_interval(&zz(&z, w, i), &zz(&z, w, j));
            let e4 = edge_interval(&zz(&pooled, 4 * w, i), &zz(&pooled, 4 * w, j));
            assert!((e1 - e4).abs() <= 1e-4 * (1.0 + e1.abs()), "{e1} {e4}");
        }
        assert_eq!(ensemble_embeddings(&[&z], w).unwrap(), z);
    }

    #[test]
    fn an_ensemble_rejects_bad_samples() {
        let z = [0.0f32; 8];
        assert_eq!(ensemble_embeddings(&[], 4), Err(TopologyError::NoSamples));
        assert_eq!(
            ensemble_embeddings(&[&z, &z[..4]], 4),
            Err(TopologyError::SampleLengthMismatch {
                sample: 1,
                len: 4,
                expected: 8
            })
        );
        assert_eq!(
            ensemble_embeddings(&[&z], 3),
            Err(TopologyError::InvalidWidth(3))
        );
        let nan = [0.0, f32::NAN, 0.0, 0.0];
        assert!(matches!(
            ensemble_embeddings(&[&z[..4], &nan], 4),
            Err(TopologyError::NonFinite {
                vertex: 0,
                channel: 1
            })
        ));
    }
}
