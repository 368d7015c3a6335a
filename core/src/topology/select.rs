//! A surface from the decoded intervals: candidate faces scored by their
//! probability (and the input points' evidence) go through
//! [`select_surface_from`], which keeps at most two faces an edge.

use alloc::vec;
use alloc::vec::Vec;

use super::edges::edges_above;
use super::faces::{candidate_threshold, face_log_probability, triangles_where};
use super::{shared_vertex_count, DecodeOptions, TopologyError};
use crate::interval::edge_interval;
use crate::math::ln64;
use crate::metrics::{face_edges, Topology};
use crate::surface::{
    check_every, flip_edges, nearest_vertices, select_surface_from, EarScore, Evidence,
    SurfaceOptions, FLIP_BEND,
};

/// Edges and faces that form a surface: the candidate faces (triangles of
/// the pairs with `σ(d) > fill_probability` whose probability `σ(face) Π
/// σ(edge)` exceeds it) go through
/// [`select_surface`](crate::surface::select_surface), scored by their
/// log-probability, the first pass taking those above
/// `surface.min_probability`. `opts` gives the caps and the face budget; its
/// `faces_per_edge` and `min_face_probability` are not used (the surface
/// has at most two faces per edge, and its own probabilities). The edges
/// are those of the kept faces.
///
/// With `evidence` (the input points), each vertex's
/// `surface.neighbour_edges` nearest vertices join the candidate edges, and
/// a face scores `max(log p, log min_learned_probability)` plus its
/// [`Evidence`] log-likelihood; hole filling then offers the boundary's
/// ears whose log-likelihood is above `log min_probability`.
///
/// `keep_going` is asked between the steps and every
/// [`CHECK_EVERY`](crate::surface::CHECK_EVERY) candidates within them: `false` stops the decoding with
/// [`SurfaceError::Cancelled`](crate::surface::SurfaceError::Cancelled).
#[allow(clippy::too_many_arguments)]
pub fn decode_surface(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
    positions: &[[f32; 3]],
    opts: &DecodeOptions,
    surface: &SurfaceOptions,
    evidence: Option<&Evidence>,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<Topology, TopologyError> {
    let ve = shared_vertex_count(edge, edge_width, face, face_width)?;
    if positions.len() != ve {
        return Err(TopologyError::VertexCountMismatch {
            edge: ve,
            face: positions.len(),
        });
    }
    surface.check().map_err(TopologyError::Surface)?;
    let (main, fill) = (surface.min_probability, surface.fill_probability);
    let fill = fill.min(main);
    let floor = surface.min_learned_probability;
    let ze = |i: u32| &edge[i as usize * edge_width..(i as usize + 1) * edge_width];
    let face_log_p = |f: &[u32; 3]| face_log_probability(edge, edge_width, face, face_width, f);
    let mut candidate_edges = strongest_edges_per_vertex(
        edges_above(edge, edge_width, candidate_threshold(fill), opts)?,
        ve,
        surface.candidates_per_vertex,
        |e| edge_interval(ze(e[0]), ze(e[1])),
    );
    // Non-finite positions give no neighbours here; select_surface_from
    // refuses them below.
    let geometry = evidence.map(|ev| {
        let (near, spacing) = nearest_vertices(positions, surface.neighbour_edges);
        candidate_edges.extend(near);
        candidate_edges.sort_unstable();
        candidate_edges.dedup();
        ev.face_scorer(positions, spacing, surface)
    });
    let log_floor = if geometry.is_some() {
        ln64(floor)
    } else {
        f64::NEG_INFINITY
    };
    let min_log_p = ln64(fill);
    // A candidate passes the fill floor on each part: the learned one first
    // (cheap), then the evidence; it scores their sum.
    // The candidate graph has a bounded degree, so its triangles grow with
    // the vertices, not the budget: the cap of the threshold decoding would
    // refuse a budget's worth of extra vertices.
    let per_vertex = surface.candidates_per_vertex + surface.neighbour_edges;
    let bounded = DecodeOptions {
        max_faces: opts
            .max_faces
            .max(positions.len().saturating_mul(per_vertex * per_vertex / 2)),
        ..*opts
    };
    check_every(0, keep_going).map_err(TopologyError::Surface)?;
    let candidates = triangles_where(face, face_width, &candidate_edges, &bounded, |f| {
        face_log_p(f).max(log_floor) > min_log_p
    })?;
    // (face, score, whether the first pass may take it: its learned part
    // above `main`); the score adds the evidence, which only orders
    let log_main = ln64(main);
    let mut scored: Vec<([u32; 3], f64, bool)> = Vec::new();
    for (n, f) in candidates.iter().enumerate() {
        check_every(n, keep_going).map_err(TopologyError::Surface)?;
        let learned = face_log_p(f).max(log_floor);
        let first = learned >= log_main;
        match &geometry {
            None => scored.push((*f, learned, first)),
            Some(g) => {
                let e = g(f);
                if e > min_log_p {
                    scored.push((*f, learned + e, first));
                }
            }
        }
    }
    let cap = surface
        .candidates_per_vertex
        .saturating_mul(positions.len());
    if scored.len() > cap {
        // the likeliest `cap` (ties: the earlier candidate), in candidate order
        let mut order: Vec<usize> = (0..scored.len()).collect();
        order.select_nth_unstable_by(cap, |&a, &b| {
            scored[b].1.total_cmp(&scored[a].1).then(a.cmp(&b))
        });
        order.truncate(cap);
        order.sort_unstable();
        scored = order.into_iter().map(|i| scored[i]).collect();
    }
    let candidates: Vec<[u32; 3]> = scored.iter().map(|c| c.0).collect();
    let scores: Vec<f64> = scored.iter().map(|c| c.1).collect();
    let first: Vec<bool> = scored.iter().map(|c| c.2).collect();
    // an ear is no candidate: it must pass the first pass's floor on the
    // evidence alone (the floor of candidates let a face across the inside
    // of a pot through)
    let ear_score = geometry.as_ref().map(|g| {
        move |f: &[u32; 3]| {
            let e = g(f);
            (e > log_main).then_some(e)
        }
    });
    let mut faces = select_surface_from(
        positions,
        &candidates,
        &scores,
        &first,
        opts.budget,
        surface,
        ear_score.as_ref().map(|f| f as EarScore),
        keep_going,
    )
    .map_err(TopologyError::Surface)?;
    // each quad's better diagonal, by the same evidence
    if let Some(g) = &geometry {
        flip_edges(positions, &mut faces, g, FLIP_BEND);
    }
    faces.sort_unstable();
    let mut edges: Vec<[u32; 2]> = faces.iter().flat_map(face_edges).collect();
    edges.sort_unstable();
    edges.dedup();
    Ok(Topology { edges, faces })
}

/// The edges among the `k` strongest (by `score`, ties: the lower index
/// pair) of either of their vertices, in input order: weak embeddings put
/// most pairs above a low threshold, and their triangles grow as V^3.
fn strongest_edges_per_vertex(
    edges: Vec<[u32; 2]>,
    vertices: usize,
    k: usize,
    score: impl Fn(&[u32; 2]) -> f32,
) -> Vec<[u32; 2]> {
    let mut degree = vec![0usize; vertices];
    for e in &edges {
        degree[e[0] as usize] += 1;
        degree[e[1] as usize] += 1;
    }
    if degree.iter().all(|&d| d <= k) {
        return edges;
    }
    let scores: Vec<f32> = edges.iter().map(&score).collect();
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); vertices];
    for (n, e) in edges.iter().enumerate() {
        incident[e[0] as usize].push(n);
        incident[e[1] as usize].push(n);
    }
    let mut keep = vec![false; edges.len()];
    for list in &mut incident {
        list.sort_unstable_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        for &n in list.iter().take(k) {
            keep[n] = true;
        }
    }
    edges
        .into_iter()
        .zip(keep)
        .filter_map(|(e, kept)| kept.then_some(e))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{compare_topology, mesh_topology};
    use crate::rng::Rng;
    use crate::surface::SurfaceError;

    /// Uninformative embeddings (every interval 0: each face has probability
    /// 1/16) for `v` vertices.
    fn flat_embeddings(v: usize) -> Vec<f32> {
        alloc::vec![0.0; v * 8]
    }

    /// The test icosphere, its faces, and 4,000 points sampled on it as evidence.
    fn sphere_and_its_points() -> (Vec<[f32; 3]>, Vec<[u32; 3]>, Evidence) {
        let (positions, faces) = crate::test_shapes::icosphere();
        let mesh = crate::Mesh {
            positions: positions.clone(),
            faces: faces.clone(),
        };
        let s = crate::sample::sample_surface(&mesh, 4000, &mut Rng::new(3)).unwrap();
        (
            positions,
            faces,
            Evidence::new(&s.points, &s.normals).unwrap(),
        )
    }

    /// `decode_surface` of uninformative embeddings over `positions`, with
    /// the default decode options.
    fn decode_flat(
        positions: &[[f32; 3]],
        surface: &SurfaceOptions,
        evidence: Option<&Evidence>,
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<Topology, TopologyError> {
        let z = flat_embeddings(positions.len());
        let opts = DecodeOptions::default();
        decode_surface(
            &z, 8, &z, 8, positions, &opts, surface, evidence, keep_going,
        )
    }

    #[test]
    fn evidence_alone_recovers_a_sphere_from_uninformative_embeddings() {
        let (positions, truth, evidence) = sphere_and_its_points();
        let decode = |evidence: Option<&Evidence>| {
            decode_flat(
                &positions,
                &SurfaceOptions::default(),
                evidence,
                &mut || true,
            )
            .unwrap()
        };
        let with = decode(Some(&evidence));
        let scores = compare_topology(&with, &mesh_topology(&truth));
        assert!(scores.face.f1 > 0.95, "{scores:?}");
        // the intervals alone say nothing here
        let without = compare_topology(&decode(None), &mesh_topology(&truth));
        assert!(without.face.f1 < 0.5, "{without:?}");
        // a bad option is an error, not a panic
        let bad = SurfaceOptions {
            evidence_scale: f64::NAN,
            ..SurfaceOptions::default()
        };
        let err = decode_flat(&positions, &bad, Some(&evidence), &mut || true).unwrap_err();
        assert!(matches!(
            err,
            TopologyError::Surface(SurfaceError::InvalidOption {
                name: "evidence_scale",
                ..
            })
        ));
    }

    #[test]
    fn keep_going_is_asked_through_the_work_and_false_stops_it() {
        let (positions, _, evidence) = sphere_and_its_points();
        let run = |keep_going: &mut dyn FnMut() -> bool| {
            decode_flat(
                &positions,
                &SurfaceOptions::default(),
                Some(&evidence),
                keep_going,
            )
        };
        let mut asked = 0;
        let whole = run(&mut || {
            asked += 1;
            true
        })
        .unwrap();
        assert!(asked >= 4, "asked {asked} times");
        // a cancel at any check: an error, never a partial surface
        for stop_at in [1, 2, asked] {
            let mut n = 0;
            let err = run(&mut || {
                n += 1;
                n < stop_at
            })
            .unwrap_err();
            assert_eq!(err, TopologyError::Surface(SurfaceError::Cancelled));
        }
        assert!(!whole.faces.is_empty());
    }

    #[test]
    fn strongest_edges_keep_the_top_k_of_either_vertex() {
        // a star around 0 with scores by the leaf's index, and one edge 1-2
        let edges: Vec<[u32; 2]> = (1..6).map(|j| [0, j]).chain([[1, 2]]).collect();
        let score = |e: &[u32; 2]| if e[0] == 0 { e[1] as f32 } else { 0.5 };
        // k = 2: vertex 0 keeps 0-5 and 0-4; each leaf keeps its own edges
        let got = strongest_edges_per_vertex(edges.clone(), 6, 2, score);
        assert_eq!(got, edges, "every edge is in the top 2 of a leaf");
        // k = 1: a leaf of degree 1 keeps its one edge; 1 and 2 keep 0-1 and 0-2
        // over 1-2, and 0 keeps 0-5, so 1-2 goes
        let got = strongest_edges_per_vertex(edges.clone(), 6, 1, score);
        assert_eq!(got, vec![[0, 1], [0, 2], [0, 3], [0, 4], [0, 5]]);
        // k = 0 keeps nothing
        assert!(strongest_edges_per_vertex(edges, 6, 0, score).is_empty());
    }
}
