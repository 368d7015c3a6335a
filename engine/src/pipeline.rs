//! The whole generation: point cloud with normals in, oriented triangle
//! mesh out, every stage run on one bundle.
//!
//! 1. The points are normalized (bounding-box centre to the origin, longest
//!    side spanning `[-1, 1]`), and at most the bundle's `dims.points` of them
//!    are kept (a seeded uniform choice without replacement), or
//!    `dims.near_points` where the bundle has more for the `near` input.
//! 2. The condition encoder turns `dims.points` of them into condition tokens.
//! 3. The vertex denoiser grows the octree level by level (steps per level
//!    from the bundle unless given), with the face budget as input.
//! 4. The topology predictor gives edge and face embeddings of the vertices
//!    from the input points around them (where the bundle has one, the
//!    default); or the topology denoiser generates per-vertex latents at the
//!    cell centres and the topology decoder turns them into embeddings.
//! 5. Core decodes edges and faces from the embeddings, and orients the
//!    faces.
//! 6. Unused vertices are dropped and the mesh is mapped back to the frame of
//!    the input points.
//!
//! The same input, options and build give the same mesh, bit for bit: every
//! random draw comes from `Rng::new(seed)` (vertex noise) or a stream derived
//! from it with its own salt (the point subset, the topology noise).
//!
//! Limits (each an `Err`, never an allocation failure): input points in
//! [`MIN_POINTS`](crate::points::MIN_POINTS)`..=`[`MAX_POINTS`](crate::points::MAX_POINTS), face budget in `1..=MAX_FACE_BUDGET`, occupied
//! nodes per octree level at most [`MAX_LEVEL_TOKENS`](crate::vertex::MAX_LEVEL_TOKENS), vertices at most
//! [`MAX_VERTICES`], faces at most [`face_cap`] of the budget.

use nexus_core::flow::{FlowOptions, Sampler};
use nexus_core::mesh::dequantize_point;
use nexus_core::occupancy::Selection;
use nexus_core::orient::orient_faces;
use nexus_core::simplify::simplify;
use nexus_core::surface::{Evidence, SurfaceError, SurfaceOptions};
use nexus_core::topology::{decode_surface, decode_topology, DecodeOptions, TopologyError};
use nexus_core::Mesh;
use web_time::Instant;

use crate::bundle::{Bundle, Manifest};
use crate::contract::ModelKind;
use crate::error::EngineError;
use crate::predictor::TopologyPredictor;
use crate::progress::{heartbeat, report, Progress, ProgressFn, Stage};
use crate::topology::{check_topology_samples, pool_embeddings, TopologyModels, MAX_VERTICES};
use crate::vertex::{
    budget_vertices, farthest_vertices, GrowOptions, Grown, VertexModels, VertexSource,
};

/// The largest face budget.
pub const MAX_FACE_BUDGET: u32 = 20_000;

/// The face budget when none is asked for.
pub const DEFAULT_FACE_BUDGET: u32 = 1000;

/// Most faces decoded for a budget: far past it the latents are not a mesh
/// the user asked for, and clique enumeration on a dense edge graph would
/// take minutes and gigabytes (a browser tab would hang).
pub fn face_cap(budget: u32) -> usize {
    16 * budget as usize + 4096
}

/// The fewest faces decoded from farthest point sampling: under this
/// budget the few evenly spread vertices miss the corners of the shape, so
/// this many are decoded and simplified to the budget (QEM,
/// [`nexus_core::simplify`]), or, where the simplification cannot reach the
/// budget, the budget is decoded as it is. On the 96 val meshes: CD 0.0172
/// and HD 0.112, against 0.0170 and 0.117 without; better on 100-499 faces
/// (HD 0.137 -> 0.122), worse on 0-99 (CD 0.036 -> 0.047), where the denser
/// surface's holes survive the collapses.
pub const MIN_DECODED_FACES: u32 = 300;

/// Salt of the topology noise's random stream (the vertex noise takes the
/// seed itself, the point subset [`POINT_STREAM`]).
const TOPOLOGY_STREAM: u64 = 0x746f_706f_6c6f_6779;

/// Which models give the embeddings of the topology stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopologySource {
    /// The topology predictor reads the vertices and the input points around
    /// them ([`TopologyPredictor`]): one model run, no flow.
    Predictor,
    /// The topology denoiser's latents, decoded by the topology decoder
    /// (`topology_steps`, `topology_samples` and `sampler` apply to it).
    Latent,
}

impl TopologySource {
    /// The source of a name, `predictor` or `latent`.
    pub fn from_name(name: &str) -> Result<TopologySource, EngineError> {
        match name {
            "predictor" => Ok(TopologySource::Predictor),
            "latent" => Ok(TopologySource::Latent),
            _ => Err(EngineError::UnknownTopologySource {
                name: name.to_string(),
            }),
        }
    }

    /// The source `asked` for, or by default the predictor where there is
    /// one, else the latent models.
    pub fn or_default(asked: Option<TopologySource>, has_predictor: bool) -> TopologySource {
        asked.unwrap_or(if has_predictor {
            TopologySource::Predictor
        } else {
            TopologySource::Latent
        })
    }

    /// The name [`TopologySource::from_name`] reads.
    pub fn name(self) -> &'static str {
        match self {
            TopologySource::Predictor => "predictor",
            TopologySource::Latent => "latent",
        }
    }

    /// The model whose absence the source's error names.
    fn model(self) -> ModelKind {
        match self {
            TopologySource::Predictor => ModelKind::TopologyPredictor,
            TopologySource::Latent => ModelKind::TopologyDenoiser,
        }
    }
}

/// The models a generation with `options` runs from a bundle of this
/// manifest: the topology source's (the predictor where the manifest has
/// one, unless `options.topology` says otherwise), and the vertex models
/// for learned vertices. [`Bundle::from_dir_models`] and the web loader
/// read only these: on the shipped bundle the predictor alone loads in
/// about a tenth of the time of every model.
pub fn generation_models(manifest: &Manifest, options: &GenerateOptions) -> Vec<ModelKind> {
    let predictor = ModelKind::TopologyPredictor;
    let source = TopologySource::or_default(
        options.topology,
        manifest.models.contains_key(predictor.name()),
    );
    let mut models = match source {
        TopologySource::Predictor => vec![predictor],
        TopologySource::Latent => vec![ModelKind::TopologyDenoiser, ModelKind::TopologyDecoder],
    };
    if let VertexSource::Learned { .. } = options.vertices {
        models.extend([ModelKind::ConditionEncoder, ModelKind::VertexDenoiser]);
    }
    models
}

fn not_loaded(source: TopologySource) -> EngineError {
    EngineError::ModelNotLoaded {
        model: source.model().name().to_string(),
    }
}

/// Options of [`Pipeline::generate`]; `None` takes the bundle's default.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateOptions {
    /// Target face count, `1..=MAX_FACE_BUDGET` (default [`DEFAULT_FACE_BUDGET`]).
    pub faces: Option<u32>,
    /// Seeds every random draw (point subset, vertex and topology noise):
    /// one seed, one mesh.
    pub seed: u64,
    /// Flow steps per octree level.
    pub vertex_steps: Option<usize>,
    /// Which models give the topology (default: the predictor where the
    /// bundle has one, else the latent models).
    pub topology: Option<TopologySource>,
    /// Flow steps of the topology latents.
    pub topology_steps: Option<usize>,
    /// Topology samples whose decoded intervals are averaged, `1..=`
    /// [`MAX_TOPOLOGY_SAMPLES`](crate::topology::MAX_TOPOLOGY_SAMPLES)
    /// (default: the bundle's); see [`TopologyModels::decode_samples`].
    /// Under [`Selection::Budget`], when the pooled decoding keeps fewer faces
    /// than the budget and the first sample alone keeps more, the first
    /// sample's decoding is used.
    pub topology_samples: Option<usize>,
    /// Sampler of both flows.
    pub sampler: Option<Sampler>,
    /// How child bits become octree nodes; [`Selection::Budget`] also keeps
    /// only the `faces` strongest faces (and `3 faces / 2` strongest edges).
    pub selection: Option<Selection>,
    /// Stop the octree at this level (coarser vertices); at most the bundle's depth.
    pub depth: Option<u8>,
    /// At most this many faces on an edge (2: edge-manifold output); `None`
    /// keeps non-manifold faces. See [`DecodeOptions::faces_per_edge`].
    pub faces_per_edge: Option<usize>,
    /// Keep the faces whose probability exceeds this, in `(0, 1)`, instead
    /// of those with all four intervals positive; meant with
    /// `faces_per_edge`. See [`DecodeOptions::min_face_probability`].
    pub min_face_probability: Option<f64>,
    /// The surface decoding ([`nexus_core::surface`]: at most two faces per
    /// edge, none overlapping or crossing, holes closed), under the same
    /// budget: the default, since it gives the closer mesh (CD 0.0495
    /// against 0.0606 on val). `None`: the paper's threshold rule, with
    /// `faces_per_edge`, which the surface decoding excludes.
    pub surface: Option<SurfaceOptions>,
    /// Where the vertices come from: farthest point sampling of the input
    /// (the default) or the bundle's vertex models. `vertex_steps`,
    /// `selection`'s octree reading and `sampler` for the vertices apply to
    /// the models only.
    pub vertices: VertexSource,
}

impl Default for GenerateOptions {
    fn default() -> GenerateOptions {
        GenerateOptions {
            faces: None,
            seed: 0,
            vertex_steps: None,
            topology: None,
            topology_steps: None,
            topology_samples: None,
            sampler: None,
            selection: None,
            depth: None,
            faces_per_edge: None,
            min_face_probability: None,
            surface: Some(SurfaceOptions::default()),
            vertices: VertexSource::default(),
        }
    }
}

/// [`GenerateOptions`] checked, with the bundle's defaults filled in.
struct Resolved {
    faces: u32,
    topology: TopologySource,
    level: u8,
    vertex_flow: FlowOptions,
    topology_flow: FlowOptions,
    selection: Selection,
    samples: usize,
    /// With the user's `min_face_probability` applied.
    surface: Option<SurfaceOptions>,
}

/// The result of [`Pipeline::generate`].
#[derive(Debug, Clone)]
pub struct Generated {
    /// The oriented mesh, in the frame of the input points.
    pub mesh: Mesh,
    /// Occupied octree nodes after each level.
    pub vertices_per_level: Vec<usize>,
    /// Seconds spent in each stage, in order.
    pub stage_seconds: Vec<(Stage, f64)>,
    /// Seconds spent on each octree level.
    pub level_seconds: Vec<f64>,
    /// The models that gave the topology.
    pub topology: TopologySource,
}

/// Every model of a generation bundle, loaded and checked.
#[derive(Debug, Clone)]
pub struct Pipeline {
    /// The vertex models, whose depth and point counts every generation
    /// uses, whatever its vertex source.
    pub vertex: VertexModels,
    /// The topology predictor, where the bundle has one.
    pub predictor: Option<TopologyPredictor>,
    /// The latent topology models (decoder and denoiser): required without a
    /// predictor, loaded beside one where their files are there.
    pub topology: Option<TopologyModels>,
}

impl Pipeline {
    /// Loads the vertex models (those whose files are there), the topology
    /// predictor where the bundle has one, and the topology decoder and
    /// denoiser (required without a predictor).
    pub fn from_bundle(bundle: &Bundle) -> Result<Pipeline, EngineError> {
        let predictor = TopologyPredictor::from_bundle(bundle)?;
        let latent = [ModelKind::TopologyDecoder, ModelKind::TopologyDenoiser]
            .iter()
            .all(|k| bundle.has_model(k.name()));
        let topology = if predictor.is_none() || latent {
            Some(TopologyModels::from_bundle(bundle)?)
        } else {
            None
        };
        let pipeline = Pipeline {
            vertex: VertexModels::from_bundle(bundle)?,
            predictor,
            topology,
        };
        if pipeline
            .topology
            .as_ref()
            .is_some_and(|t| t.dims.depth != pipeline.vertex.depth)
        {
            return Err(EngineError::InvalidDims {
                message: "the vertex and topology models disagree on the depth".to_string(),
            });
        }
        Ok(pipeline)
    }

    /// The topology source of `options`, checked against the models loaded.
    fn topology_source(&self, options: &GenerateOptions) -> Result<TopologySource, EngineError> {
        let source = TopologySource::or_default(options.topology, self.predictor.is_some());
        let loaded = match source {
            TopologySource::Predictor => self.predictor.is_some(),
            TopologySource::Latent => self.topology.is_some(),
        };
        if loaded {
            Ok(source)
        } else {
            Err(not_loaded(source))
        }
    }

    /// Checks `options` against the bundle and fills in the bundle's
    /// defaults: every option is checked here, before any work.
    fn resolve(&self, options: &GenerateOptions) -> Result<Resolved, EngineError> {
        let faces = options.faces.unwrap_or(DEFAULT_FACE_BUDGET);
        if faces == 0 || faces > MAX_FACE_BUDGET {
            return Err(EngineError::FaceBudget {
                faces: u64::from(faces),
                max: MAX_FACE_BUDGET,
            });
        }
        let depth = self.vertex.depth;
        let level = options.depth.unwrap_or(depth);
        if level == 0 || level > depth {
            return Err(EngineError::Depth {
                depth: level,
                max: depth,
            });
        }
        let flow = |steps: Option<usize>, default: FlowOptions| FlowOptions {
            steps: steps.unwrap_or(default.steps),
            sampler: options.sampler.unwrap_or(default.sampler),
        };
        let vertex_flow = flow(options.vertex_steps, self.vertex.flow);
        let latent = self.topology.as_ref();
        let topology_flow = flow(
            options.topology_steps,
            latent.map_or_else(FlowOptions::default, |t| t.flow),
        );
        for f in [vertex_flow, topology_flow] {
            f.check().map_err(EngineError::Flow)?;
        }
        let topology = self.topology_source(options)?;
        let samples = options
            .topology_samples
            .unwrap_or(latent.map_or(1, |t| t.samples));
        check_topology_samples(samples)?;
        if let Some(p) = options
            .min_face_probability
            .filter(|p| !(*p > 0.0 && *p < 1.0))
        {
            return Err(EngineError::FaceProbability { probability: p });
        }
        if let VertexSource::Learned { cover } = options.vertices {
            if let Some(factor) = cover.filter(|c| !(c.is_finite() && *c > 0.0)) {
                return Err(EngineError::Cover { factor });
            }
            self.vertex.check_loaded()?;
        }
        if options.surface.is_some() && options.faces_per_edge.is_some() {
            return Err(EngineError::FacesPerEdgeWithSurface);
        }
        let surface = options
            .surface
            .map(|s| s.with_min_probability(options.min_face_probability));
        if let Some(s) = &surface {
            s.check().map_err(EngineError::Surface)?;
        }
        Ok(Resolved {
            surface,
            faces,
            topology,
            level,
            vertex_flow,
            topology_flow,
            selection: options.selection.unwrap_or(self.vertex.selection),
            samples,
        })
    }

    /// How many times [`Pipeline::generate`] calls its progress callback
    /// with these options: a progress bar's length, so that the count of
    /// calls so far over it is a monotone fraction of the work.
    pub fn progress_total(&self, options: &GenerateOptions) -> Result<usize, EngineError> {
        let r = self.resolve(options)?;
        let evaluations = |f: FlowOptions| f.sampler.evaluations(f.steps);
        // the condition and the simplification report once each
        Ok(1 + match options.vertices {
            VertexSource::Learned { .. } => {
                usize::from(r.level) * evaluations(r.vertex_flow) + faces_reports(&r)
            }
            // a denser pass and the simplification before the budget's pass
            VertexSource::Farthest if r.faces < MIN_DECODED_FACES => 2 * pass_reports(&r) + 1,
            VertexSource::Farthest => pass_reports(&r),
        })
    }

    /// Generates a mesh from points with normals (any frame; normals need
    /// not be unit length). `progress` sees every model evaluation and may
    /// cancel by returning `false`.
    pub fn generate(
        &self,
        points: &[[f32; 3]],
        normals: &[[f32; 3]],
        options: &GenerateOptions,
        progress: &mut ProgressFn<'_>,
    ) -> Result<Generated, EngineError> {
        let r = self.resolve(options)?;
        let prepared = self.vertex.prepare(points, normals, options.seed)?;
        let (points, normals) = (&prepared.points, &prepared.normals);
        let mut clock = Stopwatch::new();

        report(progress, one_step(Stage::Condition))?;
        // the input points, as the surface decoding's evidence
        let evidence = match &r.surface {
            Some(s) if s.evidence_scale > 0.0 => {
                Some(Evidence::new(points, normals).map_err(EngineError::Surface)?)
            }
            _ => None,
        };
        let pass = Pass {
            resolved: &r,
            options,
            evidence: evidence.as_ref(),
            points,
            normals,
        };
        let (grown, mut mesh) = match options.vertices {
            VertexSource::Learned { cover } => {
                // the condition encoder serves the vertex models only
                let condition = self.vertex.condition(points, normals)?;
                clock.lap(Stage::Condition);
                let mut grown = self.vertex.grow(
                    &condition,
                    &GrowOptions {
                        faces: r.faces as f32,
                        level: r.level,
                        flow: r.vertex_flow,
                        selection: r.selection,
                        seed: options.seed,
                    },
                    progress,
                )?;
                if let Some(factor) = cover {
                    grown.cover(points, factor, budget_vertices(r.faces as f32))?;
                }
                clock.lap(Stage::Vertices);
                let mesh = self.faces_of(&grown, r.faces, &pass, &mut clock, progress)?;
                (grown, mesh)
            }
            VertexSource::Farthest => {
                clock.lap(Stage::Condition);
                // Under MIN_DECODED_FACES an even spread of the budget's few
                // vertices misses the corners: that many faces are decoded,
                // then simplified to the budget. Where the simplification
                // cannot get there (an open, fragmented surface), the budget
                // is decoded as it is.
                let dense = r.faces.max(MIN_DECODED_FACES);
                let farthest = |faces: u32,
                                progress: &mut ProgressFn<'_>,
                                clock: &mut Stopwatch| {
                    report(progress, one_step(Stage::Vertices))?;
                    let grown = farthest_vertices(points, budget_vertices(faces as f32), r.level)?;
                    clock.lap(Stage::Vertices);
                    Ok::<_, EngineError>(grown)
                };
                let mut grown = farthest(dense, progress, &mut clock)?;
                let mut mesh = self.faces_of(&grown, dense, &pass, &mut clock, progress)?;
                if dense > r.faces {
                    report(progress, one_step(Stage::Simplify))?;
                    let simple = simplify(&mesh, r.faces as usize)?;
                    clock.lap(Stage::Simplify);
                    if simple.faces.len() <= r.faces as usize {
                        mesh = simple;
                        // the budget's own pass is not needed: its share is done
                        for _ in 0..pass_reports(&r) {
                            report(progress, one_step(Stage::Simplify))?;
                        }
                    } else {
                        grown = farthest(r.faces, progress, &mut clock)?;
                        mesh = self.faces_of(&grown, r.faces, &pass, &mut clock, progress)?;
                    }
                }
                // the sampling (both passes) as the one level
                grown.level_seconds = vec![clock.total_of(Stage::Vertices)];
                (grown, mesh)
            }
        };
        for p in &mut mesh.positions {
            *p = prepared.normalization.invert(*p);
        }
        Ok(Generated {
            mesh,
            vertices_per_level: grown.per_level,
            stage_seconds: clock.stages,
            level_seconds: grown.level_seconds,
            topology: r.topology,
        })
    }

    /// The topology stage, the decoding and the orientation of `grown`'s
    /// vertices under a budget of `faces`: an oriented mesh in the
    /// normalized frame.
    fn faces_of(
        &self,
        grown: &Grown,
        faces: u32,
        pass: &Pass<'_>,
        clock: &mut Stopwatch,
        progress: &mut ProgressFn<'_>,
    ) -> Result<Mesh, EngineError> {
        let (r, options) = (pass.resolved, pass.options);
        if grown.cells.len() > MAX_VERTICES {
            return Err(EngineError::TooLarge {
                what: "the generated vertex count",
                size: grown.cells.len(),
                limit: MAX_VERTICES,
            });
        }
        if grown.cells.len() < 3 {
            return Err(EngineError::NothingGenerated {
                vertices: grown.cells.len(),
            });
        }
        let positions: Vec<[f32; 3]> = grown
            .cells
            .iter()
            .map(|&q| dequantize_point(q, grown.level))
            .collect();
        let (decoded, widths) = self.embeddings(&positions, pass, progress)?;
        clock.lap(Stage::Topology);

        report(progress, one_step(Stage::Decode))?;
        let limits = DecodeOptions {
            max_faces: face_cap(faces),
            // the budget selection bounds the faces as it bounds the vertices
            budget: (r.selection == Selection::Budget).then_some(faces as usize),
            faces_per_edge: options.faces_per_edge,
            min_face_probability: options.min_face_probability,
            ..DecodeOptions::default()
        };
        let topology = {
            let mut keep_going = heartbeat(progress, Stage::Decode);
            let mut decode = |samples: &[(Vec<f32>, Vec<f32>)]| {
                let e = pool_embeddings(samples, widths.0, widths.1)?;
                match &r.surface {
                    None => decode_topology(&e.edge, e.edge_width, &e.face, e.face_width, &limits),
                    Some(s) => decode_surface(
                        &e.edge,
                        e.edge_width,
                        &e.face,
                        e.face_width,
                        &positions,
                        &limits,
                        s,
                        pass.evidence,
                        &mut keep_going,
                    ),
                }
                .map_err(|e| match e {
                    TopologyError::Surface(SurfaceError::Cancelled) => EngineError::Cancelled,
                    e => EngineError::from(e),
                })
            };
            let mut topology = decode(&decoded)?;
            // Pooling thins the graph where the samples disagree (the smallest
            // meshes most): under a budget, the first sample alone is kept when
            // it comes closer to the budget.
            if limits.budget.is_some_and(|b| topology.faces.len() < b) && decoded.len() > 1 {
                let first = decode(&decoded[..1])?;
                if first.faces.len() > topology.faces.len() {
                    topology = first;
                }
            }
            topology
        };
        clock.lap(Stage::Decode);

        report(progress, one_step(Stage::Orient))?;
        let mut faces = topology.faces;
        if faces.is_empty() {
            return Err(EngineError::NothingGenerated {
                vertices: positions.len(),
            });
        }
        orient_faces(&positions, &mut faces)?;
        let mesh = compact(&positions, faces);
        clock.lap(Stage::Orient);
        Ok(mesh)
    }
}

/// The edge and face embeddings of one sample (vertex-major).
type EdgeFace = (Vec<f32>, Vec<f32>);

impl Pipeline {
    /// The topology stage of `positions`: the `(edge, face)` embeddings of
    /// each sample (one from the predictor) and their widths.
    fn embeddings(
        &self,
        positions: &[[f32; 3]],
        pass: &Pass<'_>,
        progress: &mut ProgressFn<'_>,
    ) -> Result<(Vec<EdgeFace>, (usize, usize)), EngineError> {
        let r = pass.resolved;
        match (r.topology, &self.predictor, &self.topology) {
            (TopologySource::Predictor, Some(predictor), _) => {
                report(progress, one_step(Stage::Topology))?;
                let mut keep_going = heartbeat(progress, Stage::Topology);
                let e =
                    predictor.embeddings(positions, pass.points, pass.normals, &mut keep_going)?;
                Ok((vec![(e.edge, e.face)], (e.edge_width, e.face_width)))
            }
            (TopologySource::Latent, _, Some(latent)) => {
                let latents = latent.sample_latents(
                    positions,
                    r.topology_flow,
                    pass.options.seed ^ TOPOLOGY_STREAM,
                    r.samples,
                    progress,
                )?;
                let decoded = latents
                    .iter()
                    .map(|x| latent.decode(x, positions))
                    .collect::<Result<Vec<_>, _>>()?;
                Ok((decoded, (latent.dims.edge_width, latent.dims.face_width)))
            }
            // resolve() checked that the source's models are loaded
            (source, ..) => Err(not_loaded(source)),
        }
    }
}

/// What every pass of [`Pipeline::faces_of`] shares.
struct Pass<'a> {
    resolved: &'a Resolved,
    options: &'a GenerateOptions,
    evidence: Option<&'a Evidence>,
    /// The normalized input points and their unit normals.
    points: &'a [[f32; 3]],
    normals: &'a [[f32; 3]],
}

/// The reports of [`Pipeline::faces_of`]: the topology evaluations, the
/// decoding and the orientation.
fn faces_reports(r: &Resolved) -> usize {
    2 + match r.topology {
        TopologySource::Predictor => 1,
        TopologySource::Latent => {
            r.samples * r.topology_flow.sampler.evaluations(r.topology_flow.steps)
        }
    }
}

/// The reports of one pass from farthest point sampling: the sampling, then
/// [`Pipeline::faces_of`].
fn pass_reports(r: &Resolved) -> usize {
    1 + faces_reports(r)
}

/// One report of a stage that reports once.
fn one_step(stage: Stage) -> Progress {
    Progress {
        stage,
        level: None,
        step: 0,
        steps: 1,
        heartbeat: false,
    }
}

/// Seconds per stage, a stage met twice summed, in the order first met.
struct Stopwatch {
    clock: Instant,
    stages: Vec<(Stage, f64)>,
}

impl Stopwatch {
    fn new() -> Stopwatch {
        Stopwatch {
            clock: Instant::now(),
            stages: Vec::new(),
        }
    }

    /// Charges the time since the last lap to `stage`.
    fn lap(&mut self, stage: Stage) {
        let now = Instant::now();
        let seconds = now.duration_since(self.clock).as_secs_f64();
        self.clock = now;
        match self.stages.iter_mut().find(|s| s.0 == stage) {
            Some(s) => s.1 += seconds,
            None => self.stages.push((stage, seconds)),
        }
    }

    fn total_of(&self, stage: Stage) -> f64 {
        self.stages
            .iter()
            .filter(|s| s.0 == stage)
            .map(|s| s.1)
            .sum()
    }
}

/// The mesh of `faces` without the vertices no face uses (order kept).
fn compact(positions: &[[f32; 3]], faces: Vec<[u32; 3]>) -> Mesh {
    let mut index = vec![u32::MAX; positions.len()];
    let mut kept = Vec::new();
    let mut faces = faces;
    for f in &mut faces {
        for v in f.iter_mut() {
            let slot = &mut index[*v as usize];
            if *slot == u32::MAX {
                *slot = kept.len() as u32;
                kept.push(*v);
            }
        }
    }
    // Keep the Morton order of the vertices: renumber by original index.
    kept.sort_unstable();
    for (new, &old) in kept.iter().enumerate() {
        index[old as usize] = new as u32;
    }
    for f in &mut faces {
        for v in f.iter_mut() {
            *v = index[*v as usize];
        }
    }
    Mesh {
        positions: kept.iter().map(|&i| positions[i as usize]).collect(),
        faces,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_drops_unused_vertices_and_keeps_order() {
        let p = [[0.0; 3], [1.0; 3], [2.0; 3], [3.0; 3], [4.0; 3]];
        let m = compact(&p, vec![[4, 1, 3]]);
        assert_eq!(m.positions, vec![[1.0; 3], [3.0; 3], [4.0; 3]]);
        assert_eq!(m.faces, vec![[2, 0, 1]]);
    }
}
