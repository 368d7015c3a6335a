//! The octree codec: vertex positions to occupancy bytes per level (and the
//! binary container) and back.

use js_sys::Uint8Array;
use nexus_core::mesh::{check_depth, check_finite, dequantize_point, quantize_point};
use nexus_core::octree::{encode_octree as encode, Octree};
use wasm_bindgen::prelude::*;

use crate::convert::{array, flat_f32, object, points};

/// Quantizes normalized positions (in `[-1, 1]`; outside values clamp to the
/// border cells) at `depth` and encodes their octree as the binary
/// container (`NXOT`). Duplicate cells merge.
#[wasm_bindgen(js_name = encodeOctree)]
pub fn encode_octree(positions: &[f32], depth: u32) -> Result<Vec<u8>, JsError> {
    // A u32 parameter, so that 257 is an error rather than depth 1.
    let depth = u8::try_from(depth).unwrap_or(u8::MAX);
    check_depth(depth)?;
    let pts = points(positions, "positions")?;
    check_finite(&pts)?;
    let cells: Vec<[u32; 3]> = pts.iter().map(|&p| quantize_point(p, depth)).collect();
    Ok(encode(&cells, depth)?.to_bytes())
}

/// Decodes an octree container (untrusted bytes are checked): `{ depth,
/// positions: Float32Array (cell centres, Morton order), levels:
/// Uint8Array[] (occupancy bytes of levels 0 .. depth-1) }`.
#[wasm_bindgen(js_name = decodeOctree)]
pub fn decode_octree(bytes: &[u8]) -> Result<JsValue, JsError> {
    let octree = Octree::from_bytes(bytes)?;
    let cells = octree.decode()?;
    let centres: Vec<[f32; 3]> = cells
        .iter()
        .map(|&q| dequantize_point(q, octree.depth))
        .collect();
    let levels = array(
        octree
            .levels
            .iter()
            .map(|l| Uint8Array::from(l.as_slice()).into()),
    );
    Ok(object(&[
        ("depth", octree.depth.into()),
        ("positions", flat_f32(&centres).into()),
        ("levels", levels.into()),
    ]))
}
