//! `select_surface` on real artist meshes, as the pipeline sees them
//! (vertices merged into depth-9 cells): offered the true faces at one
//! score, it keeps 90.3% of them on val (measured 2026-12-21). Of the 9.7%
//! it drops, 0.4% are on edges with more than two faces; the rest are parts
//! that overlap or pass through each other (kit-bashed low-poly models; the
//! worst mesh, a torch whose flame crosses itself, keeps 62%), which the
//! crossing test refuses by design. A shrink of 0.1 instead of 0.02 keeps
//! 91.3%. The floor guards against a regression.

use std::path::PathBuf;

use nexus_core::mesh::{dequantize_point, quantize_mesh};
use nexus_core::surface::{select_surface, SurfaceOptions};

/// The val meshes of the real dataset (CI has it: the test fails, not skips, without it).
fn val_meshes() -> Vec<(String, nexus_formats::MeshData)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes/val");
    assert!(dir.is_dir(), "{} is missing", dir.display());
    let mut files: Vec<PathBuf> = walk(&dir);
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let m = nexus_formats::read_mesh_file(&p).unwrap();
            (p.display().to_string(), m)
        })
        .collect()
}

fn walk(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if nexus_formats::Format::from_path(&p).is_some() {
            out.push(p);
        }
    }
    out
}

#[test]
fn the_true_faces_of_val_meshes_are_kept() {
    let opts = SurfaceOptions::default();
    let (mut kept, mut offered, mut worst) = (0usize, 0usize, (1.0f64, String::new()));
    let mut crowded = 0usize; // true faces with an edge of more than two faces
    for (name, m) in val_meshes() {
        // What the pipeline sees: the vertices merged into depth-9 cells
        // (seams' duplicate vertices become one), degenerate and duplicate
        // faces dropped.
        let (mesh, _) = m.into_mesh().normalized().unwrap();
        let q = quantize_mesh(&mesh, 9).unwrap();
        let positions: Vec<[f32; 3]> = q.cells.iter().map(|&c| dequantize_point(c, 9)).collect();
        let mut faces: Vec<[u32; 3]> = q
            .faces
            .iter()
            .map(|f| {
                let mut s = *f;
                s.sort_unstable();
                s
            })
            .collect();
        faces.sort_unstable();
        faces.dedup();
        let mut on_edge = std::collections::HashMap::new();
        for f in &faces {
            for e in [[f[0], f[1]], [f[1], f[2]], [f[0], f[2]]] {
                *on_edge.entry(e).or_insert(0usize) += 1;
            }
        }
        crowded += faces
            .iter()
            .filter(|f| {
                [[f[0], f[1]], [f[1], f[2]], [f[0], f[2]]]
                    .iter()
                    .any(|e| on_edge[e] > 2)
            })
            .count();
        let scores = vec![0.0; faces.len()];
        let out = select_surface(&positions, &faces, &scores, -1.0, None, &opts).unwrap();
        let share = out.len() as f64 / faces.len().max(1) as f64;
        if share < worst.0 {
            worst = (share, name);
        }
        kept += out.len();
        offered += faces.len();
    }
    let share = kept as f64 / offered as f64;
    eprintln!(
        "kept {kept} of {offered} true faces ({share:.4}); {crowded} are on edges of more than two faces; worst {:.3} {}",
        worst.0, worst.1
    );
    assert!(share > 0.89, "kept only {share:.4} of the true faces");
}
