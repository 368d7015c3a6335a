//! Edges from edge embeddings: the pairs of positive 1st order interval,
//! found tile by tile as matrix products in register micro-tiles (numerics
//! and error bound: [`super`]). The decoder's hot loop, on its own.

use alloc::vec::Vec;

use super::{check_finite, vertex_count, DecodeOptions, TopologyError, MAX_TILE};
use crate::interval::edge_interval;

/// Rows of a register micro-tile.
const MR: usize = 4;
/// Columns of a register micro-tile (two SSE or one AVX vector).
const NR: usize = 8;

/// The tile actually used for `opts.tile`.
fn effective_tile(tile: usize) -> usize {
    tile.clamp(NR, MAX_TILE).next_multiple_of(NR)
}

/// Per-vertex quantities of the edge decoder.
struct EdgePrep {
    /// `n = |s|^2 - |t|^2` per vertex.
    n: Vec<f32>,
    /// The error bound `b` per vertex.
    b: Vec<f32>,
    /// `n + b`, padded with `-inf` to a whole number of micro-tiles.
    nb: Vec<f32>,
    /// Rows in blocks of `MR`, laid out `[block][channel][row]`.
    a: Vec<f32>,
    /// `2 J z` in panels of `NR` columns, laid out `[panel][channel][col]`.
    bp: Vec<f32>,
}

fn prepare_edges(z: &[f32], width: usize, v: usize) -> Result<EdgePrep, TopologyError> {
    let h = width / 2;
    // Generous rigorous bound on the product-form error plus the direct
    // formula's error (both are a few `width * eps * (|z_u|^2 + |z_v|^2)`).
    let factor = (4 * width + 64) as f32 * f32::EPSILON;
    let padded = v.next_multiple_of(NR);
    let mut n = Vec::with_capacity(v);
    let mut b = Vec::with_capacity(v);
    let mut nb = alloc::vec![f32::NEG_INFINITY; padded];
    for (i, zi) in z.chunks_exact(width).enumerate() {
        let (s, t) = zi.split_at(h);
        let ss: f32 = s.iter().map(|x| x * x).sum();
        let tt: f32 = t.iter().map(|x| x * x).sum();
        let m = ss + tt;
        if m > f32::MAX / 4.0 {
            return Err(TopologyError::EmbeddingTooLarge { vertex: i });
        }
        let bi = factor * (m + f32::MIN_POSITIVE);
        n.push(ss - tt);
        b.push(bi);
        nb[i] = (ss - tt) + bi;
    }
    let mut a = alloc::vec![0.0f32; padded * width];
    let mut bp = alloc::vec![0.0f32; padded * width];
    for (i, zi) in z.chunks_exact(width).enumerate() {
        let (blk, r) = (i / MR, i % MR);
        let (pan, c) = (i / NR, i % NR);
        for (k, &x) in zi.iter().enumerate() {
            a[blk * width * MR + k * MR + r] = x;
            let jx = if k < h { 2.0 * x } else { -2.0 * x };
            bp[pan * width * NR + k * NR + c] = jx;
        }
    }
    Ok(EdgePrep { n, b, nb, a, bp })
}

/// The `MR x NR` block of `z_r^T (2 J z_c)`: `a` is `[channel][row]`, `b` is
/// `[channel][col]`, both `width` channels long.
///
/// Kept out of line: inlined, LLVM splits `acc` into scalars for the
/// threshold code that follows and the loop stops vectorizing.
#[inline(never)]
fn micro_tile(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    *acc = [[0.0f32; NR]; MR];
    for (ak, bk) in a.chunks_exact(MR).zip(b.chunks_exact(NR)) {
        // Fixed-size copies let LLVM keep `acc` in registers and vectorize
        // over the columns (the conversions cannot fail: exact chunks).
        let ak: [f32; MR] = ak.try_into().unwrap_or([0.0; MR]);
        let bk: [f32; NR] = bk.try_into().unwrap_or([0.0; NR]);
        for (row, x) in acc.iter_mut().zip(ak) {
            for (o, y) in row.iter_mut().zip(bk) {
                *o += x * y;
            }
        }
    }
}

/// All pairs `i < j` with [`edge_interval`]`(z_i, z_j) > 0`, sorted, from
/// `edge` (vertex-major, `width` channels per vertex). See the module docs
/// for the numerics and the input contract.
pub fn decode_edges(
    edge: &[f32],
    width: usize,
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 2]>, TopologyError> {
    edges_above(edge, width, 0.0, opts)
}

/// All pairs `i < j` with `edge_interval(z_i, z_j) > threshold` (finite),
/// sorted: [`decode_edges`] at another threshold.
pub(super) fn edges_above(
    edge: &[f32],
    width: usize,
    threshold: f32,
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 2]>, TopologyError> {
    let v = vertex_count(edge.len(), width)?;
    check_finite(edge, width)?;
    let prep = prepare_edges(edge, width, v)?;
    let tile = effective_tile(opts.tile);
    let panels = v.div_ceil(NR);
    let mut edges: Vec<[u32; 2]> = Vec::new();
    // Pairs of the current row tile, as `i << 32 | j`, sorted before output.
    let mut pending: Vec<u64> = Vec::new();
    let mut acc = [[0.0f32; NR]; MR];
    let mut it = 0;
    while it < v {
        let it_end = (it + tile).min(v);
        pending.clear();
        // Column tiles from the diagonal on: the upper triangle only.
        let mut pt = it / NR;
        while pt < panels {
            let pt_end = (pt + tile / NR).min(panels);
            for blk in it / MR..it_end.div_ceil(MR) {
                let a = &prep.a[blk * width * MR..(blk + 1) * width * MR];
                let i0 = blk * MR;
                let nba = &prep.nb[i0..i0 + MR];
                // Panels entirely left of the block's first row hold no `j > i`.
                for p in pt.max(i0 / NR)..pt_end {
                    let bpan = &prep.bp[p * width * NR..(p + 1) * width * NR];
                    micro_tile(a, bpan, &mut acc);
                    let nbb = &prep.nb[p * NR..p * NR + NR];
                    let mut mask = 0u32;
                    for r in 0..MR {
                        for c in 0..NR {
                            let hit = acc[r][c] < (nba[r] + nbb[c]) - threshold;
                            mask |= (hit as u32) << (r * NR + c);
                        }
                    }
                    while mask != 0 {
                        let bit = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let (i, j) = (i0 + bit / NR, p * NR + bit % NR);
                        if j <= i || j >= v {
                            continue;
                        }
                        let dot2 = acc[bit / NR][bit % NR];
                        if edge_above(&prep, edge, width, threshold, (i, j), dot2) {
                            if edges.len() + pending.len() >= opts.max_edges {
                                return Err(TopologyError::TooManyEdges {
                                    limit: opts.max_edges,
                                });
                            }
                            pending.push(((i as u64) << 32) | j as u64);
                        }
                    }
                }
            }
            pt = pt_end;
        }
        pending.sort_unstable();
        edges.extend(pending.iter().map(|&k| [(k >> 32) as u32, k as u32]));
        it = it_end;
    }
    Ok(edges)
}

/// Whether the candidate pair `(i, j)` with product `2 z_i^T J z_j = dot2`
/// has an interval above `threshold`: decided by the product form when it is
/// clear of the error bound, by the direct formula otherwise.
#[inline]
fn edge_above(
    prep: &EdgePrep,
    z: &[f32],
    width: usize,
    threshold: f32,
    (i, j): (usize, usize),
    dot2: f32,
) -> bool {
    let d = (prep.n[i] + prep.n[j]) - dot2 - threshold;
    let bound = prep.b[i] + prep.b[j];
    if d > bound {
        true
    } else if d < -bound {
        false
    } else {
        let zi = &z[i * width..(i + 1) * width];
        let zj = &z[j * width..(j + 1) * width];
        edge_interval(zi, zj) > threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::topology::test_embeddings::{
        assert_edges_follow_the_sign, brute_edges, edge64, random_embeddings,
    };

    #[test]
    fn random_embeddings_match_brute_force() {
        let mut rng = Rng::new(1);
        for &(v, w, ts) in &[
            (1, 2, 1.0),
            (2, 2, 1.0),
            (37, 4, 1.2),
            (150, 32, 1.6),
            (203, 10, 1.3),
        ] {
            let z = random_embeddings(&mut rng, v, w, ts, 0.0);
            let want = brute_edges(&z, w);
            for tile in [1, 8, 13, 64, 1000] {
                let opts = DecodeOptions {
                    tile,
                    ..DecodeOptions::default()
                };
                let got = decode_edges(&z, w, &opts).unwrap();
                assert_eq!(got, want, "v {v} w {w} tile {tile}");
            }
            // Against the f64 direct formula wherever it is clear of 0.
            let got = decode_edges(&z, w, &DecodeOptions::default()).unwrap();
            assert_edges_follow_the_sign(&got, v, |i, j| edge64(&z, w, i, j));
        }
    }

    #[test]
    fn cancellation_prone_embeddings_match_brute_force() {
        // A large common offset makes the product form cancel badly: the
        // error bound must send those pairs to the direct formula.
        let mut rng = Rng::new(2);
        for offset in [100.0, 3.0e3] {
            let z = random_embeddings(&mut rng, 120, 16, 1.0, offset);
            assert_eq!(
                decode_edges(&z, 16, &DecodeOptions::default()).unwrap(),
                brute_edges(&z, 16)
            );
        }
        // Many exact ties (d = 0): equal spatial and temporal distances.
        let z: Vec<f32> = (0..64)
            .flat_map(|i| {
                let x = (i % 8) as f32;
                [x, 1.0, x, -1.0]
            })
            .collect();
        assert_eq!(
            decode_edges(&z, 4, &DecodeOptions::default()).unwrap(),
            brute_edges(&z, 4)
        );
        assert!(brute_edges(&z, 4).is_empty());
    }

    #[test]
    fn edges_above_a_threshold_match_brute_force() {
        let mut rng = Rng::new(11);
        let z = random_embeddings(&mut rng, 70, 8, 1.1, 0.0);
        for threshold in [-3.0f32, -0.5, 0.0, 1.5] {
            let got = edges_above(&z, 8, threshold, &DecodeOptions::default()).unwrap();
            assert_edges_follow_the_sign(&got, 70, |i, j| edge64(&z, 8, i, j) - threshold as f64);
        }
    }
}
