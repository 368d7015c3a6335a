//! Model bundles from bytes, the topology models and the generation
//! pipeline of `nexus-engine`.

use std::collections::BTreeMap;

use js_sys::{Array, Function, Map, Object, Reflect};
use nexus_engine::topology::parse_sampler;
use nexus_engine::vertex::{parse_selection, VertexSource};
use nexus_engine::{Bundle, EngineError, GenerateOptions, Progress, Stage, TopologySource};
use wasm_bindgen::prelude::*;

use crate::convert::{
    bytes, flat_f32, flat_u32, integer, number, object, points, seed, string, triangles, MAX_SEED,
};
use nexus_core::surface::SurfaceOptions;

/// A checked model bundle: `manifest.json` and the single-file ONNX models
/// it lists, with their sha256 checked.
#[wasm_bindgen]
pub struct ModelBundle {
    bundle: Bundle,
    manifest_json: String,
}

#[wasm_bindgen]
impl ModelBundle {
    /// A bundle from file name to bytes, as a `Map` or a plain object whose
    /// values are `Uint8Array`s or `ArrayBuffer`s. `manifest.json` must be
    /// among them; files the manifest does not list are ignored. With
    /// `partial`, listed files may be absent (a client that fetched only the
    /// models it uses); those models are then no `hasModel`.
    #[wasm_bindgen(js_name = fromFiles)]
    pub fn from_files(files: &JsValue, partial: Option<bool>) -> Result<ModelBundle, JsError> {
        let entries = if let Some(map) = files.dyn_ref::<Map>() {
            let mut out = Vec::new();
            map.for_each(&mut |value, key| out.push((key, value)));
            out
        } else if files.is_object() {
            Object::entries(files.unchecked_ref())
                .iter()
                .map(|pair| {
                    let pair: js_sys::Array = pair.unchecked_into();
                    (pair.get(0), pair.get(1))
                })
                .collect()
        } else {
            return Err(JsError::new(
                "bundle files must be a Map or an object from file name to bytes",
            ));
        };
        let mut map = BTreeMap::new();
        for (key, value) in entries {
            let name = key
                .as_string()
                .ok_or_else(|| JsError::new("bundle file names must be strings"))?;
            let data = bytes(&value, &format!("bundle file {name}"))?;
            map.insert(name, data);
        }
        let manifest_json = map
            .get(nexus_engine::bundle::MANIFEST_FILE)
            .map(|b| String::from_utf8_lossy(b).into_owned())
            .unwrap_or_default();
        let bundle = if partial.unwrap_or(false) {
            Bundle::from_available_files(map)?
        } else {
            Bundle::from_files(map)?
        };
        Ok(ModelBundle {
            bundle,
            manifest_json,
        })
    }

    /// The text of `manifest.json`.
    #[wasm_bindgen(getter, js_name = manifestJson)]
    pub fn manifest_json(&self) -> String {
        self.manifest_json.clone()
    }

    /// The bundle's name.
    #[wasm_bindgen(getter)]
    pub fn name(&self) -> String {
        self.bundle.manifest().name.clone()
    }

    /// Whether the bundle has a model of this name, its file loaded.
    #[wasm_bindgen(js_name = hasModel)]
    pub fn has_model(&self, name: &str) -> bool {
        self.bundle.has_model(name)
    }
}

/// The topology autoencoder and denoiser of a bundle. Positions are the
/// quantized cell centres (normalized, then quantized at the bundle's depth,
/// in Morton order), as the models were trained on.
#[wasm_bindgen]
pub struct TopologyModels {
    models: nexus_engine::TopologyModels,
}

#[wasm_bindgen]
impl TopologyModels {
    /// Loads the decoder and denoiser of a bundle (and the encoder, when it
    /// has one) and checks them against the contract.
    #[wasm_bindgen(js_name = fromBundle)]
    pub fn from_bundle(bundle: &ModelBundle) -> Result<TopologyModels, JsError> {
        Ok(TopologyModels {
            models: nexus_engine::TopologyModels::from_bundle(&bundle.bundle)?,
        })
    }

    /// Latent width `L`.
    #[wasm_bindgen(getter)]
    pub fn latent(&self) -> usize {
        self.models.dims.latent
    }

    /// Edge embedding width `ce`.
    #[wasm_bindgen(getter, js_name = edgeWidth)]
    pub fn edge_width(&self) -> usize {
        self.models.dims.edge_width
    }

    /// Face embedding width `cf`.
    #[wasm_bindgen(getter, js_name = faceWidth)]
    pub fn face_width(&self) -> usize {
        self.models.dims.face_width
    }

    /// Quantization depth of the bundle.
    #[wasm_bindgen(getter)]
    pub fn depth(&self) -> u8 {
        self.models.dims.depth
    }

    /// The posterior means `[V, L]` (row-major) of a mesh's topology. Needs
    /// a bundle with the encoder.
    pub fn encode(&self, positions: &[f32], indices: &[u32]) -> Result<Vec<f32>, JsError> {
        Ok(self.models.encode(
            &points(positions, "positions")?,
            &triangles(indices, "indices")?,
        )?)
    }

    /// Edge `[V, ce]` and face `[V, cf]` embeddings of latents `[V, L]`:
    /// `{ edge: Float32Array, face: Float32Array }`.
    pub fn decode(&self, latents: &[f32], positions: &[f32]) -> Result<JsValue, JsError> {
        let (edge, face) = self
            .models
            .decode(latents, &points(positions, "positions")?)?;
        Ok(object(&[
            ("edge", js_sys::Float32Array::from(edge.as_slice()).into()),
            ("face", js_sys::Float32Array::from(face.as_slice()).into()),
        ]))
    }

    /// Latents `[V, L]` for these vertices, generated by the denoiser from
    /// the noise of `seed` in `steps` steps (the bundle's default when
    /// absent) with the bundle's sampler.
    #[wasm_bindgen(js_name = generateLatents)]
    pub fn generate_latents(
        &self,
        positions: &[f32],
        steps: Option<usize>,
        seed_value: f64,
    ) -> Result<Vec<f32>, JsError> {
        let steps = steps.unwrap_or(self.models.flow.steps);
        Ok(self.models.generate_latents(
            &points(positions, "positions")?,
            steps,
            self.models.flow.sampler,
            seed(seed_value)?,
        )?)
    }
}

/// The whole generation on a bundle with the vertex models: points with
/// normals in, an oriented triangle mesh (in the frame of the points) out.
#[wasm_bindgen]
pub struct Pipeline {
    pipeline: nexus_engine::Pipeline,
}

/// The most flow steps an option may ask for.
const MAX_STEPS: f64 = 10_000.0;

/// Every key of `Pipeline.generate`'s options, as `GenerateOptions` in
/// `web/src/index.d.ts` names them (a node test compares the two).
const GENERATE_OPTIONS: [&str; 14] = [
    "faces",
    "seed",
    "vertices",
    "cover",
    "topology",
    "vertexSteps",
    "topologySteps",
    "topologySamples",
    "sampler",
    "selection",
    "depth",
    "decode",
    "facesPerEdge",
    "minFaceProbability",
];

/// The option names `Pipeline.generate` takes.
#[wasm_bindgen(js_name = generateOptionNames)]
pub fn generate_option_names() -> Vec<String> {
    GENERATE_OPTIONS.iter().map(|s| s.to_string()).collect()
}

fn generate_options(options: &JsValue) -> Result<GenerateOptions, JsError> {
    // a misspelt option is an error, not a default silently taken
    if options.is_object() {
        for key in Object::keys(options.unchecked_ref::<Object>()).iter() {
            let key = key.as_string().unwrap_or_default();
            if !GENERATE_OPTIONS.contains(&key.as_str()) {
                return Err(JsError::new(&format!(
                    "unknown generate option {key:?}; the options are {}",
                    GENERATE_OPTIONS.join(", ")
                )));
            }
        }
    }
    let sampler = string(options, "sampler")?
        .map(|name| parse_sampler(&name))
        .transpose()?;
    let selection = string(options, "selection")?
        .map(|name| parse_selection(&name))
        .transpose()?;
    Ok(GenerateOptions {
        faces: integer(options, "faces", f64::from(u32::MAX))?.map(|x| x as u32),
        seed: integer(options, "seed", MAX_SEED)?.map_or(0, |x| x as u64),
        vertex_steps: integer(options, "vertexSteps", MAX_STEPS)?.map(|x| x as usize),
        topology: string(options, "topology")?
            .map(|name| TopologySource::from_name(&name))
            .transpose()?,
        topology_steps: integer(options, "topologySteps", MAX_STEPS)?.map(|x| x as usize),
        topology_samples: integer(options, "topologySamples", f64::from(u32::MAX))?
            .map(|x| x as usize),
        sampler,
        selection,
        depth: integer(options, "depth", f64::from(u8::MAX))?.map(|x| x as u8),
        faces_per_edge: integer(options, "facesPerEdge", f64::from(u32::MAX))?.map(|x| x as usize),
        min_face_probability: number(options, "minFaceProbability")?,
        vertices: VertexSource::from_name(
            string(options, "vertices")?
                .as_deref()
                .unwrap_or("farthest"),
            number(options, "cover")?.map(|c| c as f32),
        )?,
        surface: match string(options, "decode")?.as_deref() {
            None | Some("surface") => Some(SurfaceOptions::default()),
            Some("threshold") => None,
            Some(other) => {
                return Err(JsError::new(&format!(
                    "decode must be \"surface\" or \"threshold\", not {other:?}"
                )))
            }
        },
    })
}

/// `done` of `total` is the whole generation's share finished, monotone.
fn progress_object(p: &Progress, done: usize, total: usize) -> JsValue {
    object(&[
        ("stage", p.stage.as_str().into()),
        ("level", p.level.map_or(JsValue::NULL, JsValue::from)),
        ("step", JsValue::from_f64(p.step as f64)),
        ("steps", JsValue::from_f64(p.steps as f64)),
        ("done", JsValue::from_f64(done as f64)),
        ("total", JsValue::from_f64(total as f64)),
        ("heartbeat", p.heartbeat.into()),
    ])
}

#[wasm_bindgen]
impl Pipeline {
    /// Loads the condition encoder, the vertex denoiser and the topology
    /// models of `bundle`.
    #[wasm_bindgen(js_name = fromBundle)]
    pub fn from_bundle(bundle: &ModelBundle) -> Result<Pipeline, JsError> {
        Ok(Pipeline {
            pipeline: nexus_engine::Pipeline::from_bundle(&bundle.bundle)?,
        })
    }

    /// Generates a mesh. `options`: `{ faces, seed, vertices ("farthest",
    /// the default: farthest point sampling of the points; or "learned": the
    /// vertex models), cover (with "learned": vertices for the parts they
    /// left bare, this many median spacings apart), topology ("predictor",
    /// the default where the bundle has one: one pass over the vertices and
    /// the points around them; or "latent": the topology denoiser and
    /// decoder), vertexSteps, topologySteps (with "latent"), topologySamples, sampler ("euler", "heun" or "dpm-solver-2"), selection
    /// ("threshold" or "budget"), depth, decode ("surface", the default, or
    /// "threshold", the paper's rule), facesPerEdge (with decode
    /// "threshold"; 2: edge-manifold), minFaceProbability (in (0, 1)) }`,
    /// each optional. `progress({ stage, level, step, steps, done, total })`
    /// is called before every model evaluation (`done / total`: the share of
    /// the whole generation finished, monotone), once more at the end
    /// with `done == total`, and in between as a heartbeat (`heartbeat:
    /// true`, `done` unchanged) about every 20 ms of the topology
    /// predictor's run and of the surface decoding,
    /// so that a cancel takes effect soon; returning `false` cancels (the error
    /// is then named `AbortError`), and an exception it throws ends the
    /// generation with that exception.
    ///
    /// Returns `{ positions, indices, verticesPerLevel, stageSeconds: {
    /// condition, vertices, topology, decode, orient, and simplify for a
    /// budget under 300 faces }, levelSeconds }`.
    pub fn generate(
        &self,
        points_flat: &[f32],
        normals_flat: &[f32],
        options: JsValue,
        progress: Option<Function>,
    ) -> Result<JsValue, JsValue> {
        let cloud = points(points_flat, "points")?;
        let normals = points(normals_flat, "normals")?;
        let options = generate_options(&options)?;
        let total = self
            .pipeline
            .progress_total(&options)
            .map_err(JsError::from)?;
        let mut thrown: Option<JsValue> = None;
        let mut done = 0;
        let mut last_stage = Stage::Condition;
        let mut callback = |p: &Progress| -> bool {
            last_stage = p.stage;
            let Some(f) = &progress else { return true };
            let report = progress_object(p, done, total);
            if !p.heartbeat {
                done = (done + 1).min(total);
            }
            match f.call1(&JsValue::NULL, &report) {
                Ok(answer) => answer != JsValue::FALSE,
                Err(e) => {
                    thrown = Some(e);
                    false
                }
            }
        };
        let generated = match self
            .pipeline
            .generate(&cloud, &normals, &options, &mut callback)
        {
            Ok(g) => g,
            Err(EngineError::Cancelled) => {
                if let Some(e) = thrown {
                    return Err(e);
                }
                let e = js_sys::Error::new("generation cancelled");
                e.set_name("AbortError");
                return Err(e.into());
            }
            Err(e) => return Err(JsError::from(e).into()),
        };
        if let Some(f) = &progress {
            // the last report: all of the work done
            let last = Progress {
                stage: last_stage,
                level: None,
                step: 1,
                steps: 1,
                heartbeat: false,
            };
            f.call1(&JsValue::NULL, &progress_object(&last, total, total))?;
        }
        let stage_seconds = Object::new();
        for (stage, seconds) in &generated.stage_seconds {
            // Setting a property on a fresh plain object cannot fail.
            let _ = Reflect::set(&stage_seconds, &stage.as_str().into(), &(*seconds).into());
        }
        let numbers = |xs: &mut dyn Iterator<Item = f64>| -> JsValue {
            xs.map(JsValue::from_f64).collect::<Array>().into()
        };
        Ok(object(&[
            ("positions", flat_f32(&generated.mesh.positions).into()),
            ("indices", flat_u32(&generated.mesh.faces).into()),
            (
                "verticesPerLevel",
                numbers(&mut generated.vertices_per_level.iter().map(|&n| n as f64)),
            ),
            ("stageSeconds", stage_seconds.into()),
            (
                "levelSeconds",
                numbers(&mut generated.level_seconds.iter().copied()),
            ),
        ]))
    }
}
