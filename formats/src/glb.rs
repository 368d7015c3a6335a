//! GLB writer: one mesh, one primitive, one node.

use serde_json::json;

use crate::gltf::{CHUNK_BIN, CHUNK_JSON};
use crate::{Format, FormatError, MeshData};

const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// A valid glTF 2.0 binary: POSITION (with min and max), NORMAL when present,
/// `u32` indices (TRIANGLES), or a POINTS primitive without faces. Chunks are
/// 4-byte aligned (JSON padded with spaces, BIN with zeros).
pub(crate) fn write(mesh: &MeshData) -> Result<Vec<u8>, FormatError> {
    let n = mesh.positions.len();
    let mut bin: Vec<u8> = Vec::with_capacity(24 * n + 12 * mesh.faces.len());
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut attributes = serde_json::Map::new();

    let mut min = mesh.positions[0];
    let mut max = mesh.positions[0];
    for p in &mesh.positions {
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
        &mut mesh.positions.iter().flatten().map(|c| c.to_le_bytes()),
        ARRAY_BUFFER,
    );
    accessors.push(json!({"bufferView": v, "componentType": FLOAT, "count": n, "type": "VEC3", "min": min, "max": max}));
    attributes.insert("POSITION".into(), json!(accessors.len() - 1));
    if let Some(normals) = &mesh.normals {
        let v = push_view(
            &mut bin,
            &mut normals.iter().flatten().map(|c| c.to_le_bytes()),
            ARRAY_BUFFER,
        );
        accessors
            .push(json!({"bufferView": v, "componentType": FLOAT, "count": n, "type": "VEC3"}));
        attributes.insert("NORMAL".into(), json!(accessors.len() - 1));
    }
    let primitive = if mesh.faces.is_empty() {
        json!({"attributes": attributes, "mode": 0})
    } else {
        let v = push_view(
            &mut bin,
            &mut mesh.faces.iter().flatten().map(|i| i.to_le_bytes()),
            ELEMENT_ARRAY_BUFFER,
        );
        accessors.push(json!({"bufferView": v, "componentType": UNSIGNED_INT, "count": 3 * mesh.faces.len(), "type": "SCALAR"}));
        json!({"attributes": attributes, "indices": accessors.len() - 1, "mode": 4})
    };
    let doc = json!({
        "asset": {"version": "2.0", "generator": "nexus-formats"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [primitive]}],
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
        limit: u64::from(u32::MAX),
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
