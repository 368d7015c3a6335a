//! The topology models of a bundle: the autoencoder (encoder optional,
//! decoder) and the flow-matching denoiser, with the I/O of the bundle
//! contract (`engine/contract.json`).
//!
//! Positions are the quantized cell centres in `[-1, 1]` (the models build
//! their RoPE from them). The encoder's graph inputs are dense matrices:
//! `vertex_from_face` `[V, F]` (1/deg(v) for each face incident to v) and
//! `face_from_vertex` `[F, V]` (1/3 for each vertex of the face), which makes
//! SAGE mean aggregation a matmul that tract runs.
//!
//! Untrusted input: positions must be finite and face indices in range
//! (checked); the dense matrices are capped at [`MAX_INCIDENCE_ENTRIES`]
//! entries and the vertex count at [`MAX_VERTICES`] (attention is quadratic
//! in V), so a large mesh is an `Err`, not an allocation failure.

use nexus_core::flow::{sample_flow, FlowOptions, FlowSampleError, Sampler, VelocityField};
use nexus_core::mesh::{check_faces, check_finite};
use nexus_core::symmetry::{yaw_symmetry, YAW_SYMMETRIES};
use nexus_core::topology::ensemble_embeddings;
use nexus_core::Rng;

use crate::bundle::{Bundle, Dims};
use crate::contract::ModelKind;
use crate::error::EngineError;
use crate::model::{matrix, values, OnnxModel, Tensor};
use crate::progress::{ProgressFn, Stage, Watched};

/// Most entries of each dense incidence matrix (V * F): 2^24 f32 is 64 MiB.
pub const MAX_INCIDENCE_ENTRIES: usize = 1 << 24;

/// Most vertices the models are run on (attention memory grows as V^2).
pub const MAX_VERTICES: usize = 16_384;

/// Most topology samples pooled into one decoding (each costs a full
/// denoising and a decoder run).
pub const MAX_TOPOLOGY_SAMPLES: usize = 64;

/// The topology models of one bundle.
#[derive(Debug, Clone)]
pub struct TopologyModels {
    /// Absent in a generation-only bundle.
    pub encoder: Option<OnnxModel>,
    /// Maps latents `[V, L]` and positions to edge and face embeddings.
    pub decoder: OnnxModel,
    /// Predicts the flow velocity of latents at fixed vertices.
    pub denoiser: OnnxModel,
    /// The bundle's dims, which size every tensor the models take.
    pub dims: Dims,
    /// The bundle's sampling defaults (Euler, 20 steps without a `sampler`).
    pub flow: FlowOptions,
    /// Generated samples pooled into one decoding by default (the bundle's
    /// `sampler.samples`, 1 without it): see [`TopologyModels::decode_samples`].
    pub samples: usize,
}

/// Edge and face embeddings (vertex-major) and their widths.
#[derive(Debug, Clone, PartialEq)]
pub struct Embeddings {
    /// `[V, edge_width]`, row-major.
    pub edge: Vec<f32>,
    /// Even (`[s, t]` halves); K times the model's for K pooled samples.
    pub edge_width: usize,
    /// `[V, face_width]`, row-major.
    pub face: Vec<f32>,
    /// Even (`[s, t]` halves); K times the model's for K pooled samples.
    pub face_width: usize,
}

/// Parses a manifest sampler name.
pub fn parse_sampler(name: &str) -> Result<Sampler, EngineError> {
    match name.to_ascii_lowercase().replace('_', "-").as_str() {
        "euler" => Ok(Sampler::Euler),
        "heun" => Ok(Sampler::Heun),
        "dpm-solver-2" | "dpmsolver2" | "dpm-solver2" | "dpm2" => Ok(Sampler::DpmSolver2),
        _ => Err(EngineError::UnknownSampler {
            name: name.to_string(),
        }),
    }
}

fn check_positions(positions: &[[f32; 3]]) -> Result<(), EngineError> {
    check_finite(positions)?;
    if positions.len() > MAX_VERTICES {
        return Err(EngineError::TooLarge {
            what: "the vertex count",
            size: positions.len(),
            limit: MAX_VERTICES,
        });
    }
    Ok(())
}

fn positions_tensor(positions: &[[f32; 3]]) -> Result<Tensor, EngineError> {
    let flat: Vec<f32> = positions.iter().flatten().copied().collect();
    matrix("positions", positions.len(), 3, &flat)
}

/// The encoder's graph inputs besides the positions, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidenceInputs {
    /// `[F, 3]`.
    pub face_centroids: Vec<f32>,
    /// `[V, F]`: 1/deg(v) for each face incident to v.
    pub vertex_from_face: Vec<f32>,
    /// `[F, V]`: 1/3 for each vertex of the face.
    pub face_from_vertex: Vec<f32>,
}

/// The encoder's graph inputs of a mesh. A vertex repeated in a face counts
/// once.
pub fn incidence_inputs(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
) -> Result<IncidenceInputs, EngineError> {
    let (v, f) = (positions.len(), faces.len());
    check_faces(faces, v)?;
    let entries = v.saturating_mul(f);
    if entries > MAX_INCIDENCE_ENTRIES {
        return Err(EngineError::TooLarge {
            what: "V * F (dense incidence entries)",
            size: entries,
            limit: MAX_INCIDENCE_ENTRIES,
        });
    }
    let mut centroids = Vec::with_capacity(3 * f);
    let mut vertex_from_face = vec![0.0f32; entries];
    let mut face_from_vertex = vec![0.0f32; entries];
    let mut degree = vec![0u32; v];
    for (j, face) in faces.iter().enumerate() {
        let [a, b, c] = face.map(|i| positions[i as usize]);
        centroids.extend([
            (a[0] + b[0] + c[0]) / 3.0,
            (a[1] + b[1] + c[1]) / 3.0,
            (a[2] + b[2] + c[2]) / 3.0,
        ]);
        for &i in face {
            let i = i as usize;
            if face_from_vertex[j * v + i] == 0.0 {
                face_from_vertex[j * v + i] = 1.0 / 3.0;
                vertex_from_face[i * f + j] = 1.0;
                degree[i] += 1;
            }
        }
    }
    for (row, &d) in vertex_from_face.chunks_mut(f.max(1)).zip(&degree) {
        if d > 0 {
            let w = 1.0 / d as f32;
            row.iter_mut().filter(|x| **x != 0.0).for_each(|x| *x = w);
        }
    }
    Ok(IncidenceInputs {
        face_centroids: centroids,
        vertex_from_face,
        face_from_vertex,
    })
}

impl TopologyModels {
    /// Loads the decoder and denoiser (and the encoder, when the bundle has
    /// one) and checks their names and shapes against the contract.
    pub fn from_bundle(bundle: &Bundle) -> Result<TopologyModels, EngineError> {
        let dims = bundle.manifest().dims.clone();
        let encoder = if bundle.has_model(ModelKind::TopologyEncoder.name()) {
            Some(ModelKind::TopologyEncoder.load(bundle)?)
        } else {
            None
        };
        let decoder = ModelKind::TopologyDecoder.load(bundle)?;
        let denoiser = ModelKind::TopologyDenoiser.load(bundle)?;
        let (flow, samples) = match &bundle.manifest().sampler {
            Some(s) => (
                FlowOptions {
                    steps: s.steps,
                    sampler: parse_sampler(&s.sampler)?,
                },
                s.samples,
            ),
            None => (FlowOptions::default(), 1),
        };
        if samples == 0 || samples > MAX_TOPOLOGY_SAMPLES {
            return Err(EngineError::InvalidManifest {
                message: format!(
                    "sampler.samples is {samples}, outside 1..={MAX_TOPOLOGY_SAMPLES}"
                ),
            });
        }
        Ok(TopologyModels {
            encoder,
            decoder,
            denoiser,
            dims,
            flow,
            samples,
        })
    }

    /// The posterior means `[V, L]` of a mesh's topology (row-major).
    pub fn encode(
        &self,
        positions: &[[f32; 3]],
        faces: &[[u32; 3]],
    ) -> Result<Vec<f32>, EngineError> {
        let encoder = self
            .encoder
            .as_ref()
            .ok_or_else(|| EngineError::MissingModel {
                model: ModelKind::TopologyEncoder.name().to_string(),
            })?;
        check_positions(positions)?;
        if faces.is_empty() {
            return Err(EngineError::NoFaces);
        }
        let (v, f) = (positions.len(), faces.len());
        let g = incidence_inputs(positions, faces)?;
        let out = encoder.run(vec![
            ("positions", positions_tensor(positions)?),
            (
                "face_centroids",
                matrix("face_centroids", f, 3, &g.face_centroids)?,
            ),
            (
                "vertex_from_face",
                matrix("vertex_from_face", v, f, &g.vertex_from_face)?,
            ),
            (
                "face_from_vertex",
                matrix("face_from_vertex", f, v, &g.face_from_vertex)?,
            ),
        ])?;
        let mean = values(encoder, "mean", &out[0])?;
        self.check_len("mean", v * self.dims.latent, mean.len())?;
        Ok(mean)
    }

    /// Edge `[V, ce]` and face `[V, cf]` embeddings (row-major) of latents
    /// `[V, L]`.
    pub fn decode(
        &self,
        latents: &[f32],
        positions: &[[f32; 3]],
    ) -> Result<(Vec<f32>, Vec<f32>), EngineError> {
        check_positions(positions)?;
        let v = positions.len();
        let (l, ce, cf) = (self.dims.latent, self.dims.edge_width, self.dims.face_width);
        let out = self.decoder.run(vec![
            ("latents", matrix("latents", v, l, latents)?),
            ("positions", positions_tensor(positions)?),
        ])?;
        let emb = values(&self.decoder, "embeddings", &out[0])?;
        self.check_len("embeddings", v * (ce + cf), emb.len())?;
        Ok(split_embeddings(&emb, ce, cf))
    }

    /// The denoiser as a velocity field over `[V, L]` latents at these
    /// vertices.
    pub fn velocity_field(&self, positions: &[[f32; 3]]) -> Result<DenoiserField<'_>, EngineError> {
        check_positions(positions)?;
        Ok(DenoiserField {
            model: &self.denoiser,
            positions: positions_tensor(positions)?,
            vertices: positions.len(),
            latent: self.dims.latent,
        })
    }

    /// Latents `[V, L]` for these vertices: noise from `Rng::new(seed)`
    /// integrated from t = 1 to 0 through the denoiser.
    pub fn generate_latents(
        &self,
        positions: &[[f32; 3]],
        steps: usize,
        sampler: Sampler,
        seed: u64,
    ) -> Result<Vec<f32>, EngineError> {
        let mut latents = self.sample_latents(
            positions,
            FlowOptions { steps, sampler },
            seed,
            1,
            &mut |_| true,
        )?;
        Ok(latents.remove(0))
    }

    /// `samples` latents `[V, L]` for these vertices, their noise drawn one
    /// after the other from `Rng::new(seed)` (so the first is
    /// [`generate_latents`](Self::generate_latents)'s); `progress` sees every
    /// denoiser evaluation (stage [`Stage::Topology`]) and may cancel.
    pub fn sample_latents(
        &self,
        positions: &[[f32; 3]],
        flow: FlowOptions,
        seed: u64,
        samples: usize,
        progress: &mut ProgressFn<'_>,
    ) -> Result<Vec<Vec<f32>>, EngineError> {
        check_topology_samples(samples)?;
        let mut watched = Watched {
            field: self.velocity_field(positions)?,
            stage: Stage::Topology,
            level: None,
            step: 0,
            steps: samples * flow.sampler.evaluations(flow.steps),
            callback: progress,
        };
        let mut rng = Rng::new(seed);
        let mut out = Vec::with_capacity(samples);
        for _ in 0..samples {
            let mut x = vec![0.0f32; positions.len() * self.dims.latent];
            rng.fill_normal(&mut x);
            sample_flow(&mut watched, &mut x, &flow).map_err(|e| match e {
                FlowSampleError::Flow(e) => EngineError::Flow(e),
                FlowSampleError::Field(e) => e,
            })?;
            out.push(x);
        }
        Ok(out)
    }

    /// The embeddings of several latents `[V, L]` of these vertices, pooled
    /// by [`pool_embeddings`]: the edge intervals are the mean of the
    /// samples' (one latent: its embeddings as they are).
    pub fn decode_samples(
        &self,
        latents: &[Vec<f32>],
        positions: &[[f32; 3]],
    ) -> Result<Embeddings, EngineError> {
        let decoded = latents
            .iter()
            .map(|x| self.decode(x, positions))
            .collect::<Result<Vec<_>, _>>()?;
        pool_embeddings(&decoded, self.dims.edge_width, self.dims.face_width)
    }

    /// The round trip's embeddings of a mesh: encoded and decoded at each of
    /// the first `symmetries` yaw symmetries of its positions (1: as it is;
    /// [`nexus_core::symmetry`]), pooled by [`pool_embeddings`]. The copies
    /// are as exact as the mesh and the autoencoder errs on each
    /// differently, so the mean edge interval of 8 misses far fewer faces
    /// (ours, not the paper's).
    pub fn roundtrip_embeddings(
        &self,
        positions: &[[f32; 3]],
        faces: &[[u32; 3]],
        symmetries: usize,
    ) -> Result<Embeddings, EngineError> {
        check_symmetries(symmetries)?;
        let decoded = (0..symmetries)
            .map(|k| {
                let image: Vec<[f32; 3]> = positions.iter().map(|&p| yaw_symmetry(k, p)).collect();
                let latents = self.encode(&image, faces)?;
                self.decode(&latents, &image)
            })
            .collect::<Result<Vec<_>, _>>()?;
        pool_embeddings(&decoded, self.dims.edge_width, self.dims.face_width)
    }

    fn check_len(
        &self,
        what: &'static str,
        expected: usize,
        found: usize,
    ) -> Result<(), EngineError> {
        if expected != found {
            return Err(EngineError::Length {
                what,
                expected,
                found,
            });
        }
        Ok(())
    }
}

/// Rows `[edge | face]` of widths `ce` and `cf` (a model's `embeddings`
/// output) as the edge `[V, ce]` and face `[V, cf]` parts.
pub(crate) fn split_embeddings(rows: &[f32], ce: usize, cf: usize) -> (Vec<f32>, Vec<f32>) {
    let v = rows.len() / (ce + cf).max(1);
    let mut edge = Vec::with_capacity(v * ce);
    let mut face = Vec::with_capacity(v * cf);
    for row in rows.chunks_exact(ce + cf) {
        edge.extend_from_slice(&row[..ce]);
        face.extend_from_slice(&row[ce..]);
    }
    (edge, face)
}

/// [`EngineError::TopologySamples`] unless `samples` is in
/// `1..=MAX_TOPOLOGY_SAMPLES`.
pub fn check_topology_samples(samples: usize) -> Result<(), EngineError> {
    if samples == 0 || samples > MAX_TOPOLOGY_SAMPLES {
        return Err(EngineError::TopologySamples {
            samples,
            max: MAX_TOPOLOGY_SAMPLES,
        });
    }
    Ok(())
}

/// [`EngineError::Symmetries`] unless `symmetries` is in
/// `1..=YAW_SYMMETRIES`.
pub fn check_symmetries(symmetries: usize) -> Result<(), EngineError> {
    if symmetries == 0 || symmetries > YAW_SYMMETRIES {
        return Err(EngineError::Symmetries {
            symmetries,
            max: YAW_SYMMETRIES,
        });
    }
    Ok(())
}

/// Pools the `(edge, face)` embeddings of several samples (each as
/// [`TopologyModels::decode`] returns them) with [`ensemble_embeddings`].
pub fn pool_embeddings(
    decoded: &[(Vec<f32>, Vec<f32>)],
    edge_width: usize,
    face_width: usize,
) -> Result<Embeddings, EngineError> {
    let edges: Vec<&[f32]> = decoded.iter().map(|d| d.0.as_slice()).collect();
    let faces: Vec<&[f32]> = decoded.iter().map(|d| d.1.as_slice()).collect();
    let pool =
        |parts: &[&[f32]], width| ensemble_embeddings(parts, width).map_err(EngineError::from);
    Ok(Embeddings {
        edge: pool(&edges, edge_width)?,
        edge_width: edge_width * decoded.len(),
        face: pool(&faces, face_width)?,
        face_width: face_width * decoded.len(),
    })
}

/// [`TopologyModels::velocity_field`]: the denoiser at fixed vertices.
#[derive(Debug)]
pub struct DenoiserField<'a> {
    model: &'a OnnxModel,
    positions: Tensor,
    vertices: usize,
    latent: usize,
}

impl VelocityField for DenoiserField<'_> {
    type Error = EngineError;

    fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), EngineError> {
        let expected = self.vertices * self.latent;
        for (what, len) in [
            ("the flow state", x.len()),
            ("the velocity buffer", out.len()),
        ] {
            if len != expected {
                return Err(EngineError::Length {
                    what,
                    expected,
                    found: len,
                });
            }
        }
        let result = self.model.run(vec![
            ("latents", matrix("latents", self.vertices, self.latent, x)?),
            (
                "t",
                matrix("t", 1, 1, &[t])?
                    .into_shape(&[1])
                    .map_err(|e| EngineError::Run {
                        model: self.model.name().to_string(),
                        message: crate::error::tract_message(&e),
                    })?,
            ),
            ("positions", self.positions.clone()),
        ])?;
        let v = values(self.model, "velocity", &result[0])?;
        if v.len() != expected {
            return Err(EngineError::Length {
                what: "the velocity output",
                expected,
                found: v.len(),
            });
        }
        out.copy_from_slice(&v);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incidence_of_two_triangles_by_hand() {
        // Faces 0 = (0,1,2), 1 = (0,2,3): vertices 0 and 2 have degree 2.
        let p = [
            [0.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [0.0, 3.0, 0.0],
            [0.0, 0.0, 3.0],
        ];
        let g = incidence_inputs(&p, &[[0, 1, 2], [0, 2, 3]]).unwrap();
        assert_eq!(g.face_centroids, vec![1.0, 1.0, 0.0, 0.0, 1.0, 1.0]);
        #[rustfmt::skip]
        let want_vf = vec![
            0.5, 0.5,
            1.0, 0.0,
            0.5, 0.5,
            0.0, 1.0,
        ];
        assert_eq!(g.vertex_from_face, want_vf);
        let t = 1.0 / 3.0;
        assert_eq!(g.face_from_vertex, vec![t, t, t, 0.0, t, 0.0, t, t]);
    }

    #[test]
    fn incidence_rejects_bad_indices_and_huge_meshes() {
        let p = [[0.0; 3]; 3];
        assert!(matches!(
            incidence_inputs(&p, &[[0, 1, 3]]),
            Err(EngineError::Mesh(_))
        ));
        let big = vec![[0.0; 3]; 1 << 13];
        let faces = vec![[0, 1, 2]; (1 << 11) + 1];
        assert!(matches!(
            incidence_inputs(&big, &faces),
            Err(EngineError::TooLarge { .. })
        ));
    }

    #[test]
    fn sampler_names_parse() {
        assert_eq!(parse_sampler("Euler").unwrap(), Sampler::Euler);
        assert_eq!(parse_sampler("heun").unwrap(), Sampler::Heun);
        assert_eq!(parse_sampler("dpm_solver_2").unwrap(), Sampler::DpmSolver2);
        assert!(matches!(
            parse_sampler("ddim"),
            Err(EngineError::UnknownSampler { .. })
        ));
    }
}
