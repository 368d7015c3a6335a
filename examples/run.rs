//! Runs each example program as a user would, without arguments (and
//! `generate` with an output path), and checks what it says.

use std::process::Command;

fn run(binary: &str, args: &[&str]) -> String {
    let out = Command::new(binary).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{binary} failed: {}{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn octree_decodes_the_cells_it_encoded() {
    let out = run(env!("CARGO_BIN_EXE_octree"), &[]);
    assert!(out.contains("19 vertices -> 19 cells"), "{out}");
    assert!(out.contains("equal to the quantized ones"), "{out}");
}

#[test]
fn topology_round_trip_prints_its_scores() {
    let out = run(env!("CARGO_BIN_EXE_topology"), &[]);
    assert!(out.contains("19 vertices, 34 faces: decoded"), "{out}");
    assert!(out.contains("face F1 0."), "{out}");
}

#[test]
fn generate_writes_a_mesh_of_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("generated.obj");
    let rock = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/rock.ply");
    let out = run(
        env!("CARGO_BIN_EXE_generate"),
        &[rock, path.to_str().unwrap(), "40"],
    );
    let mesh = nexus_formats::read_mesh_file(&path).unwrap();
    assert!(!mesh.faces.is_empty() && mesh.faces.len() <= 40, "{out}");
}
