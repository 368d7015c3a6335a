//! Topology decoding and orientation on arbitrary bytes must never panic.
//!
//! Layout: byte 0 = edge half-width - 1 (mod 8; bit 7 set: a face budget of
//! bits 3-6), byte 1 = face half-width - 1 (mod 8; bit 7 set: at most
//! bits 3-6 faces per edge), byte 2 = vertex count (mod 32, about 1,400
//! executions a second on one core, 10M in two hours; bits 6-7: no
//! minimum face probability, 1/16, 1/2, or 0, which must fail), byte 3 = flags (bit 0: values
//! are raw little-endian f32, else one signed byte / 16 each; bit 1: pad the
//! face data by one value to exercise length errors), then the values: edge
//! embeddings first, face embeddings after, truncated wherever the data ends.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nexus_core::metrics::{compare_topology, mesh_topology};
use nexus_core::orient::orient_faces;
use nexus_core::topology::{decode_faces, decode_topology, DecodeOptions, TopologyError};

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let (header, body) = data.split_at(4);
    let we = 2 * (header[0] as usize % 8 + 1);
    let wf = 2 * (header[1] as usize % 8 + 1);
    let v = header[2] as usize % 32;
    let raw = header[3] & 1 != 0;
    let values: Vec<f32> = if raw {
        body.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        body.iter().map(|&b| b as i8 as f32 / 16.0).collect()
    };
    let ne = (v * we).min(values.len());
    let nf = (v * wf).min(values.len() - ne);
    let mut nf_end = ne + nf;
    if header[3] & 2 != 0 && nf_end < values.len() {
        nf_end += 1;
    }
    let (edge, face) = (&values[..ne], &values[ne..nf_end]);
    let opts = DecodeOptions {
        // below the 496 pairs of 32 vertices, so the caps are met
        max_edges: 128,
        max_faces: 128,
        tile: header[3] as usize >> 2,
        budget: (header[0] & 0x80 != 0).then_some((header[0] as usize >> 3) & 0x0F),
        faces_per_edge: (header[1] & 0x80 != 0).then_some((header[1] as usize >> 3) & 0x0F),
        min_face_probability: [None, Some(1.0 / 16.0), Some(0.5), Some(0.0)]
            [header[2] as usize >> 6],
        ..DecodeOptions::default()
    };
    // Orientation of an arbitrary face soup over the same bytes (indices
    // may be out of range, faces degenerate or non-manifold).
    let soup_positions: Vec<[f32; 3]> =
        values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut soup: Vec<[u32; 3]> = body
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]].map(|b| (b as usize % (v + 2)) as u32))
        .collect();
    let _ = orient_faces(
        &soup_positions[..soup_positions.len().min(v + 1)],
        &mut soup,
    );
    let decoded = decode_topology(edge, we, face, wf, &opts);
    assert!(opts.min_face_probability != Some(0.0) || decoded.is_err());
    let Ok(mut topo) = decoded else {
        return;
    };
    // Decoded lists are canonical and sorted; faces lie on decoded edges.
    assert!(topo.edges.windows(2).all(|w| w[0] < w[1]));
    assert!(topo
        .edges
        .iter()
        .all(|e| e[0] < e[1] && (e[1] as usize) < v));
    assert!(topo.faces.windows(2).all(|w| w[0] < w[1]));
    let back = mesh_topology(&topo.faces);
    assert_eq!(back.faces, topo.faces);
    assert!(back
        .edges
        .iter()
        .all(|e| topo.edges.binary_search(e).is_ok()));
    let s = compare_topology(&back, &topo);
    assert!((0.0..=1.0).contains(&s.edge.f1) && s.face.f1 == 1.0);
    // No edge carries more faces than the cap.
    if let Some(cap) = opts.faces_per_edge {
        let mut uses: Vec<[u32; 2]> = topo
            .faces
            .iter()
            .flat_map(|f| [[f[0], f[1]], [f[1], f[2]], [f[0], f[2]]])
            .collect();
        uses.sort_unstable();
        assert!(uses.chunk_by(|a, b| a == b).all(|run| run.len() <= cap));
    }
    // Re-decoding faces from the edges in reverse order gives the same set
    // (under a budget or a cap: a superset of the kept faces).
    let reversed: Vec<[u32; 2]> = topo.edges.iter().rev().map(|e| [e[1], e[0]]).collect();
    let again = match decode_faces(face, wf, &reversed, &opts) {
        Ok(faces) => faces,
        // Under a budget, a cap or a probability rule the kept edges can hold
        // more triangles than the faces kept, past the limit (a fuzz find).
        Err(TopologyError::TooManyFaces { .. } | TopologyError::TooManyTriangleSteps { .. })
            if opts.budget.is_some()
                || opts.faces_per_edge.is_some()
                || opts.min_face_probability.is_some() =>
        {
            return;
        }
        Err(e) => panic!("re-decoding the decoded edges failed: {e}"),
    };
    if let Some(budget) = opts.budget {
        assert!(topo.edges.len() <= budget * 3 / 2 && topo.faces.len() <= budget);
    }
    if opts.min_face_probability.is_some() {
        // faces by probability, not by their own interval: nothing to compare
    } else if opts.budget.is_none() && opts.faces_per_edge.is_none() {
        assert_eq!(again, topo.faces);
    } else {
        assert!(topo.faces.iter().all(|f| again.binary_search(f).is_ok()));
    }
    // Orient with positions from the first face channels (any values).
    let positions: Vec<[f32; 3]> = (0..v)
        .map(|i| {
            let z = |k: usize| face.get(i * wf + k % wf).copied().unwrap_or(0.0);
            [z(0), z(1), z(2)]
        })
        .collect();
    let before = mesh_topology(&topo.faces);
    if let Ok(stats) = orient_faces(&positions, &mut topo.faces) {
        assert!(stats.closed_components + stats.non_orientable_components <= stats.components);
        assert!(stats.flipped_faces <= topo.faces.len());
        // Orientation only changes winding.
        assert_eq!(mesh_topology(&topo.faces), before);
    }
});
