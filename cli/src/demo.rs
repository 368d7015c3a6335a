//! `nexus demo`: what is real today, on the built-in sample mesh. Until the
//! models land this is the main command: normalize and quantize the sample,
//! round-trip its vertex octree through the binary container, scramble and
//! repair its winding, measure it against the original and write it out.

use std::path::Path;
use std::time::Instant;

use anyhow::{ensure, Result};
use nexus_core::{
    mesh::{mesh_info, quantize_mesh, DEFAULT_DEPTH},
    metrics::{evaluate_meshes, EvalOptions},
    octree::{encode_octree, Octree},
    orient::orient_faces,
    Mesh, Rng,
};
use serde_json::json;

use crate::{commands::info_json, files, sample_mesh};

pub fn run(output: &Path, json_out: bool) -> Result<()> {
    let start = Instant::now();
    let original = sample_mesh::pawn();
    let (normalized, _) = original.normalized()?;

    // Vertices: quantize at the default depth and round-trip the octree.
    let quantized = quantize_mesh(&normalized, DEFAULT_DEPTH)?;
    let octree = encode_octree(&quantized.cells, DEFAULT_DEPTH)?;
    let container = octree.to_bytes();
    let decoded = Octree::from_bytes(&container)?.decode()?;
    ensure!(
        decoded == quantized.cells,
        "octree round trip changed the vertices"
    );

    // Topology: flip a random half of the faces, then orient them again.
    let mut mesh: Mesh = quantized.to_mesh();
    let mut rng = Rng::new(0);
    let mut flipped = 0;
    for f in mesh.faces.iter_mut() {
        if rng.next_f32() < 0.5 {
            f.swap(1, 2);
            flipped += 1;
        }
    }
    let scrambled_oriented = mesh_info(&mesh).consistently_oriented;
    let stats = orient_faces(&mesh.positions, &mut mesh.faces)?;
    let restored = mesh
        .faces
        .iter()
        .zip(&quantized.faces)
        .filter(|(a, b)| a == b || rotations(**a).contains(b))
        .count();
    let info = mesh_info(&mesh);

    // Metrics: the quantized, re-oriented mesh against the original.
    let eval = evaluate_meshes(&mesh, &original, &EvalOptions::default())?;
    files::write(output, &files::mesh_data(mesh))?;

    let report = json!({
        "sample": "pawn (built in)",
        "depth": DEFAULT_DEPTH,
        "octree": {
            "vertices": octree.vertex_count(),
            "levels": octree.levels.iter().map(Vec::len).collect::<Vec<_>>(),
            "container_bytes": container.len(),
            "bits_per_vertex": container.len() as f64 * 8.0 / octree.vertex_count() as f64,
            "round_trip_exact": true,
        },
        "orient": {
            "faces_flipped_at_random": flipped,
            "consistent_before": scrambled_oriented,
            "consistent_after": info.consistently_oriented,
            "faces_matching_original_winding": restored,
            "faces": info.faces,
            "components": stats.components,
            "closed_components": stats.closed_components,
        },
        "mesh": info_json(&info, false),
        "metrics_vs_original": {"cd": eval.cd, "hd": eval.hd, "ecd": eval.ecd, "nc": eval.nc},
        "output": output.display().to_string(),
        "seconds": start.elapsed().as_secs_f64(),
    });
    if json_out {
        println!("{report}");
    } else {
        eprintln!(
            "sample mesh: built-in pawn, {} vertices, {} faces",
            original.positions.len(),
            original.faces.len()
        );
        eprintln!(
            "octree (depth {DEFAULT_DEPTH}): {} vertices in {} bytes ({:.1} bits/vertex), round trip exact",
            octree.vertex_count(),
            container.len(),
            container.len() as f64 * 8.0 / octree.vertex_count() as f64
        );
        eprintln!(
            "orient: flipped {flipped} faces at random, repaired {restored}/{} to the original winding (consistent: {})",
            info.faces, info.consistently_oriented
        );
        eprintln!(
            "metrics vs original: CD {:.5}  HD {:.5}  ECD {:.5}  NC {:.5}",
            eval.cd, eval.hd, eval.ecd, eval.nc
        );
        eprintln!(
            "wrote {} in {:.2} s",
            output.display(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The three rotations of a face (the same winding).
fn rotations(f: [u32; 3]) -> [[u32; 3]; 3] {
    [f, [f[1], f[2], f[0]], [f[2], f[0], f[1]]]
}
