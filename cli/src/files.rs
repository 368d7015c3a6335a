//! Reading and writing mesh files, with the path in every error.

use std::path::Path;

use anyhow::{Context, Result};
use nexus_core::Mesh;
use nexus_formats::{read_mesh_file, write_mesh_file, MeshData};

/// Reads any supported mesh or point file.
pub fn read(path: &Path) -> Result<MeshData> {
    read_mesh_file(path).with_context(|| format!("reading {}", path.display()))
}

/// Reads a file and validates it as a mesh (vertices, finite, indices in range).
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let mesh = read(path)?.into_mesh();
    mesh.validate()
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(mesh)
}

/// Like [`read_mesh`], and the mesh must have faces.
pub fn read_surface(path: &Path) -> Result<Mesh> {
    let mesh = read_mesh(path)?;
    anyhow::ensure!(
        !mesh.faces.is_empty(),
        "{} has no faces (a surface is needed)",
        path.display()
    );
    Ok(mesh)
}

/// Writes a mesh or point set; the format follows the extension.
pub fn write(path: &Path, data: &MeshData) -> Result<()> {
    write_mesh_file(path, data).with_context(|| format!("writing {}", path.display()))
}

pub fn mesh_data(mesh: Mesh) -> MeshData {
    MeshData {
        positions: mesh.positions,
        normals: None,
        faces: mesh.faces,
    }
}
