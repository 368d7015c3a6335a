//! Faces from face embeddings: the triangles of the edge graph with a
//! positive 2nd order interval (or a face probability above a minimum), and
//! the filters of [`DecodeOptions`] that [`decode_topology`] applies to
//! them: the face budget and the cap of faces per edge.

use alloc::vec::Vec;

use super::edges::{decode_edges, edges_above};
use super::{check_finite, shared_vertex_count, vertex_count, DecodeOptions, TopologyError};
use crate::interval::{edge_interval, face_interval};
use crate::math::{ln1p64, ln64, log_sigmoid64};
use crate::metrics::{face_edges, Topology};

/// The triangles `[i, j, k]` (`i < j < k`, sorted) of the graph `edges` whose
/// 2nd order interval `face_interval(z_i, z_j, z_k)` is positive, from `face`
/// (vertex-major, `width` channels per vertex). `edges` may be in any order,
/// either direction, with duplicates; self-loops are ignored. The interval is
/// always evaluated on the sorted triple, so the result does not depend on
/// the order of `edges`.
pub fn decode_faces(
    face: &[f32],
    width: usize,
    edges: &[[u32; 2]],
    opts: &DecodeOptions,
) -> Result<Vec<[u32; 3]>, TopologyError> {
    let z = |q: u32| &face[q as usize * width..(q as usize + 1) * width];
    triangles_where(face, width, edges, opts, |t| {
        face_interval(z(t[0]), z(t[1]), z(t[2])) > 0.0
    })
}

/// The sorted triangles of the graph `edges` (checked against the vertices
/// of `face`) for which `keep` holds.
pub(super) fn triangles_where(
    face: &[f32],
    width: usize,
    edges: &[[u32; 2]],
    opts: &DecodeOptions,
    keep: impl Fn(&[u32; 3]) -> bool,
) -> Result<Vec<[u32; 3]>, TopologyError> {
    let v = vertex_count(face.len(), width)?;
    check_finite(face, width)?;
    for (e, pair) in edges.iter().enumerate() {
        if let Some(&index) = pair.iter().find(|&&i| i as usize >= v) {
            return Err(TopologyError::EdgeIndexOutOfRange {
                edge: e,
                index,
                vertex_count: v,
            });
        }
    }
    let mut keys: Vec<u64> = edges
        .iter()
        .filter(|p| p[0] != p[1])
        .map(|p| {
            let (i, j) = (p[0].min(p[1]), p[0].max(p[1]));
            ((i as u64) << 32) | j as u64
        })
        .collect();
    keys.sort_unstable();
    keys.dedup();
    let mut degree = alloc::vec![0u32; v];
    for &k in &keys {
        degree[(k >> 32) as usize] += 1;
        degree[k as u32 as usize] += 1;
    }
    // Orient each edge from the lower (degree, index) to the higher.
    let rank = |x: u32| (degree[x as usize], x);
    let forward = |k: u64| {
        let (i, j) = ((k >> 32) as u32, k as u32);
        if rank(i) < rank(j) {
            (i, j)
        } else {
            (j, i)
        }
    };
    let mut start = alloc::vec![0usize; v + 1];
    for &k in &keys {
        start[forward(k).0 as usize + 1] += 1;
    }
    for x in 0..v {
        start[x + 1] += start[x];
    }
    let mut fill = start.clone();
    let mut adj = alloc::vec![0u32; keys.len()];
    for &k in &keys {
        let (from, to) = forward(k);
        adj[fill[from as usize]] = to;
        fill[from as usize] += 1;
    }
    for x in 0..v {
        adj[start[x]..start[x + 1]].sort_unstable();
    }
    let mut faces = Vec::new();
    let mut steps = 0u64;
    for u in 0..v {
        let fu = &adj[start[u]..start[u + 1]];
        for &w in fu {
            let fw = &adj[start[w as usize]..start[w as usize + 1]];
            // Sorted-list intersection of the two forward neighbourhoods.
            steps += (fu.len() + fw.len()) as u64;
            if steps > opts.max_triangle_steps {
                return Err(TopologyError::TooManyTriangleSteps {
                    limit: opts.max_triangle_steps,
                });
            }
            let (mut x, mut y) = (0, 0);
            while x < fu.len() && y < fw.len() {
                match fu[x].cmp(&fw[y]) {
                    core::cmp::Ordering::Less => x += 1,
                    core::cmp::Ordering::Greater => y += 1,
                    core::cmp::Ordering::Equal => {
                        let mut tri = [u as u32, w, fu[x]];
                        tri.sort_unstable();
                        if keep(&tri) {
                            if faces.len() >= opts.max_faces {
                                return Err(TopologyError::TooManyFaces {
                                    limit: opts.max_faces,
                                });
                            }
                            faces.push(tri);
                        }
                        x += 1;
                        y += 1;
                    }
                }
            }
        }
    }
    faces.sort_unstable();
    Ok(faces)
}

/// Edges and faces from edge and face embeddings of the same vertices.
/// Widths and lengths of both are checked before any decoding.
pub fn decode_topology(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    opts: &DecodeOptions,
) -> Result<Topology, TopologyError> {
    shared_vertex_count(edge, edge_width, face, face_width)?;
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let zf = |i: u32| &face[i as usize * face_width..(i as usize + 1) * face_width];
    let face_log_p = |f: &[u32; 3]| face_log_probability(edge, edge_width, face, face_width, f);
    let min_probability = match opts.min_face_probability {
        Some(p) if !(p > 0.0 && p < 1.0) => return Err(TopologyError::InvalidFaceProbability(p)),
        p => p,
    };
    let mut edges = match min_probability {
        None => decode_edges(edge, edge_width, opts)?,
        Some(p) => edges_above(edge, edge_width, candidate_threshold(p), opts)?,
    };
    if let Some(budget) = opts.budget {
        edges = strongest(edges, budget.saturating_mul(3) / 2, |e| {
            edge_interval(ze(e[0]), ze(e[1]))
        });
    }
    let mut faces = match min_probability {
        None => decode_faces(face, face_width, &edges, opts)?,
        Some(p) => {
            let min_log_p = ln64(p);
            triangles_where(face, face_width, &edges, opts, |f| {
                face_log_p(f) > min_log_p
            })?
        }
    };
    if let Some(cap) = opts.faces_per_edge {
        faces = cap_faces_per_edge(faces, cap, face_log_p);
    }
    if let Some(budget) = opts.budget {
        faces = strongest(faces, budget, |f| {
            face_interval(zf(f[0]), zf(f[1]), zf(f[2]))
        });
    }
    if min_probability.is_some() {
        // A candidate below 0 stays only as the edge of a kept face.
        let mut used: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
        used.sort_unstable();
        used.dedup();
        edges.retain(|e| edge_interval(ze(e[0]), ze(e[1])) > 0.0 || used.binary_search(e).is_ok());
    }
    Ok(Topology { edges, faces })
}

/// `log σ(d(u,v,w)) + Σ log σ(d(edge))` over its three edges: the
/// log-probability of face `f`, the intervals being the trained logits.
pub(super) fn face_log_probability(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    f: &[u32; 3],
) -> f64 {
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let zf = |i: u32| &face[i as usize * face_width..(i as usize + 1) * face_width];
    let log_p = |x: f32| log_sigmoid64(x as f64);
    log_p(face_interval(zf(f[0]), zf(f[1]), zf(f[2])))
        + face_edges(f)
            .iter()
            .map(|e| log_p(edge_interval(ze(e[0]), ze(e[1]))))
            .sum::<f64>()
}

/// The candidate edges' interval threshold for [`DecodeOptions::min_face_probability`]
/// `p`: each factor of a face probability above `p` is above `p`, so its
/// edges have `d > logit(p)`; a little below that, so that rounding loses no
/// candidate (the faces are then tested exactly).
pub(super) fn candidate_threshold(p: f64) -> f32 {
    let logit = ln64(p) - ln1p64(-p);
    (logit - 1e-3 * (1.0 + logit.abs())) as f32
}

/// Indices of `scores` from the largest score down; on equal scores (or
/// NaN) the earlier index first.
fn descending<S: PartialOrd>(scores: &[S]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        scores[b]
            .partial_cmp(&scores[a])
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    order
}

/// Of sorted faces, those kept by a greedy pass in descending `score` (ties:
/// the earlier face first) that accepts a face while each of its edges has
/// fewer than `cap` accepted faces; in their original (sorted) order.
fn cap_faces_per_edge(
    faces: Vec<[u32; 3]>,
    cap: usize,
    score: impl Fn(&[u32; 3]) -> f64,
) -> Vec<[u32; 3]> {
    let mut edges: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
    edges.sort_unstable();
    edges.dedup();
    let slot = |e: [u32; 2]| edges.binary_search(&e).unwrap_or(0);
    let scores: Vec<f64> = faces.iter().map(&score).collect();
    let mut count = alloc::vec![0usize; edges.len()];
    let mut kept = Vec::with_capacity(faces.len());
    for i in descending(&scores) {
        let slots = face_edges(&faces[i]).map(slot);
        if slots.iter().all(|&s| count[s] < cap) {
            slots.iter().for_each(|&s| count[s] += 1);
            kept.push(i);
        }
    }
    kept.sort_unstable();
    kept.into_iter().map(|i| faces[i]).collect()
}

/// The `keep` items of largest score, in their original (sorted) order; on
/// equal scores the earlier item wins.
fn strongest<T: Copy>(items: Vec<T>, keep: usize, score: impl Fn(&T) -> f32) -> Vec<T> {
    if items.len() <= keep {
        return items;
    }
    let scores: Vec<f32> = items.iter().map(&score).collect();
    let mut kept = descending(&scores)[..keep].to_vec();
    kept.sort_unstable();
    kept.into_iter().map(|i| items[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{compare_topology, mesh_topology};
    use crate::rng::Rng;
    use crate::topology::test_embeddings::{
        all_faces_embedding, brute_edges, brute_faces, random_embeddings,
    };
    use proptest::prelude::*;

    fn icosahedron() -> Vec<[u32; 3]> {
        crate::test_shapes::icosahedron().1
    }

    fn octahedron() -> Vec<[u32; 3]> {
        // Vertices +x, -x, +y, -y, +z, -z: every face takes one of each pair.
        let mut f = Vec::new();
        for x in [0, 1] {
            for y in [2, 3] {
                for z in [4, 5] {
                    f.push([x, y, z]);
                }
            }
        }
        f
    }

    /// Edge embeddings that realize exactly `edges` on `v` vertices:
    /// `s_u = a e_u` gives `|s_u - s_v|^2 = 2a^2` for every pair; each non-edge
    /// `{u, w}` owns a temporal channel with `t_u = 1`, `t_w = -1`, and each
    /// vertex a private channel with `sqrt(M - m_u)` (`m_u` its non-edges,
    /// `M` their maximum). Then `|t_u - t_w|^2 = 2M + 2 [uw is a non-edge]`,
    /// and with `2a^2 = 2M + 1` every edge has interval +1, every non-edge -1.
    fn realize_edges(v: usize, edges: &[[u32; 2]]) -> (Vec<f32>, usize) {
        let mut non_edges = Vec::new();
        for i in 0..v {
            for j in i + 1..v {
                if !edges.contains(&[i as u32, j as u32]) {
                    non_edges.push((i, j));
                }
            }
        }
        let mut m = alloc::vec![0usize; v];
        for &(i, j) in &non_edges {
            m[i] += 1;
            m[j] += 1;
        }
        let mm = m.iter().copied().max().unwrap_or(0);
        let h = v.max(non_edges.len() + v);
        let w = 2 * h;
        let mut z = alloc::vec![0.0f32; v * w];
        let a = crate::math::sqrt(mm as f32 + 0.5);
        for u in 0..v {
            z[u * w + u] = a;
            z[u * w + h + non_edges.len() + u] = crate::math::sqrt((mm - m[u]) as f32);
        }
        for (c, &(i, j)) in non_edges.iter().enumerate() {
            z[i * w + h + c] = 1.0;
            z[j * w + h + c] = -1.0;
        }
        (z, w)
    }

    #[test]
    fn a_budget_keeps_the_strongest_edges_and_faces() {
        // every pair is an edge and every triangle a face, of varied strength
        let mut rng = Rng::new(4);
        let (z, w) = all_faces_embedding(&mut rng, 12);
        let row = |i: u32| &z[i as usize * w..(i as usize + 1) * w];
        let edge_score = |e: &[u32; 2]| edge_interval(row(e[0]), row(e[1]));
        let face_score = |f: &[u32; 3]| face_interval(row(f[0]), row(f[1]), row(f[2]));
        let all = decode_topology(&z, w, &z, w, &DecodeOptions::default()).unwrap();
        assert_eq!(all.edges.len(), 66);
        for budget in [0usize, 5, 30, 1000] {
            let opts = DecodeOptions {
                budget: Some(budget),
                ..DecodeOptions::default()
            };
            let t = decode_topology(&z, w, &z, w, &opts).unwrap();
            assert_eq!(t.edges.len(), all.edges.len().min(budget * 3 / 2));
            assert!(t.edges.windows(2).all(|p| p[0] < p[1]), "sorted");
            let weakest = t.edges.iter().map(edge_score).fold(f32::INFINITY, f32::min);
            for e in all.edges.iter().filter(|e| !t.edges.contains(e)) {
                assert!(edge_score(e) <= weakest, "{e:?} left out");
            }
            // the faces: the strongest `budget` of the kept edges' faces
            let within = decode_faces(&z, w, &t.edges, &DecodeOptions::default()).unwrap();
            assert_eq!(t.faces.len(), within.len().min(budget));
            assert!(t.faces.iter().all(|f| within.contains(f)));
            let weakest = t.faces.iter().map(face_score).fold(f32::INFINITY, f32::min);
            for f in within.iter().filter(|f| !t.faces.contains(f)) {
                assert!(face_score(f) <= weakest, "{f:?} left out");
            }
        }
        let unbounded = DecodeOptions {
            budget: Some(usize::MAX),
            ..DecodeOptions::default()
        };
        assert_eq!(decode_topology(&z, w, &z, w, &unbounded).unwrap(), all);
    }

    #[test]
    fn a_face_cap_per_edge_keeps_the_strongest_faces_of_each_edge() {
        // every triangle of 12 vertices is a face: each edge has 10
        let mut rng = Rng::new(5);
        let (z, w) = all_faces_embedding(&mut rng, 12);
        let row = |i: u32| &z[i as usize * w..(i as usize + 1) * w];
        // the likelihood of a face under independent logistic indicators
        let p = |x: f32| 1.0 / (1.0 + crate::math::exp64(-(x as f64)));
        let score = |f: &[u32; 3]| {
            let e = |a: u32, b: u32| p(edge_interval(row(a), row(b)));
            p(face_interval(row(f[0]), row(f[1]), row(f[2])))
                * e(f[0], f[1])
                * e(f[1], f[2])
                * e(f[0], f[2])
        };
        let all = decode_topology(&z, w, &z, w, &DecodeOptions::default()).unwrap();
        assert_eq!(all.faces.len(), 220);
        for cap in [0usize, 1, 2, 3] {
            let opts = DecodeOptions {
                faces_per_edge: Some(cap),
                ..DecodeOptions::default()
            };
            let t = decode_topology(&z, w, &z, w, &opts).unwrap();
            assert_eq!(t.edges, all.edges, "edges are not capped");
            assert!(t.faces.windows(2).all(|p| p[0] < p[1]), "sorted");
            let on = |e: [u32; 2], faces: &[[u32; 3]]| -> Vec<[u32; 3]> {
                let has = |f: &[u32; 3]| f.contains(&e[0]) && f.contains(&e[1]);
                faces.iter().copied().filter(has).collect()
            };
            for e in &all.edges {
                assert!(on(*e, &t.faces).len() <= cap, "{e:?} over {cap}");
            }
            // greedy: a face left out has an edge full of stronger faces
            for f in all.faces.iter().filter(|f| !t.faces.contains(f)) {
                let blocked = face_edges(f).iter().any(|e| {
                    let kept = on(*e, &t.faces);
                    kept.len() == cap && kept.iter().all(|g| score(g) >= score(f))
                });
                assert!(blocked, "{f:?} left out at cap {cap}");
            }
            assert!(cap == 0 || !t.faces.is_empty());
        }
        let loose = DecodeOptions {
            faces_per_edge: Some(10),
            ..DecodeOptions::default()
        };
        assert_eq!(decode_topology(&z, w, &z, w, &loose).unwrap(), all);
    }

    #[test]
    fn a_manifold_mesh_survives_a_cap_of_two_faces_per_edge() {
        for (faces, v) in [(octahedron(), 6), (icosahedron(), 12)] {
            let truth = mesh_topology(&faces);
            let (ze, we) = realize_edges(v, &truth.edges);
            let mut rng = Rng::new(7);
            let (zf, wf) = all_faces_embedding(&mut rng, v);
            let opts = DecodeOptions {
                faces_per_edge: Some(2),
                ..DecodeOptions::default()
            };
            assert_eq!(decode_topology(&ze, we, &zf, wf, &opts).unwrap(), truth);
        }
    }

    fn check_realized(faces: &[[u32; 3]], v: usize) {
        let truth = mesh_topology(faces);
        let (ze, we) = realize_edges(v, &truth.edges);
        let mut rng = Rng::new(7);
        let (zf, wf) = all_faces_embedding(&mut rng, v);
        let topo = decode_topology(&ze, we, &zf, wf, &DecodeOptions::default()).unwrap();
        assert_eq!(topo, truth);
        let s = compare_topology(&topo, &truth);
        assert_eq!((s.edge.f1, s.face.f1), (1.0, 1.0));
    }

    #[test]
    fn decodes_an_octahedron() {
        let t = mesh_topology(&octahedron());
        // 6 vertices, each adjacent to all but its antipode: 15 - 3 = 12.
        assert_eq!(t.edges.len(), 12);
        assert_eq!(t.faces.len(), 8);
        check_realized(&octahedron(), 6);
    }

    #[test]
    fn decodes_an_icosahedron() {
        let t = mesh_topology(&icosahedron());
        assert_eq!((t.edges.len(), t.faces.len()), (30, 20));
        check_realized(&icosahedron(), 12);
    }

    #[test]
    fn decodes_an_irregular_open_mesh() {
        // A fan of 4 triangles around vertex 0 plus a detached triangle and
        // an isolated vertex 8: irregular degrees need the padding channels.
        let faces = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 6, 7]];
        check_realized(&faces, 9);
    }

    #[test]
    fn face_embedding_rejects_chosen_triangles() {
        // K4 on the unit square; t_2 = (0, 2), t_3 = (2, 0). Triangles with
        // both 2 and 3 have At^2 = 2^4 = 16 > As^2 = (2 * 0.5)^2 = 1.
        let zf = [
            0.0, 0.0, 0.0, 0.0, //
            1.0, 0.0, 0.0, 0.0, //
            1.0, 1.0, 0.0, 2.0, //
            0.0, 1.0, 2.0, 0.0,
        ];
        let edges = [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]];
        let faces = decode_faces(&zf, 4, &edges, &DecodeOptions::default()).unwrap();
        assert_eq!(faces, [[0, 1, 2], [0, 1, 3]]);
        // Edge lists in any direction, with duplicates and self-loops.
        let messy = [
            [3, 2],
            [1, 0],
            [2, 0],
            [0, 3],
            [2, 1],
            [3, 1],
            [1, 0],
            [2, 2],
        ];
        let again = decode_faces(&zf, 4, &messy, &DecodeOptions::default()).unwrap();
        assert_eq!(again, faces);
    }

    #[test]
    fn random_faces_match_brute_force() {
        let mut rng = Rng::new(3);
        let ze = random_embeddings(&mut rng, 60, 8, 1.25, 0.0);
        let edges = decode_edges(&ze, 8, &DecodeOptions::default()).unwrap();
        let zf = random_embeddings(&mut rng, 60, 6, 0.8, 0.0);
        let faces = decode_faces(&zf, 6, &edges, &DecodeOptions::default()).unwrap();
        let want = brute_faces(&zf, 6, &edges);
        assert!(
            want.len() > 20,
            "too few faces to be a test: {}",
            want.len()
        );
        assert_eq!(faces, want);
    }

    #[test]
    fn a_face_probability_matches_brute_force_and_keeps_the_default_faces() {
        let mut rng = Rng::new(13);
        let (v, we, wf) = (40, 8, 6);
        let ze = random_embeddings(&mut rng, v, we, 1.1, 0.0);
        let zf = random_embeddings(&mut rng, v, wf, 0.9, 0.0);
        let row = |z: &[f32], w: usize, i: usize| z[i * w..(i + 1) * w].to_vec();
        let sigma = |x: f32| 1.0 / (1.0 + crate::math::exp64(-(x as f64)));
        let d = |i: usize, j: usize| edge_interval(&row(&ze, we, i), &row(&ze, we, j));
        let min = 1.0 / 16.0;
        // every triangle of every pair, tested by its probability directly
        let mut faces = Vec::new();
        for i in 0..v {
            for j in i + 1..v {
                for k in j + 1..v {
                    let f = face_interval(&row(&zf, wf, i), &row(&zf, wf, j), &row(&zf, wf, k));
                    if sigma(f) * sigma(d(i, j)) * sigma(d(j, k)) * sigma(d(i, k)) > min {
                        faces.push([i as u32, j as u32, k as u32]);
                    }
                }
            }
        }
        let mut edges = brute_edges(&ze, we);
        edges.extend(faces.iter().flat_map(face_edges));
        edges.sort_unstable();
        edges.dedup();
        let opts = DecodeOptions {
            min_face_probability: Some(min),
            ..DecodeOptions::default()
        };
        let got = decode_topology(&ze, we, &zf, wf, &opts).unwrap();
        assert_eq!(got, Topology { edges, faces });
        let plain = decode_topology(&ze, we, &zf, wf, &DecodeOptions::default()).unwrap();
        assert!(plain.faces.iter().all(|f| got.faces.contains(f)));
        let recovered = got
            .edges
            .iter()
            .filter(|e| d(e[0] as usize, e[1] as usize) <= 0.0);
        assert!(recovered.count() > 0 && got.faces.len() > plain.faces.len() + 5);
        // the cap then keeps a subset, at most two faces an edge
        let capped = DecodeOptions {
            faces_per_edge: Some(2),
            ..opts
        };
        let c = decode_topology(&ze, we, &zf, wf, &capped).unwrap();
        assert!(c.faces.iter().all(|f| got.faces.contains(f)) && !c.faces.is_empty());
        for e in &c.edges {
            let on = c
                .faces
                .iter()
                .filter(|f| f.contains(&e[0]) && f.contains(&e[1]));
            assert!(on.count() <= 2, "{e:?}");
        }
        for bad in [0.0, 1.0, -0.5, 2.0, f64::NAN] {
            let opts = DecodeOptions {
                min_face_probability: Some(bad),
                ..DecodeOptions::default()
            };
            let err = decode_topology(&ze, we, &zf, wf, &opts).unwrap_err();
            assert!(
                matches!(err, TopologyError::InvalidFaceProbability(_)),
                "{bad}"
            );
        }
    }

    #[test]
    fn rejects_bad_edge_indices() {
        let o = DecodeOptions::default();
        assert_eq!(
            decode_faces(&[0.0; 6], 2, &[[0, 1], [2, 3]], &o),
            Err(TopologyError::EdgeIndexOutOfRange {
                edge: 1,
                index: 3,
                vertex_count: 3
            })
        );
        assert_eq!(
            decode_faces(&[], 2, &[[0, 0]], &o),
            Err(TopologyError::EdgeIndexOutOfRange {
                edge: 0,
                index: 0,
                vertex_count: 0
            })
        );
    }

    proptest! {
        #[test]
        fn decode_matches_brute_force(
            h in 1usize..6,
            v in 0usize..30,
            seed in any::<u64>(),
            ts in 0.5f32..2.0,
            tile in 1usize..40,
        ) {
            let w = 2 * h;
            let mut rng = Rng::new(seed);
            let ze = random_embeddings(&mut rng, v, w, ts, 0.0);
            let opts = DecodeOptions { tile, ..DecodeOptions::default() };
            let edges = decode_edges(&ze, w, &opts).unwrap();
            prop_assert_eq!(&edges, &brute_edges(&ze, w));
            let zf = random_embeddings(&mut rng, v, w, ts, 0.0);
            let faces = decode_faces(&zf, w, &edges, &opts).unwrap();
            prop_assert_eq!(&faces, &brute_faces(&zf, w, &edges));
            // The inverse sees at least the decoded faces' edges.
            let back = mesh_topology(&faces);
            prop_assert_eq!(&back.faces, &faces);
            prop_assert!(back.edges.iter().all(|e| edges.binary_search(e).is_ok()));
        }
    }
}
