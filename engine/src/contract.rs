//! The bundle's model contract: each kind of model's ONNX inputs and
//! outputs, in order, with shapes in terms of the bundle's dims. It is one
//! machine-read file, `engine/contract.json`, which the export scripts and
//! the test-model script read too, so the Rust and Python sides cannot
//! drift apart; `docs/bundle.md` explains it.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use serde::Deserialize;

use crate::bundle::{Bundle, Dim, Dims};
use crate::model::OnnxModel;
use crate::EngineError;

/// A tensor of a model contract: name and shape.
pub(crate) type Io = (&'static str, Vec<Dim>);

/// The models a bundle may hold, each with its contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ModelKind {
    /// Mesh to per-vertex latents (training and round trips only).
    TopologyEncoder,
    /// Latents to edge and face embeddings.
    TopologyDecoder,
    /// The latent flow's velocity.
    TopologyDenoiser,
    /// Vertices and the surface around them to edge and face embeddings in
    /// one pass (`crate::predictor`).
    TopologyPredictor,
    /// Input points to condition tokens.
    ConditionEncoder,
    /// The octree bits' flow velocity.
    VertexDenoiser,
}

impl ModelKind {
    /// Every kind, in the contract file's order.
    pub const ALL: [ModelKind; 6] = [
        ModelKind::TopologyEncoder,
        ModelKind::TopologyDecoder,
        ModelKind::TopologyDenoiser,
        ModelKind::TopologyPredictor,
        ModelKind::ConditionEncoder,
        ModelKind::VertexDenoiser,
    ];

    /// The manifest's name of the model (its key under `models`).
    pub const fn name(self) -> &'static str {
        match self {
            ModelKind::TopologyEncoder => "topology_encoder",
            ModelKind::TopologyDecoder => "topology_decoder",
            ModelKind::TopologyDenoiser => "topology_denoiser",
            ModelKind::TopologyPredictor => "topology_predictor",
            ModelKind::ConditionEncoder => "condition_encoder",
            ModelKind::VertexDenoiser => "vertex_denoiser",
        }
    }

    /// The kind of a manifest name, if the engine knows it.
    pub fn from_name(name: &str) -> Option<ModelKind> {
        ModelKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The contract's inputs and outputs at a bundle's dims; an error names
    /// a dims entry that the contract needs and the bundle lacks.
    pub(crate) fn contract(self, dims: &Dims) -> Result<(Vec<Io>, Vec<Io>), EngineError> {
        let entry = &contract_file().models[self.name()];
        let resolve = |tensors: &'static [(String, Vec<Axis>)]| {
            tensors
                .iter()
                .map(|(name, shape)| {
                    let shape = shape
                        .iter()
                        .map(|axis| axis.resolve(self, dims))
                        .collect::<Result<_, _>>()?;
                    Ok((name.as_str(), shape))
                })
                .collect::<Result<Vec<Io>, EngineError>>()
        };
        Ok((resolve(&entry.inputs)?, resolve(&entry.outputs)?))
    }

    /// Loads this model of a bundle and checks it against the contract.
    pub(crate) fn load(self, bundle: &Bundle) -> Result<OnnxModel, EngineError> {
        let (inputs, outputs) = self.contract(&bundle.manifest().dims)?;
        bundle.checked_model(self.name(), inputs, outputs)
    }
}

#[derive(Deserialize)]
struct ContractFile {
    models: BTreeMap<String, ModelContract>,
}

#[derive(Deserialize)]
struct ModelContract {
    inputs: Vec<(String, Vec<Axis>)>,
    outputs: Vec<(String, Vec<Axis>)>,
}

/// One axis of a contract shape, as the file writes it.
#[derive(Deserialize)]
#[serde(untagged)]
enum Axis {
    Fixed(usize),
    /// Upper case: a dynamic axis; lower case: a dims entry, or `a+b`.
    Named(String),
}

impl Axis {
    fn resolve(&self, model: ModelKind, dims: &Dims) -> Result<Dim, EngineError> {
        let name = match self {
            Axis::Fixed(n) => return Ok(Dim::Fixed(*n)),
            Axis::Named(name) => name,
        };
        if name.starts_with(|c: char| c.is_ascii_uppercase()) {
            return Ok(Dim::Symbol(name.clone()));
        }
        name.split('+')
            .map(|part| {
                dim_entry(dims, part).ok_or_else(|| EngineError::InvalidDims {
                    message: format!("the bundle has a {} but no dims.{part}", model.name()),
                })
            })
            .sum::<Result<usize, _>>()
            .map(Dim::Fixed)
    }
}

/// The dims entries a contract shape may name.
fn dim_entry(dims: &Dims, name: &str) -> Option<usize> {
    match name {
        "latent" => Some(dims.latent),
        "edge_width" => Some(dims.edge_width),
        "face_width" => Some(dims.face_width),
        "condition_width" => dims.condition_width,
        "predictor_edge_width" => dims.predictor_edge_width,
        "predictor_face_width" => dims.predictor_face_width,
        "predictor_neighbours" => dims.predictor_neighbours,
        "predictor_surface" => dims.predictor_surface,
        _ => None,
    }
}

/// The parsed `engine/contract.json`, built into the engine. It is a file of
/// this repository, not user data: the tests check that it parses and names
/// exactly the kinds of [`ModelKind::ALL`], so the `expect` cannot fire in a
/// tested build.
fn contract_file() -> &'static ContractFile {
    static FILE: OnceLock<ContractFile> = OnceLock::new();
    FILE.get_or_init(|| {
        serde_json::from_str(include_str!("../contract.json"))
            .expect("engine/contract.json parses (tested)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims(condition_width: Option<usize>) -> Dims {
        serde_json::from_value(serde_json::json!({
            "depth": 9, "latent": 8, "edge_width": 6, "face_width": 4, "condition_width": condition_width,
            "predictor_edge_width": 70, "predictor_face_width": 66, "predictor_neighbours": 16,
            "predictor_surface": 12,
        }))
        .unwrap()
    }

    #[test]
    fn the_file_names_exactly_the_known_kinds_and_each_resolves() {
        let names: Vec<&str> = contract_file().models.keys().map(String::as_str).collect();
        let mut known: Vec<&str> = ModelKind::ALL.iter().map(|k| k.name()).collect();
        known.sort();
        assert_eq!(names, known);
        for kind in ModelKind::ALL {
            assert_eq!(ModelKind::from_name(kind.name()), Some(kind));
            let (inputs, outputs) = kind.contract(&dims(Some(5))).unwrap();
            assert!(!inputs.is_empty() && !outputs.is_empty(), "{kind:?}");
        }
        assert_eq!(ModelKind::from_name("topology_autoencoder"), None);
    }

    #[test]
    fn shapes_read_dims_symbols_and_sums() {
        let (inputs, outputs) = ModelKind::TopologyDecoder.contract(&dims(None)).unwrap();
        assert_eq!(
            inputs[0],
            ("latents", vec![Dim::Symbol("V".into()), Dim::Fixed(8)])
        );
        assert_eq!(
            inputs[1],
            ("positions", vec![Dim::Symbol("V".into()), Dim::Fixed(3)])
        );
        assert_eq!(
            outputs,
            vec![(
                "embeddings",
                vec![Dim::Symbol("V".into()), Dim::Fixed(6 + 4)]
            )]
        );
    }

    #[test]
    fn the_predictor_reads_its_own_widths_and_counts() {
        let (inputs, outputs) = ModelKind::TopologyPredictor.contract(&dims(None)).unwrap();
        let v = || Dim::Symbol("V".into());
        assert_eq!(inputs[1], ("neighbours", vec![v(), Dim::Fixed(16)]));
        assert_eq!(
            inputs[5],
            ("surface", vec![v(), Dim::Fixed(12), Dim::Fixed(6)])
        );
        assert_eq!(
            outputs,
            vec![("embeddings", vec![v(), Dim::Fixed(70 + 66)])]
        );
    }

    #[test]
    fn a_missing_dims_entry_is_named() {
        let err = ModelKind::ConditionEncoder
            .contract(&dims(None))
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "invalid bundle dims: the bundle has a condition_encoder but no dims.condition_width"
        );
    }
}
