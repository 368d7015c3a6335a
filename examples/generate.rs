//! A mesh from a point cloud: sample points with normals on a mesh file,
//! generate with the shipped bundle, write the result.
//!
//! `cargo run --release -p nexus-examples --bin generate [-- IN [OUT] [FACES]]`
//! (default: the repository's rock fixture, `generated.obj`, 60 faces).

use std::error::Error;
use std::path::{Path, PathBuf};

use nexus_core::rng::Rng;
use nexus_core::sample::sample_surface;
use nexus_engine::{Bundle, GenerateOptions, Pipeline, Progress};
use nexus_formats::{read_mesh_file, write_mesh_file, MeshData};

fn main() -> Result<(), Box<dyn Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut args = std::env::args().skip(1);
    let input = args
        .next()
        .map_or(root.join("tests/fixtures/rock.ply"), PathBuf::from);
    let output = args
        .next()
        .map_or(PathBuf::from("generated.obj"), PathBuf::from);
    let faces: u32 = args.next().map_or(Ok(60), |s| s.parse())?;

    // a point cloud with normals, as a scanner would give
    let mesh = read_mesh_file(&input)?.into_mesh();
    let cloud = sample_surface(&mesh, 8192, &mut Rng::new(0))?;

    let pipeline = Pipeline::from_bundle(&Bundle::from_dir(&root.join("models/nexus-tiny"))?)?;
    let options = GenerateOptions {
        faces: Some(faces),
        ..GenerateOptions::default()
    };
    let mut stage = None;
    let mut report = |p: &Progress| {
        if stage != Some(p.stage) {
            stage = Some(p.stage);
            eprintln!("{:?}", p.stage);
        }
        true // false cancels
    };
    let generated = pipeline.generate(&cloud.points, &cloud.normals, &options, &mut report)?;

    let out = MeshData {
        positions: generated.mesh.positions,
        normals: None,
        faces: generated.mesh.faces,
    };
    write_mesh_file(&output, &out)?;
    println!(
        "{}: {} vertices, {} faces",
        output.display(),
        out.positions.len(),
        out.faces.len()
    );
    Ok(())
}
