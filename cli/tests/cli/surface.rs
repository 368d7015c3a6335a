//! `select_surface` on real artist meshes: offered the true faces (all at
//! one score), it keeps 90.3% of them on val (measured 2026-12-21; the
//! worst mesh, a torch whose flame passes through itself, 60%). What it
//! drops is refused by design: faces beyond two on an edge, and parts that
//! overlap or pass through each other. How the 9.7% split between the two
//! is not measured yet. The floor guards against a regression.

use std::path::PathBuf;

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
    for (name, m) in val_meshes() {
        let mut faces: Vec<[u32; 3]> = m
            .faces
            .iter()
            .map(|f| {
                let mut s = *f;
                s.sort_unstable();
                s
            })
            .filter(|f| f[0] != f[1] && f[1] != f[2])
            .collect();
        faces.sort_unstable();
        faces.dedup();
        let scores = vec![0.0; faces.len()];
        let out = select_surface(&m.positions, &faces, &scores, -1.0, None, &opts).unwrap();
        let share = out.len() as f64 / faces.len().max(1) as f64;
        if share < worst.0 {
            worst = (share, name);
        }
        kept += out.len();
        offered += faces.len();
    }
    let share = kept as f64 / offered as f64;
    eprintln!(
        "kept {kept} of {offered} true faces ({share:.4}); worst {:.3} {}",
        worst.0, worst.1
    );
    assert!(share > 0.89, "kept only {share:.4} of the true faces");
}
