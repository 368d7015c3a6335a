//! The topology predictor of a bundle: one pass from the vertices and the
//! input points around them to edge and face embeddings
//! (`training/nexus_training/predictor`), which core decodes as it decodes
//! the latent models' embeddings. It is the paper's p(F | V, C): it reads
//! the point cloud, and it needs no flow steps.
//!
//! Its inputs are the geometric features of
//! [`nexus_core::topology::features`] (the mirror of the training code's
//! `features.py`, proved by a golden file), at the bundle's
//! `dims.predictor_neighbours` and `dims.predictor_surface`.

use nexus_core::topology::features::{predictor_features, PAIR_FEATURES};
use tract_onnx::prelude::{Datum, Tensor};

use crate::bundle::Bundle;
use crate::contract::ModelKind;
use crate::error::{tract_message, EngineError};
use crate::model::{values, OnnxModel};
use crate::topology::Embeddings;

/// Most neighbours per vertex a bundle may declare (the features hold
/// `V * K * 9` floats).
pub const MAX_NEIGHBOURS: usize = 64;

/// Most surface samples per vertex a bundle may declare.
pub const MAX_SURFACE: usize = 64;

/// The predictor model with the dims it was trained at.
#[derive(Debug, Clone)]
pub struct TopologyPredictor {
    model: OnnxModel,
    neighbours: usize,
    surface: usize,
    edge_width: usize,
    face_width: usize,
}

/// A tensor of `shape` from row-major `data` (lengths agree by construction).
fn tensor<T: Datum + Copy>(
    what: &'static str,
    shape: &[usize],
    data: &[T],
) -> Result<Tensor, EngineError> {
    Tensor::from_shape(shape, data).map_err(|e| EngineError::Run {
        model: what.to_string(),
        message: tract_message(&e),
    })
}

impl TopologyPredictor {
    /// The bundle's predictor, checked against the contract; `None` when
    /// the bundle has none.
    pub fn from_bundle(bundle: &Bundle) -> Result<Option<TopologyPredictor>, EngineError> {
        let kind = ModelKind::TopologyPredictor;
        if !bundle.has_model(kind.name()) {
            return Ok(None);
        }
        let dims = &bundle.manifest().dims;
        let missing = |entry: &str| EngineError::InvalidDims {
            message: format!("the bundle has a {} but no dims.{entry}", kind.name()),
        };
        let model = kind.load(bundle)?;
        Ok(Some(TopologyPredictor {
            model,
            neighbours: dims
                .predictor_neighbours
                .ok_or_else(|| missing("predictor_neighbours"))?,
            surface: dims
                .predictor_surface
                .ok_or_else(|| missing("predictor_surface"))?,
            edge_width: dims
                .predictor_edge_width
                .ok_or_else(|| missing("predictor_edge_width"))?,
            face_width: dims
                .predictor_face_width
                .ok_or_else(|| missing("predictor_face_width"))?,
        }))
    }

    /// The edge and face embeddings of `positions` (quantized cell centres
    /// in `[-1, 1]`) on the surface of `points` with unit `normals`, in the
    /// same frame.
    pub fn embeddings(
        &self,
        positions: &[[f32; 3]],
        points: &[[f32; 3]],
        normals: &[[f32; 3]],
    ) -> Result<Embeddings, EngineError> {
        let f = predictor_features(positions, points, normals, self.neighbours, self.surface)?;
        let (v, k, m) = (positions.len(), self.neighbours, self.surface);
        let neighbours: Vec<i64> = f.neighbours.iter().map(|&i| i64::from(i)).collect();
        let colour: Vec<i64> = f.colour.iter().map(|&c| i64::from(c)).collect();
        let out = self.model.run(vec![
            ("positions", tensor("positions", &[v, 3], &f.positions)?),
            ("neighbours", tensor("neighbours", &[v, k], &neighbours)?),
            (
                "neighbour_mask",
                tensor("neighbour_mask", &[v, k], &f.neighbour_mask)?,
            ),
            ("scale", tensor("scale", &[v], &f.scale)?),
            ("pair", tensor("pair", &[v, k, PAIR_FEATURES], &f.pair)?),
            ("surface", tensor("surface", &[v, m, 6], &f.surface)?),
            ("colour", tensor("colour", &[v], &colour)?),
        ])?;
        let emb = values(&self.model, "embeddings", &out[0])?;
        let (ce, cf) = (self.edge_width, self.face_width);
        let mut edge = Vec::with_capacity(v * ce);
        let mut face = Vec::with_capacity(v * cf);
        for row in emb.chunks_exact(ce + cf) {
            edge.extend_from_slice(&row[..ce]);
            face.extend_from_slice(&row[ce..]);
        }
        Ok(Embeddings {
            edge,
            edge_width: ce,
            face,
            face_width: cf,
        })
    }
}
