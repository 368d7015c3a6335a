//! Mesh files: reading OBJ, PLY, STL, glTF and GLB bytes; writing GLB, OBJ
//! and PLY.

use nexus_formats::{read_mesh as read, write_mesh as write, Format, MeshData};
use wasm_bindgen::prelude::*;

use crate::convert::{flat_f32, flat_u32, object, points, triangles};

fn parse_format(name: &str) -> Result<Format, JsError> {
    Ok(match name.to_ascii_lowercase().as_str() {
        "obj" => Format::Obj,
        "ply" => Format::Ply,
        "stl" => Format::Stl,
        "gltf" => Format::Gltf,
        "glb" => Format::Glb,
        _ => {
            return Err(JsError::new(&format!(
                "unknown mesh format {name:?} (expected obj, ply, stl, gltf or glb)"
            )))
        }
    })
}

fn format_name(format: Format) -> &'static str {
    match format {
        Format::Obj => "obj",
        Format::Ply => "ply",
        Format::Stl => "stl",
        Format::Gltf => "gltf",
        Format::Glb => "glb",
    }
}

/// Reads a mesh or point cloud. `format` is `"obj"`, `"ply"`, `"stl"`,
/// `"gltf"` or `"glb"` (for instance the file extension); without it the
/// format is recognised from the content. glTF buffers must be embedded
/// (GLB BIN chunk or `data:` URIs). STL and glTF vertices at exactly equal
/// positions are welded (so a GLB from `writeMesh`, its vertices split at
/// creases for shading, reads back as the mesh written); a glTF's normals
/// are then kept only when the merged vertices' normals agree.
///
/// Returns `{ format, positions: Float32Array, indices: Uint32Array,
/// normals: Float32Array | null }`.
#[wasm_bindgen(js_name = readMesh)]
pub fn read_mesh(bytes: &[u8], format: Option<String>) -> Result<JsValue, JsError> {
    let format = match format {
        Some(name) => parse_format(&name)?,
        None => Format::sniff(bytes).ok_or_else(|| {
            JsError::new("unrecognised mesh file (expected OBJ, PLY, STL, glTF or GLB)")
        })?,
    };
    let mesh = read(bytes, format)?;
    let normals = match &mesh.normals {
        Some(n) => flat_f32(n).into(),
        None => JsValue::NULL,
    };
    Ok(object(&[
        ("format", format_name(format).into()),
        ("positions", flat_f32(&mesh.positions).into()),
        ("indices", flat_u32(&mesh.faces).into()),
        ("normals", normals),
    ]))
}

/// Encodes a mesh as `"glb"`, `"obj"` or `"ply"` bytes. `normals`, when
/// given, holds one normal per vertex.
#[wasm_bindgen(js_name = writeMesh)]
pub fn write_mesh(
    positions: &[f32],
    indices: &[u32],
    format: &str,
    normals: Option<Vec<f32>>,
) -> Result<Vec<u8>, JsError> {
    let format = parse_format(format)?;
    let mesh = MeshData {
        positions: points(positions, "positions")?,
        normals: normals.map(|n| points(&n, "normals")).transpose()?,
        faces: triangles(indices, "indices")?,
    };
    Ok(write(&mesh, format)?)
}
