//! The topology autoencoder of the shipped bundle: a mesh's faces encoded to
//! per-vertex latents, decoded to edge and face embeddings, and read back as
//! faces by the spacetime intervals; then scored against the mesh's own.
//!
//! `cargo run --release -p nexus-examples --bin topology [-- MESH]`
//! (default: the repository's rock fixture).

use std::error::Error;
use std::path::{Path, PathBuf};

use nexus_core::mesh::quantize_mesh;
use nexus_core::metrics::{compare_topology, mesh_topology};
use nexus_core::topology::{decode_topology, DecodeOptions};
use nexus_engine::{Bundle, TopologyModels};
use nexus_formats::read_mesh_file;

fn main() -> Result<(), Box<dyn Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let input = std::env::args()
        .nth(1)
        .map_or(root.join("tests/fixtures/rock.ply"), PathBuf::from);

    let models = TopologyModels::from_bundle(&Bundle::from_dir(&root.join("models/nexus-tiny"))?)?;
    let (normalized, _) = read_mesh_file(&input)?.into_mesh().normalized()?;
    let mesh = quantize_mesh(&normalized, models.dims.depth)?.to_mesh();

    let e = models.roundtrip_embeddings(&mesh.positions, &mesh.faces, 1)?;
    let decoded = decode_topology(
        &e.edge,
        e.edge_width,
        &e.face,
        e.face_width,
        &DecodeOptions::default(),
    )?;
    let scores = compare_topology(&decoded, &mesh_topology(&mesh.faces));
    println!(
        "{} vertices, {} faces: decoded {} edges and {} faces; face F1 {:.3}, edge F1 {:.3}",
        mesh.positions.len(),
        mesh.faces.len(),
        decoded.edges.len(),
        decoded.faces.len(),
        scores.face.f1,
        scores.edge.f1
    );
    Ok(())
}
