//! Topology decoding from spacetime embeddings.

use nexus_core::topology::{decode_topology as decode, DecodeOptions};
use wasm_bindgen::prelude::*;

use crate::convert::{flat_u32, object};

/// Edges and faces read off per-vertex edge embeddings `[V, edgeWidth]` and
/// face embeddings `[V, faceWidth]` (row-major) by the 1st and 2nd order
/// spacetime intervals: `{ edges: Uint32Array (pairs i < j), faces:
/// Uint32Array (triangles i < j < k, not yet oriented: see orientFaces) }`.
#[wasm_bindgen(js_name = decodeTopology)]
pub fn decode_topology(
    edge: &[f32],
    edge_width: usize,
    face: &[f32],
    face_width: usize,
) -> Result<JsValue, JsError> {
    let t = decode(
        edge,
        edge_width,
        face,
        face_width,
        &DecodeOptions::default(),
    )?;
    Ok(object(&[
        ("edges", flat_u32(&t.edges).into()),
        ("faces", flat_u32(&t.faces).into()),
    ]))
}
