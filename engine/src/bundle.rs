//! Model bundles: `manifest.json` plus the ONNX files it lists.
//!
//! A bundle loads from a directory or from an in-memory map of file name to
//! bytes (for wasm, where there is no file system). Loading checks the format
//! version, the dims, and that every listed file is present and hashes to
//! its sha256; only then are models parsed (see [`Bundle::model`]).
//!
//! Untrusted input: the manifest and files may be anything. File names must
//! be plain names (no directories, so a manifest cannot reach outside its
//! bundle); a name that is a link out of the folder, or not a regular file, is
//! refused, and files above [`MAX_FILE_BYTES`] are refused while reading.

use std::collections::BTreeMap;
use std::path::Path;

use nexus_formats::{read_contained, ContainedError};
use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::contract::{Io, ModelKind};
use crate::error::EngineError;
use crate::model::OnnxModel;

/// The manifest `format` this engine reads.
pub const BUNDLE_FORMAT: &str = "nexus-bundle-v1";

/// The manifest's file name inside a bundle.
pub const MANIFEST_FILE: &str = "manifest.json";

/// The largest file a bundle may hold (the shipped one is 12 MB in all, of
/// which a default generation loads 1.7 MB).
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// `manifest.json` (the fields the engine uses; the rest is kept as JSON).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Manifest {
    /// The bundle format; [`Manifest::parse`] accepts only [`BUNDLE_FORMAT`].
    pub format: String,
    /// The bundle's name (`nexus-tiny`), for display.
    pub name: String,
    /// The dimensions the models were exported with.
    pub dims: Dims,
    /// The models by name ([`crate::ModelKind`] names the ones the engine runs).
    pub models: BTreeMap<String, ModelEntry>,
    /// Default sampling settings; absent: the engine's defaults.
    #[serde(default)]
    pub sampler: Option<SamplerEntry>,
    /// Provenance of the training data (hashes, mesh count); not read here.
    #[serde(default)]
    pub dataset: serde_json::Value,
    /// The training runs' settings and times; not read here.
    #[serde(default)]
    pub training: serde_json::Value,
    /// The scores measured at export; not read here.
    #[serde(default)]
    pub metrics: serde_json::Value,
}

/// Model dimensions shared by the topology models.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Dims {
    /// Quantization depth the models were trained at.
    pub depth: u8,
    /// Latent channels per vertex (L).
    pub latent: usize,
    /// Edge embedding width (ce), even: `[s, t]` halves.
    pub edge_width: usize,
    /// Face embedding width (cf), even.
    pub face_width: usize,
    /// Points given to the condition encoder (vertex stage only).
    #[serde(default)]
    pub points: Option<usize>,
    /// Points the vertex denoiser's `near` input measures to, when more
    /// than `points` (absent: the condition encoder's points).
    #[serde(default)]
    pub near_points: Option<usize>,
    /// Condition tokens M, the farthest-point-sampled queries.
    #[serde(default)]
    pub condition_tokens: Option<usize>,
    /// Width C of a condition token.
    #[serde(default)]
    pub condition_width: Option<usize>,
    /// How the embeddings are read: `"spacetime"` (the paper's intervals,
    /// the only reading this engine decodes) or an ablation's
    /// `"euclidean"`, which is refused rather than decoded as spacetime.
    /// Absent: spacetime.
    #[serde(default)]
    pub interval: Option<String>,
    /// Faces read the edge embedding (an ablation this engine cannot run):
    /// refused when true.
    #[serde(default)]
    pub shared: bool,
    /// The topology predictor's edge embedding width (its own, not
    /// `edge_width`, which is the latent decoder's).
    #[serde(default)]
    pub predictor_edge_width: Option<usize>,
    /// The topology predictor's face embedding width.
    #[serde(default)]
    pub predictor_face_width: Option<usize>,
    /// Neighbours K of each vertex in the predictor's features, itself
    /// included.
    #[serde(default)]
    pub predictor_neighbours: Option<usize>,
    /// Surface samples M around each vertex in the predictor's features.
    #[serde(default)]
    pub predictor_surface: Option<usize>,
    /// Anything else (width, layers, heads, ...), informational.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// One model of the bundle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelEntry {
    /// The ONNX file's name inside the bundle, a plain relative path.
    pub file: String,
    /// The file's sha256 in hex, checked when the bundle is loaded.
    pub sha256: String,
    /// The graph's inputs, in order; empty: taken from the graph, unchecked.
    #[serde(default)]
    pub inputs: Vec<TensorSpec>,
    /// The graph's outputs, in order; empty: taken from the graph, unchecked.
    #[serde(default)]
    pub outputs: Vec<TensorSpec>,
}

/// A named tensor; the shape, when given, is checked at run time.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(from = "TensorSpecRepr")]
pub struct TensorSpec {
    /// The graph's name for the tensor.
    pub name: String,
    /// Its shape; `None`: not checked (the manifest gave only the name).
    pub shape: Option<Vec<Dim>>,
}

/// A manifest dimension: a fixed size or a symbol (`"V"`, `"F"`) that must
/// take the same value in every tensor of one call.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum Dim {
    /// A size every call must have.
    Fixed(usize),
    /// A name bound to the size it first meets in a call.
    Symbol(String),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum TensorSpecRepr {
    Name(String),
    Full {
        name: String,
        #[serde(default)]
        shape: Option<Vec<Dim>>,
    },
}

impl From<TensorSpecRepr> for TensorSpec {
    fn from(r: TensorSpecRepr) -> Self {
        match r {
            TensorSpecRepr::Name(name) => TensorSpec { name, shape: None },
            TensorSpecRepr::Full { name, shape } => TensorSpec { name, shape },
        }
    }
}

/// The default sampling settings of the bundle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SamplerEntry {
    /// Flow steps of the topology denoiser.
    pub steps: usize,
    /// The topology denoiser's flow sampler (`euler`, `heun`, `dpm-solver-2`).
    pub sampler: String,
    /// Topology samples pooled into one decoding (1 when absent).
    #[serde(default = "one_sample")]
    pub samples: usize,
    /// The vertex stage's defaults (steps per level), when they differ.
    #[serde(default)]
    pub vertex: Option<StageSampler>,
}

fn one_sample() -> usize {
    1
}

/// Sampling settings of one stage.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StageSampler {
    /// Flow steps per octree level.
    pub steps: usize,
    /// The flow sampler, named as in [`SamplerEntry::sampler`].
    pub sampler: String,
    /// How the vertex stage reads child bits (`"threshold"` when absent).
    #[serde(default)]
    pub selection: Option<String>,
}

/// A checked bundle: its manifest and the bytes of every listed file.
#[derive(Debug, Clone)]
pub struct Bundle {
    manifest: Manifest,
    files: BTreeMap<String, Vec<u8>>,
}

fn check_file_name(name: &str) -> Result<(), EngineError> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\'])
        || name.contains(':');
    if bad {
        return Err(EngineError::InvalidManifest {
            message: format!("file name {name:?} is not a plain file name"),
        });
    }
    Ok(())
}

/// A bundle file, read only from inside the bundle's folder (no link out,
/// no device) and at most [`MAX_FILE_BYTES`] of it, counted while reading.
fn read_limited(dir: &Path, name: &str) -> Result<Vec<u8>, EngineError> {
    read_contained(dir, name, MAX_FILE_BYTES).map_err(|e| match e {
        ContainedError::NotFound { path } => EngineError::MissingFile {
            file: path.display().to_string(),
        },
        ContainedError::TooLarge { path, limit } => EngineError::FileTooLarge {
            file: path.display().to_string(),
            limit,
        },
        ContainedError::Io { path, message } => EngineError::Io {
            path: path.display().to_string(),
            message,
        },
        other => EngineError::InvalidManifest {
            message: other.to_string(),
        },
    })
}

/// Lower-case hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Manifest {
    /// Parses and checks a manifest (format, dims, file names).
    pub fn parse(bytes: &[u8]) -> Result<Manifest, EngineError> {
        // Read the format first so a future version reports as such, not as
        // a missing field.
        let value: serde_json::Value =
            serde_json::from_slice(bytes).map_err(|e| EngineError::InvalidManifest {
                message: e.to_string(),
            })?;
        match value.get("format").and_then(|f| f.as_str()) {
            Some(BUNDLE_FORMAT) => {}
            Some(other) => {
                return Err(EngineError::FormatVersion {
                    found: other.to_string(),
                    expected: BUNDLE_FORMAT.to_string(),
                })
            }
            None => {
                return Err(EngineError::InvalidManifest {
                    message: "no \"format\" string".to_string(),
                })
            }
        }
        check_count_limits(value.get("dims"))?;
        check_sampler_steps(value.get("sampler"))?;
        let manifest: Manifest =
            serde_json::from_value(value).map_err(|e| EngineError::InvalidManifest {
                message: e.to_string(),
            })?;
        manifest.dims.check()?;
        for entry in manifest.models.values() {
            check_file_name(&entry.file)?;
        }
        Ok(manifest)
    }
}

/// The largest width or token count a manifest may declare.
pub const MAX_DIM: usize = 1 << 16;

/// The counts of `dims` and the largest value of each: sizes a model of this
/// engine can have, the point counts as many as a generation takes, the rest
/// far above any trained model.
const COUNT_LIMITS: [(&str, usize); 11] = [
    ("points", crate::points::MAX_POINTS),
    ("near_points", crate::points::MAX_POINTS),
    ("condition_tokens", MAX_DIM),
    ("condition_width", MAX_DIM),
    ("latent", MAX_DIM),
    ("edge_width", MAX_DIM),
    ("face_width", MAX_DIM),
    ("predictor_edge_width", MAX_DIM),
    ("predictor_face_width", MAX_DIM),
    ("predictor_neighbours", crate::predictor::MAX_NEIGHBOURS),
    ("predictor_surface", crate::predictor::MAX_SURFACE),
];

fn count_limit(name: &str) -> usize {
    COUNT_LIMITS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(usize::MAX, |&(_, limit)| limit)
}

/// The upper limits of [`COUNT_LIMITS`], checked on the manifest's JSON
/// numbers before they are read as `usize`: on a 32-bit target (the wasm) a
/// count such as 10^12 does not fit one, and serde's error (`invalid value:
/// integer ..., expected usize`) would not name the field (issue 28). The
/// message is [`Dims::check`]'s; anything that is no non-negative integer is
/// left to serde.
fn check_count_limits(dims: Option<&serde_json::Value>) -> Result<(), EngineError> {
    let Some(dims) = dims.and_then(serde_json::Value::as_object) else {
        return Ok(());
    };
    for (name, limit) in COUNT_LIMITS {
        if let Some(n) = dims.get(name).and_then(serde_json::Value::as_u64) {
            if n > limit as u64 {
                return Err(EngineError::InvalidDims {
                    message: format!("{name} {n} is above {limit}"),
                });
            }
        }
    }
    Ok(())
}

/// The bundle's default step counts (`sampler.steps`, `sampler.vertex.steps`)
/// against [`nexus_core::flow::MAX_STEPS`], on the JSON numbers as in
/// [`check_count_limits`]: a default that no generation could run is a
/// broken bundle, refused when it loads, with the same message on a 32-bit
/// target, where 10^12 fits no `usize`.
fn check_sampler_steps(sampler: Option<&serde_json::Value>) -> Result<(), EngineError> {
    let Some(sampler) = sampler else {
        return Ok(());
    };
    let vertex = sampler.get("vertex");
    for (name, stage) in [
        ("sampler.steps", Some(sampler)),
        ("sampler.vertex.steps", vertex),
    ] {
        let steps = stage
            .and_then(|s| s.get("steps"))
            .and_then(serde_json::Value::as_u64);
        if let Some(n) = steps.filter(|&n| n > nexus_core::flow::MAX_STEPS as u64) {
            return Err(EngineError::InvalidManifest {
                message: format!(
                    "{name} {n} is above the limit of {}",
                    nexus_core::flow::MAX_STEPS
                ),
            });
        }
    }
    Ok(())
}

impl Dims {
    fn check(&self) -> Result<(), EngineError> {
        let bad = |message: String| Err(EngineError::InvalidDims { message });
        if self.depth == 0 || self.depth > nexus_core::mesh::MAX_DEPTH {
            return bad(format!(
                "depth {} is outside 1..={}",
                self.depth,
                nexus_core::mesh::MAX_DEPTH
            ));
        }
        if self.latent == 0 {
            return bad("latent is 0".to_string());
        }
        if let Some(kind) = self.interval.as_deref().filter(|&k| k != "spacetime") {
            return bad(format!(
                "interval {kind:?}: this engine decodes spacetime intervals only"
            ));
        }
        if self.shared {
            return bad(
                "shared is true (faces read the edge embedding): this engine decodes separate edge and face embeddings only"
                    .to_string(),
            );
        }
        for (name, w) in [
            ("edge_width", Some(self.edge_width)),
            ("face_width", Some(self.face_width)),
            ("predictor_edge_width", self.predictor_edge_width),
            ("predictor_face_width", self.predictor_face_width),
        ] {
            if let Some(w) = w.filter(|w| *w == 0 || w % 2 != 0) {
                return bad(format!("{name} {w} is not a positive even number"));
            }
        }
        // the limits are COUNT_LIMITS (checked on the JSON as well, first)
        for (name, n) in [
            ("points", self.points),
            ("near_points", self.near_points),
            ("condition_tokens", self.condition_tokens),
            ("condition_width", self.condition_width),
            ("latent", Some(self.latent)),
            ("edge_width", Some(self.edge_width)),
            ("face_width", Some(self.face_width)),
            ("predictor_edge_width", self.predictor_edge_width),
            ("predictor_face_width", self.predictor_face_width),
            ("predictor_neighbours", self.predictor_neighbours),
            ("predictor_surface", self.predictor_surface),
        ] {
            let limit = count_limit(name);
            match n {
                Some(0) => return bad(format!("{name} is 0")),
                Some(n) if n > limit => return bad(format!("{name} {n} is above {limit}")),
                _ => {}
            }
        }
        if let (Some(tokens), Some(points)) = (self.condition_tokens, self.points) {
            if tokens > points {
                return bad(format!(
                    "condition_tokens {tokens} is more than the {points} points they are chosen from"
                ));
            }
        }
        Ok(())
    }
}

impl Bundle {
    /// Loads `dir/manifest.json` and the files it lists.
    pub fn from_dir(dir: &Path) -> Result<Bundle, EngineError> {
        Bundle::read_dir(dir, None::<fn(&Manifest) -> Vec<ModelKind>>)
    }

    /// Loads `dir/manifest.json` and the files of the models that `models`
    /// names from it (those the manifest lists), as
    /// [`Bundle::from_available_files`]: for a client that runs only some
    /// models, such as [`generation_models`](crate::pipeline::generation_models)
    /// gives, since reading and optimizing a model takes a large share of a
    /// generation.
    pub fn from_dir_models(
        dir: &Path,
        models: impl FnOnce(&Manifest) -> Vec<ModelKind>,
    ) -> Result<Bundle, EngineError> {
        Bundle::read_dir(dir, Some(models))
    }

    fn read_dir(
        dir: &Path,
        only: Option<impl FnOnce(&Manifest) -> Vec<ModelKind>>,
    ) -> Result<Bundle, EngineError> {
        let manifest = Manifest::parse(&read_limited(dir, MANIFEST_FILE)?)?;
        let only = only.map(|f| f(&manifest));
        let wanted = |name: &str| {
            only.as_ref()
                .is_none_or(|m| m.iter().any(|k| k.name() == name))
        };
        let mut files = BTreeMap::new();
        for (name, entry) in &manifest.models {
            if wanted(name) && !files.contains_key(&entry.file) {
                files.insert(entry.file.clone(), read_limited(dir, &entry.file)?);
            }
        }
        Bundle::check(manifest, files, only.is_none())
    }

    /// A bundle from file name -> bytes; `manifest.json` must be among them.
    /// Files the manifest does not list are dropped.
    pub fn from_files(files: BTreeMap<String, Vec<u8>>) -> Result<Bundle, EngineError> {
        Bundle::from_listed(files, true)
    }

    /// As [`Bundle::from_files`], but files the manifest lists may be absent:
    /// for a client that fetched only the models it uses
    /// ([`generation_models`](crate::pipeline::generation_models)). An
    /// absent model is no [`Bundle::has_model`], and loading it is a
    /// [`EngineError::MissingFile`]; every present file is checked.
    pub fn from_available_files(files: BTreeMap<String, Vec<u8>>) -> Result<Bundle, EngineError> {
        Bundle::from_listed(files, false)
    }

    fn from_listed(mut files: BTreeMap<String, Vec<u8>>, all: bool) -> Result<Bundle, EngineError> {
        let manifest_bytes =
            files
                .remove(MANIFEST_FILE)
                .ok_or_else(|| EngineError::MissingFile {
                    file: MANIFEST_FILE.to_string(),
                })?;
        let manifest = Manifest::parse(&manifest_bytes)?;
        let listed: Vec<&String> = manifest.models.values().map(|e| &e.file).collect();
        files.retain(|name, _| listed.contains(&name));
        Bundle::check(manifest, files, all)
    }

    fn check(
        manifest: Manifest,
        files: BTreeMap<String, Vec<u8>>,
        all: bool,
    ) -> Result<Bundle, EngineError> {
        for entry in manifest.models.values() {
            let Some(bytes) = files.get(&entry.file) else {
                if all {
                    return Err(EngineError::MissingFile {
                        file: entry.file.clone(),
                    });
                }
                continue;
            };
            if bytes.len() as u64 > MAX_FILE_BYTES {
                return Err(EngineError::FileTooLarge {
                    file: entry.file.clone(),
                    limit: MAX_FILE_BYTES,
                });
            }
            let actual = sha256_hex(bytes);
            if !actual.eq_ignore_ascii_case(entry.sha256.trim()) {
                return Err(EngineError::HashMismatch {
                    file: entry.file.clone(),
                    expected: entry.sha256.clone(),
                    actual,
                });
            }
        }
        Ok(Bundle { manifest, files })
    }

    /// The parsed and checked manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Whether the manifest lists a model of this name and its file is here.
    pub fn has_model(&self, name: &str) -> bool {
        self.manifest
            .models
            .get(name)
            .is_some_and(|e| self.files.contains_key(&e.file))
    }

    /// The checked bytes of a model's file.
    pub fn model_bytes(&self, name: &str) -> Result<&[u8], EngineError> {
        let entry = self.entry(name)?;
        self.files
            .get(&entry.file)
            .map(Vec::as_slice)
            .ok_or_else(|| EngineError::MissingFile {
                file: entry.file.clone(),
            })
    }

    fn entry(&self, name: &str) -> Result<&ModelEntry, EngineError> {
        self.manifest
            .models
            .get(name)
            .ok_or_else(|| EngineError::MissingModel {
                model: name.to_string(),
            })
    }

    /// Parses and optimizes one model with tract (seconds for a large one).
    pub fn model(&self, name: &str) -> Result<OnnxModel, EngineError> {
        let entry = self.entry(name)?;
        OnnxModel::load(name, self.model_bytes(name)?, &entry.inputs, &entry.outputs)
    }

    /// Loads a model and checks it against a contract: the names must be
    /// the contract's, a manifest shape must fit the contract's (fixed dims
    /// equal, symbols where the contract has symbols), and the contract's
    /// shapes become the ones checked on every run.
    pub(crate) fn checked_model(
        &self,
        name: &str,
        inputs: Vec<Io>,
        outputs: Vec<Io>,
    ) -> Result<OnnxModel, EngineError> {
        let mut model = self.model(name)?;
        let check = |kind, specs: &[TensorSpec], want: &[Io]| {
            let found: Vec<String> = specs.iter().map(|s| s.name.clone()).collect();
            if found
                .iter()
                .map(String::as_str)
                .ne(want.iter().map(|w| w.0))
            {
                return Err(EngineError::WrongNames {
                    model: name.to_string(),
                    kind,
                    expected: want.iter().map(|w| w.0.to_string()).collect(),
                    found,
                });
            }
            for (spec, (tensor, shape)) in specs.iter().zip(want) {
                let Some(given) = &spec.shape else { continue };
                let fits = given.len() == shape.len()
                    && given.iter().zip(shape).all(|(g, c)| match (g, c) {
                        (Dim::Fixed(a), Dim::Fixed(b)) => a == b,
                        (Dim::Symbol(_), Dim::Symbol(_)) => true,
                        _ => false,
                    });
                if !fits {
                    return Err(EngineError::WrongSpec {
                        model: name.to_string(),
                        tensor: tensor.to_string(),
                        message: format!(
                            "manifest shape {given:?} does not fit the contract's {shape:?} at the bundle dims"
                        ),
                    });
                }
            }
            Ok(())
        };
        check("inputs", model.inputs(), &inputs)?;
        check("outputs", model.outputs(), &outputs)?;
        model.set_shapes(
            inputs.into_iter().map(|i| i.1).collect(),
            outputs.into_iter().map(|o| o.1).collect(),
        )?;
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest_json(format: &str, depth: u8, edge_width: usize) -> String {
        format!(
            r#"{{"format": "{format}", "name": "t",
                "dims": {{"depth": {depth}, "latent": 4, "edge_width": {edge_width}, "face_width": 2, "width": 8}},
                "models": {{"m": {{"file": "m.onnx", "sha256": "{}", "inputs": ["a", {{"name": "b", "shape": ["V", 3]}}]}}}}}}"#,
            sha256_hex(b"model")
        )
    }

    fn files(manifest: &str, model: &[u8]) -> BTreeMap<String, Vec<u8>> {
        BTreeMap::from([
            (MANIFEST_FILE.to_string(), manifest.as_bytes().to_vec()),
            ("m.onnx".to_string(), model.to_vec()),
        ])
    }

    #[test]
    fn sha256_of_abc_is_the_fips_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn a_good_bundle_loads_and_keeps_the_specs() {
        let b = Bundle::from_files(files(&manifest_json(BUNDLE_FORMAT, 9, 6), b"model")).unwrap();
        let m = &b.manifest().models["m"];
        assert_eq!(m.inputs[0].name, "a");
        assert_eq!(m.inputs[0].shape, None);
        assert_eq!(
            m.inputs[1].shape,
            Some(vec![Dim::Symbol("V".into()), Dim::Fixed(3)])
        );
        assert_eq!(b.manifest().dims.extra["width"], 8);
        assert_eq!(b.model_bytes("m").unwrap(), b"model");
        assert!(matches!(
            b.model_bytes("x"),
            Err(EngineError::MissingModel { .. })
        ));
    }

    #[test]
    fn a_changed_byte_is_a_hash_mismatch_naming_the_file() {
        let e =
            Bundle::from_files(files(&manifest_json(BUNDLE_FORMAT, 9, 6), b"modem")).unwrap_err();
        assert!(matches!(&e, EngineError::HashMismatch { file, .. } if file == "m.onnx"));
        assert!(e.to_string().contains("m.onnx"));
    }

    #[test]
    fn missing_files_are_named() {
        let mut f = files(&manifest_json(BUNDLE_FORMAT, 9, 6), b"model");
        f.remove("m.onnx");
        assert_eq!(
            Bundle::from_files(f).unwrap_err(),
            EngineError::MissingFile {
                file: "m.onnx".into()
            }
        );
        let mut f = files(&manifest_json(BUNDLE_FORMAT, 9, 6), b"model");
        f.remove(MANIFEST_FILE);
        assert!(matches!(
            Bundle::from_files(f),
            Err(EngineError::MissingFile { file }) if file == MANIFEST_FILE
        ));
    }

    #[test]
    fn available_files_may_leave_models_out_but_not_be_wrong() {
        let manifest = manifest_json(BUNDLE_FORMAT, 9, 6);
        let mut f = files(&manifest, b"model");
        f.remove("m.onnx");
        let b = Bundle::from_available_files(f).unwrap();
        assert!(!b.has_model("m"));
        assert!(
            matches!(b.model_bytes("m"), Err(EngineError::MissingFile { file }) if file == "m.onnx")
        );
        let full = Bundle::from_available_files(files(&manifest, b"model")).unwrap();
        assert!(full.has_model("m"));
        // a present file is still checked
        assert!(matches!(
            Bundle::from_available_files(files(&manifest, b"modem")),
            Err(EngineError::HashMismatch { .. })
        ));
    }

    #[test]
    fn other_versions_and_bad_dims_are_refused() {
        let e = Bundle::from_files(files(&manifest_json("nexus-bundle-v2", 9, 6), b"model"))
            .unwrap_err();
        assert!(
            matches!(e, EngineError::FormatVersion { found, .. } if found == "nexus-bundle-v2")
        );
        for (depth, width) in [(0, 6), (17, 6), (9, 5), (9, 0)] {
            let e =
                Bundle::from_files(files(&manifest_json(BUNDLE_FORMAT, depth, width), b"model"))
                    .unwrap_err();
            assert!(matches!(e, EngineError::InvalidDims { .. }), "{e}");
        }
        // counts far beyond any model (issue 28: 10^12 condition tokens loaded)
        let with = |extra: &str| {
            manifest_json(BUNDLE_FORMAT, 9, 6)
                .replace(r#""width": 8"#, &format!(r#""width": 8, {extra}"#))
        };
        for (extra, needle) in [
            (
                r#""points": 1024, "condition_tokens": 1000000000000"#,
                "condition_tokens 1000000000000 is above",
            ),
            (
                r#""points": 64, "condition_tokens": 128"#,
                "more than the 64 points",
            ),
            (r#""points": 100000000"#, "points 100000000 is above"),
            (r#""near_points": 0"#, "near_points is 0"),
            (
                r#""condition_width": 70000"#,
                "condition_width 70000 is above",
            ),
            // export writes the ablations' readings; they used to load and
            // be decoded as spacetime without a word (issue 29)
            (r#""interval": "euclidean""#, "spacetime intervals only"),
            (r#""shared": true"#, "shared is true"),
        ] {
            let e = Bundle::from_files(files(&with(extra), b"model")).unwrap_err();
            assert!(matches!(e, EngineError::InvalidDims { .. }), "{e}");
            assert!(e.to_string().contains(needle), "{e} lacks {needle}");
        }
        let fine = with(
            r#""points": 1024, "near_points": 8192, "condition_tokens": 128, "interval": "spacetime", "shared": false"#,
        );
        assert!(Bundle::from_files(files(&fine, b"model")).is_ok());
    }

    /// Issue 28: a default step count above the flow's limit is refused on
    /// load, with its field named, 10^12 (no 32-bit usize) included.
    #[test]
    fn default_steps_above_the_flow_limit_are_refused_on_load() {
        let with = |vertex: bool, n: u64| {
            let mut m: serde_json::Value =
                serde_json::from_str(&manifest_json(BUNDLE_FORMAT, 9, 6)).unwrap();
            m["sampler"] = serde_json::json!({"steps": 8, "sampler": "euler"});
            if vertex {
                m["sampler"]["vertex"] = serde_json::json!({"steps": n, "sampler": "euler"});
            } else {
                m["sampler"]["steps"] = n.into();
            }
            Manifest::parse(m.to_string().as_bytes())
        };
        let max = nexus_core::flow::MAX_STEPS as u64;
        for (vertex, name) in [(false, "sampler.steps"), (true, "sampler.vertex.steps")] {
            assert!(with(vertex, max).is_ok(), "{name}");
            for n in [max + 1, 1_000_000_000_000, u64::MAX] {
                assert_eq!(
                    with(vertex, n).unwrap_err().to_string(),
                    format!("invalid manifest.json: {name} {n} is above the limit of {max}")
                );
            }
        }
    }

    /// Issue 28, the wasm: `condition_tokens` 10^12 does not fit a 32-bit
    /// usize, so serde refused it without naming the field. The limits are
    /// checked on the JSON first, with the message of the typed check, for
    /// every count (a count too large for any usize included).
    #[test]
    fn counts_beyond_a_32_bit_usize_name_their_field() {
        let with = |name: &str, n: u64| {
            let mut m: serde_json::Value =
                serde_json::from_str(&manifest_json(BUNDLE_FORMAT, 9, 6)).unwrap();
            m["dims"][name] = n.into();
            m.to_string()
        };
        for (name, limit) in COUNT_LIMITS {
            // above the limit and even (the widths must be)
            let above = limit as u64 + 2;
            let expected = format!("invalid bundle dims: {name} {above} is above {limit}");
            let e = Manifest::parse(with(name, above).as_bytes()).unwrap_err();
            assert_eq!(e.to_string(), expected);
            // the typed check, which the JSON's comes before, says the same
            let typed: Manifest = serde_json::from_str(&with(name, above)).unwrap();
            assert_eq!(typed.dims.check().unwrap_err().to_string(), expected);
            assert!(
                Manifest::parse(with(name, limit as u64).as_bytes()).is_ok(),
                "{name}"
            );
            // what a 32-bit usize cannot hold, and a u64's largest
            for n in [1_000_000_000_000, u64::MAX] {
                let e = Manifest::parse(with(name, n).as_bytes()).unwrap_err();
                assert_eq!(
                    e.to_string(),
                    format!("invalid bundle dims: {name} {n} is above {limit}")
                );
            }
        }
        let dims = serde_json::json!({"condition_tokens": 1_000_000_000_000u64});
        assert_eq!(
            check_count_limits(Some(&dims)).unwrap_err().to_string(),
            "invalid bundle dims: condition_tokens 1000000000000 is above 65536"
        );
        // anything else is serde's to refuse
        for other in [
            serde_json::json!({"points": -1}),
            serde_json::json!({"points": "x"}),
            serde_json::json!(3),
        ] {
            assert!(check_count_limits(Some(&other)).is_ok());
        }
        assert!(check_count_limits(None).is_ok());
    }

    #[test]
    fn garbage_manifests_and_escaping_names_are_refused() {
        for m in [
            "not json",
            "{}",
            r#"{"format": "nexus-bundle-v1"}"#,
            r#"{"format": 3}"#,
        ] {
            assert!(matches!(
                Bundle::from_files(files(m, b"model")),
                Err(EngineError::InvalidManifest { .. })
            ));
        }
        let m = manifest_json(BUNDLE_FORMAT, 9, 6).replace("m.onnx", "../m.onnx");
        assert!(matches!(
            Bundle::from_files(files(&m, b"model")),
            Err(EngineError::InvalidManifest { .. })
        ));
    }

    #[test]
    fn a_missing_directory_is_a_missing_manifest() {
        let e = Bundle::from_dir(Path::new("/nonexistent/nexus-bundle")).unwrap_err();
        assert!(matches!(e, EngineError::MissingFile { file } if file.ends_with(MANIFEST_FILE)));
    }
}
