//! Normalization, sampling, orientation and metrics of `nexus-core`.

use nexus_core::mesh::{mesh_info as info, Normalization};
use nexus_core::metrics::{chamfer_distance as chamfer, evaluate_meshes as evaluate, EvalOptions};
use nexus_core::sample::{farthest_point_sampling as fps, sample_surface as sample};
use nexus_core::{Mesh, Rng};
use wasm_bindgen::prelude::*;

use crate::convert::{flat_f32, integer, object, points, triangles};

/// The most points one call may sample (2^24, 192 MiB of positions and
/// normals).
pub const MAX_SAMPLES: usize = 1 << 24;

fn mesh(positions: &[f32], indices: &[u32], what: &str) -> Result<Mesh, JsError> {
    Ok(Mesh::new(
        points(positions, &format!("{what} positions"))?,
        triangles(indices, &format!("{what} indices"))?,
    )?)
}

fn check_samples(count: usize) -> Result<(), JsError> {
    if count == 0 || count > MAX_SAMPLES {
        return Err(JsError::new(&format!(
            "sample count {count} is out of range (1 to {MAX_SAMPLES})"
        )));
    }
    Ok(())
}

/// Centres `positions` on their bounding-box centre and scales them so the
/// longest side spans `[-1, 1]` (DESIGN.md section 3). Returns `{ positions,
/// centre: [x, y, z], scale }` with `normalized = (p - centre) * scale`.
#[wasm_bindgen]
pub fn normalize(positions: &[f32]) -> Result<JsValue, JsError> {
    let mut pts = points(positions, "positions")?;
    let n = Normalization::of(&pts)?;
    for p in &mut pts {
        *p = n.apply(*p);
    }
    Ok(object(&[
        ("positions", flat_f32(&pts).into()),
        ("centre", flat_f32(&[n.centre]).into()),
        ("scale", n.scale.into()),
    ]))
}

/// `count` points drawn uniformly by area on the surface, with the unit
/// normal of their face: `{ points: Float32Array, normals: Float32Array }`.
/// The same seed gives the same points.
#[wasm_bindgen(js_name = sampleSurface)]
pub fn sample_surface(
    positions: &[f32],
    indices: &[u32],
    count: usize,
    seed: f64,
) -> Result<JsValue, JsError> {
    check_samples(count)?;
    let seed = crate::convert::seed(seed)?;
    let s = sample(
        &mesh(positions, indices, "mesh")?,
        count,
        &mut Rng::new(seed),
    )?;
    Ok(object(&[
        ("points", flat_f32(&s.points).into()),
        ("normals", flat_f32(&s.normals).into()),
    ]))
}

/// Indices of `count` points chosen by farthest point sampling from point
/// `start` (at most all of them).
#[wasm_bindgen(js_name = farthestPointSampling)]
pub fn farthest_point_sampling(
    positions: &[f32],
    count: usize,
    start: usize,
) -> Result<Vec<u32>, JsError> {
    Ok(fps(&points(positions, "positions")?, count, start)?)
}

/// The triangles with consistent winding, closed components facing outward.
#[wasm_bindgen(js_name = orientFaces)]
pub fn orient_faces(positions: &[f32], indices: &[u32]) -> Result<Vec<u32>, JsError> {
    let pts = points(positions, "positions")?;
    let mut faces = triangles(indices, "indices")?;
    nexus_core::orient::orient_faces(&pts, &mut faces)?;
    Ok(faces.as_flattened().to_vec())
}

/// Counts and flags of a mesh, as `nexus info` prints them: `{ vertices,
/// faces, edges, components, isolatedVertices, boundaryEdges,
/// nonManifoldEdges, manifold, watertight, consistentlyOriented }`.
#[wasm_bindgen(js_name = meshInfo)]
pub fn mesh_info(positions: &[f32], indices: &[u32]) -> Result<JsValue, JsError> {
    let i = info(&mesh(positions, indices, "mesh")?);
    let n = |x: usize| JsValue::from_f64(x as f64);
    Ok(object(&[
        ("vertices", n(i.vertices)),
        ("faces", n(i.faces)),
        ("edges", n(i.edges)),
        ("components", n(i.components)),
        ("isolatedVertices", n(i.isolated_vertices)),
        ("boundaryEdges", n(i.boundary_edges)),
        ("nonManifoldEdges", n(i.non_manifold_edges)),
        ("manifold", i.manifold.into()),
        ("watertight", i.watertight.into()),
        ("consistentlyOriented", i.consistently_oriented.into()),
    ]))
}

/// Chamfer and Hausdorff distance of two point sets (Euclidean, not
/// squared): `{ chamfer, hausdorff }`.
#[wasm_bindgen(js_name = chamferDistance)]
pub fn chamfer_distance(a: &[f32], b: &[f32]) -> Result<JsValue, JsError> {
    let s = chamfer(&points(a, "a")?, &points(b, "b")?)?;
    Ok(object(&[
        ("chamfer", s.chamfer.into()),
        ("hausdorff", s.hausdorff.into()),
    ]))
}

/// The paper's metrics of a predicted mesh against the truth, each
/// normalized on its own: `{ cd, hd, ecd, nc }`. `options`: `{ samples
/// (default 50000), seed (default 0) }`.
#[wasm_bindgen(js_name = evaluateMeshes)]
pub fn evaluate_meshes(
    pred_positions: &[f32],
    pred_indices: &[u32],
    truth_positions: &[f32],
    truth_indices: &[u32],
    options: JsValue,
) -> Result<JsValue, JsError> {
    let defaults = EvalOptions::default();
    let samples =
        integer(&options, "samples", MAX_SAMPLES as f64)?.map_or(defaults.samples, |x| x as usize);
    check_samples(samples)?;
    let seed =
        integer(&options, "seed", crate::convert::MAX_SEED)?.map_or(defaults.seed, |x| x as u64);
    let r = evaluate(
        &mesh(pred_positions, pred_indices, "predicted")?,
        &mesh(truth_positions, truth_indices, "truth")?,
        &EvalOptions { samples, seed },
    )?;
    Ok(object(&[
        ("cd", r.cd.into()),
        ("hd", r.hd.into()),
        ("ecd", r.ecd.into()),
        ("nc", r.nc.map_or(JsValue::NULL, JsValue::from)),
    ]))
}
