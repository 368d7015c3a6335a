//! Reading and writing mesh files, with the path in every error.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use nexus_core::Mesh;
use nexus_formats::{read_mesh_file, write_mesh_file, Format, MeshData};

/// Every mesh file under `root` (by extension), as (relative path with `/`,
/// path), sorted. Links to folders are not followed, so a link loop (`l -> .`)
/// is walked once; links to files are read as the files they name.
pub fn mesh_files_under(root: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut stack = vec![root.to_path_buf()];
    let mut files = Vec::new();
    while let Some(dir) = stack.pop() {
        let entries =
            std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))?;
        for entry in entries {
            let entry = entry.with_context(|| format!("reading {}", dir.display()))?;
            let path = entry.path();
            let kind = entry
                .file_type()
                .with_context(|| format!("reading {}", path.display()))?;
            if kind.is_dir() {
                stack.push(path);
            } else if !path.is_dir() && Format::from_path(&path).is_some() {
                let relative = path.strip_prefix(root).unwrap_or(&path);
                let relative = relative
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/");
                files.push((relative, path));
            }
        }
    }
    files.sort();
    Ok(files)
}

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

/// Fails unless a mesh can be written to `path` (by its extension): call it
/// before the work, so that a bad `-o` fails at once.
pub fn check_output(path: &Path) -> Result<()> {
    nexus_formats::writable_format(path)
        .map(|_| ())
        .with_context(|| format!("writing {}", path.display()))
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
