//! GLB writer: one mesh, one primitive, one node, one material.

use serde_json::json;

use crate::gltf::{CHUNK_BIN, CHUNK_JSON};
use crate::normals::{crease_normals, unit_normals};
use crate::{Format, FormatError, MeshData, CREASE_ANGLE_DEGREES};

const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The GLB container's length field is a `u32`.
const MAX_GLB_BYTES: u64 = u32::MAX as u64;

/// The material every primitive gets: neutral grey, rough, not metallic,
/// double-sided (generated meshes need not be closed or consistently wound).
fn default_material() -> serde_json::Value {
    json!({
        "name": "nexus-default",
        "pbrMetallicRoughness": {
            "baseColorFactor": [0.8, 0.8, 0.8, 1.0],
            "metallicFactor": 0.0,
            "roughnessFactor": 0.8
        },
        "doubleSided": true
    })
}

/// A valid glTF 2.0 binary: POSITION (with min and max), NORMAL, `u32`
/// indices (TRIANGLES), or a POINTS primitive without faces, and the default
/// material. Normals given with the mesh are written (made unit length);
/// otherwise a mesh with faces gets crease-aware normals, its vertices split
/// where faces meet at more than [`CREASE_ANGLE_DEGREES`] (see
/// `normals.rs`), and a point cloud gets none. Chunks are 4-byte aligned
/// (JSON padded with spaces, BIN with zeros).
pub(crate) fn write(mesh: &MeshData) -> Result<Vec<u8>, FormatError> {
    // Check the size before the normals' work: splitting only adds to it.
    let least = 12 * mesh.positions.len() as u64 + 12 * mesh.faces.len() as u64;
    if least > MAX_GLB_BYTES {
        return Err(FormatError::TooLarge {
            format: Format::Glb,
            what: "bytes",
            count: least,
            limit: MAX_GLB_BYTES,
        });
    }
    let given;
    let split;
    let (positions, normals, faces) = match &mesh.normals {
        Some(normals) => {
            given = unit_normals(&mesh.positions, &mesh.faces, normals);
            (&mesh.positions, Some(&given), &mesh.faces)
        }
        None if mesh.faces.is_empty() => (&mesh.positions, None, &mesh.faces),
        None => {
            split = crease_normals(&mesh.positions, &mesh.faces, CREASE_ANGLE_DEGREES);
            (&split.positions, Some(&split.normals), &split.faces)
        }
    };
    let n = positions.len();
    let mut bin: Vec<u8> = Vec::with_capacity(24 * n + 12 * faces.len());
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut attributes = serde_json::Map::new();

    let mut min = positions[0];
    let mut max = positions[0];
    for p in positions.iter() {
        for a in 0..3 {
            min[a] = min[a].min(p[a]);
            max[a] = max[a].max(p[a]);
        }
    }
    let mut push_view = |bin: &mut Vec<u8>,
                         data: &mut dyn Iterator<Item = [u8; 4]>,
                         target: u32| {
        let offset = bin.len();
        for word in data {
            bin.extend_from_slice(&word);
        }
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bin.len() - offset, "target": target}));
        views.len() - 1
    };
    let v = push_view(
        &mut bin,
        &mut positions.iter().flatten().map(|c| c.to_le_bytes()),
        ARRAY_BUFFER,
    );
    accessors.push(json!({"bufferView": v, "componentType": FLOAT, "count": n, "type": "VEC3", "min": min, "max": max}));
    attributes.insert("POSITION".into(), json!(accessors.len() - 1));
    if let Some(normals) = normals {
        let v = push_view(
            &mut bin,
            &mut normals.iter().flatten().map(|c| c.to_le_bytes()),
            ARRAY_BUFFER,
        );
        accessors
            .push(json!({"bufferView": v, "componentType": FLOAT, "count": n, "type": "VEC3"}));
        attributes.insert("NORMAL".into(), json!(accessors.len() - 1));
    }
    let primitive = if faces.is_empty() {
        json!({"attributes": attributes, "material": 0, "mode": 0})
    } else {
        let v = push_view(
            &mut bin,
            &mut faces.iter().flatten().map(|i| i.to_le_bytes()),
            ELEMENT_ARRAY_BUFFER,
        );
        accessors.push(json!({"bufferView": v, "componentType": UNSIGNED_INT, "count": 3 * faces.len(), "type": "SCALAR"}));
        json!({"attributes": attributes, "indices": accessors.len() - 1, "material": 0, "mode": 4})
    };
    let doc = json!({
        "asset": {"version": "2.0", "generator": "nexus-formats"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [primitive]}],
        "materials": [default_material()],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    let mut text = serde_json::to_vec(&doc).map_err(|e| {
        FormatError::malformed(Format::Glb, None, format!("JSON encoding failed: {e}"))
    })?;
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    // `bin` holds 4-byte words only, so it is already aligned.
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let too_large = || FormatError::TooLarge {
        format: Format::Glb,
        what: "bytes",
        count: total as u64,
        limit: MAX_GLB_BYTES,
    };
    let len32 = |n: usize| u32::try_from(n).map_err(|_| too_large());
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&len32(total)?.to_le_bytes());
    out.extend_from_slice(&len32(text.len())?.to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&len32(bin.len())?.to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::normals::tests::{cube, sphere};

    /// The JSON chunk of a GLB.
    fn json_of(bytes: &[u8]) -> serde_json::Value {
        let len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        serde_json::from_slice(&bytes[20..20 + len]).unwrap()
    }

    fn mesh(positions: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> MeshData {
        MeshData {
            positions,
            normals: None,
            faces,
        }
    }

    /// What the GLB holds, its split vertices as written (not welded).
    fn read_back(bytes: &[u8]) -> MeshData {
        let m = crate::gltf::read_unwelded(bytes, Format::Glb, None).unwrap();
        m.validate().unwrap();
        m
    }

    fn corner_bits(m: &MeshData) -> Vec<[[u32; 3]; 3]> {
        m.faces
            .iter()
            .map(|f| f.map(|i| m.positions[i as usize].map(f32::to_bits)))
            .collect()
    }

    fn assert_unit(normals: &[[f32; 3]]) {
        for n in normals {
            let len = n.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
            assert!((len - 1.0).abs() < 1e-6, "{n:?} has length {len}");
        }
    }

    #[test]
    fn a_cube_is_written_with_24_vertices_and_faceted_normals() {
        let (positions, faces) = cube();
        let m = mesh(positions, faces);
        let back = read_back(&write(&m).unwrap());
        assert_eq!(back.positions.len(), 24);
        assert_eq!(corner_bits(&back), corner_bits(&m));
        let normals = back.normals.unwrap();
        assert_unit(&normals);
        // Each face's three corners carry its own (flat) normal.
        for f in &back.faces {
            assert!(f
                .iter()
                .all(|&i| normals[i as usize] == normals[f[0] as usize]));
        }
        // Read as a mesh, the copies weld back into the cube; their normals
        // disagree, so there are none.
        let welded = crate::read_mesh(&write(&m).unwrap(), Format::Glb).unwrap();
        assert_eq!(welded.positions, m.positions);
        assert_eq!(welded.faces, m.faces);
        assert_eq!(welded.normals, None);
    }

    #[test]
    fn a_smooth_sphere_is_written_without_splits() {
        let (positions, faces) = sphere(12, 24);
        let m = mesh(positions, faces);
        let back = read_back(&write(&m).unwrap());
        assert_eq!(back.positions, m.positions);
        assert_eq!(back.faces, m.faces);
        assert_unit(back.normals.as_deref().unwrap());
        // Nothing to weld: read as a mesh, the normals stay.
        assert_eq!(
            crate::read_mesh(&write(&m).unwrap(), Format::Glb).unwrap(),
            back
        );
    }

    #[test]
    fn every_primitive_has_the_default_material() {
        let (positions, faces) = cube();
        let points = mesh(positions.clone(), Vec::new());
        for m in [mesh(positions, faces), points] {
            let doc = json_of(&write(&m).unwrap());
            let prim = &doc["meshes"][0]["primitives"][0];
            assert_eq!(prim["material"], 0);
            let material = &doc["materials"][0];
            assert_eq!(material["doubleSided"], true);
            let pbr = &material["pbrMetallicRoughness"];
            assert_eq!(pbr["baseColorFactor"], json!([0.8, 0.8, 0.8, 1.0]));
            assert_eq!(pbr["metallicFactor"], 0.0);
            assert_eq!(pbr["roughnessFactor"], 0.8);
        }
    }

    #[test]
    fn buffer_views_are_4_byte_aligned_and_accessors_match() {
        let (positions, faces) = cube();
        let bytes = write(&mesh(positions, faces)).unwrap();
        let doc = json_of(&bytes);
        for view in doc["bufferViews"].as_array().unwrap() {
            assert_eq!(view["byteOffset"].as_u64().unwrap() % 4, 0, "{view}");
            assert_eq!(view["byteLength"].as_u64().unwrap() % 4, 0, "{view}");
        }
        let attributes = &doc["meshes"][0]["primitives"][0]["attributes"];
        let accessor = |name: &str| &doc["accessors"][attributes[name].as_u64().unwrap() as usize];
        assert_eq!(accessor("POSITION")["count"], 24);
        assert_eq!(accessor("NORMAL")["count"], 24);
        assert_eq!(accessor("POSITION")["min"], json!([0.0, 0.0, 0.0]));
        assert_eq!(accessor("POSITION")["max"], json!([1.0, 1.0, 1.0]));
        // POSITION, NORMAL and indices: 24 * 12 + 24 * 12 + 36 * 4 bytes.
        assert_eq!(doc["buffers"][0]["byteLength"], 24 * 12 * 2 + 36 * 4);
    }

    #[test]
    fn given_normals_are_kept_and_made_unit_length() {
        let (positions, faces) = cube();
        let mut normals: Vec<[f32; 3]> = positions
            .iter()
            .map(|p| p.map(|c| 2.0 * c - 1.0)) // length sqrt(3)
            .collect();
        normals[0] = [0.0, 0.0, 0.0];
        let m = MeshData {
            positions,
            normals: Some(normals),
            faces,
        };
        let back = read_back(&write(&m).unwrap());
        assert_eq!(back.positions, m.positions);
        assert_eq!(back.faces, m.faces);
        let normals = back.normals.unwrap();
        assert_unit(&normals);
        let e = 1.0 / 3f32.sqrt();
        for (a, b) in normals[7].iter().zip([e, e, e]) {
            assert!((a - b).abs() < 1e-6, "{:?}", normals[7]);
        }
        // A zero normal becomes the vertex's mean face normal, here -(1, 1, 1).
        for (a, b) in normals[0].iter().zip([-e, -e, -e]) {
            assert!((a - b).abs() < 1e-6, "{:?}", normals[0]);
        }
    }

    #[test]
    fn point_clouds_get_no_normals_unless_given() {
        let (positions, _) = cube();
        let m = mesh(positions, Vec::new());
        let doc = json_of(&write(&m).unwrap());
        let prim = &doc["meshes"][0]["primitives"][0];
        assert_eq!(prim["mode"], 0);
        assert!(prim["attributes"].get("NORMAL").is_none());
        assert_eq!(read_back(&write(&m).unwrap()), m);
    }
}
