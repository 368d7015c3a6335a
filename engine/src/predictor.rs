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
use crate::topology::{split_embeddings, Embeddings};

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
        let need = |value: Option<usize>, entry: &str| {
            value.ok_or_else(|| EngineError::InvalidDims {
                message: format!("the bundle has a {} but no dims.{entry}", kind.name()),
            })
        };
        Ok(Some(TopologyPredictor {
            neighbours: need(dims.predictor_neighbours, "predictor_neighbours")?,
            surface: need(dims.predictor_surface, "predictor_surface")?,
            edge_width: need(dims.predictor_edge_width, "predictor_edge_width")?,
            face_width: need(dims.predictor_face_width, "predictor_face_width")?,
            model: kind.load(bundle)?,
        }))
    }

    /// The edge and face embeddings of `positions` (quantized cell centres
    /// in `[-1, 1]`) on the surface of `points` with unit `normals`, in the
    /// same frame. `keep_going` is asked before each node of the model
    /// ([`OnnxModel::run_until`]).
    pub fn embeddings(
        &self,
        positions: &[[f32; 3]],
        points: &[[f32; 3]],
        normals: &[[f32; 3]],
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<Embeddings, EngineError> {
        let f = predictor_features(positions, points, normals, self.neighbours, self.surface)?;
        let (v, k, m) = (positions.len(), self.neighbours, self.surface);
        let neighbours: Vec<i64> = f.neighbours.iter().map(|&i| i64::from(i)).collect();
        let colour: Vec<i64> = f.colour.iter().map(|&c| i64::from(c)).collect();
        let out = self.model.run_until(
            vec![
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
            ],
            keep_going,
        )?;
        // the output's shape [V, ce + cf] was checked by the run
        let emb = values(&self.model, "embeddings", &out[0])?;
        let (ce, cf) = (self.edge_width, self.face_width);
        let (edge, face) = split_embeddings(&emb, ce, cf);
        Ok(Embeddings {
            edge,
            edge_width: ce,
            face,
            face_width: cf,
        })
    }
}
