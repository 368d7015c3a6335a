//! `nexus generate` (point cloud in, mesh out) and `nexus vertices` (the
//! vertex stage alone), on the shipped bundle with tract.
//!
//! The input is a mesh, from whose normalized surface a point cloud with
//! normals is sampled (as in the paper), or a point cloud with normals
//! (PLY with `nx ny nz`). Without an input, the built-in sample is used.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use nexus_core::{
    flow::FlowOptions,
    mesh::{dequantize_point, quantize_mesh, Normalization},
    metrics::chamfer_distance,
    sample::sample_surface,
    Mesh, Rng,
};
use nexus_engine::{
    pipeline::{generation_models, GenerateOptions, TopologySource},
    topology::parse_sampler,
    vertex::{parse_selection, GrowOptions, VertexSource},
    Bundle, Manifest, ModelKind, Pipeline, Progress, VertexModels,
};
use nexus_formats::MeshData;
use serde_json::{json, Map, Value};

use crate::{decoding::Decoding, files, sample_mesh, topology_models::bundle_dir};

/// What the models are given: points with normals, and the mesh they were
/// sampled from (normalized) when there is one.
struct Input {
    name: String,
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    truth: Option<Mesh>,
    /// Maps the normalized mesh back to the file's frame.
    to_source: Option<Normalization>,
}

fn read_input(input: Option<&Path>, count: usize, seed: u64) -> Result<Input> {
    let (name, data) = match input {
        None => (
            "the built-in sample".to_string(),
            files::mesh_data(sample_mesh::pawn()),
        ),
        Some(path) => (path.display().to_string(), files::read(path)?),
    };
    if data.faces.is_empty() {
        let Some(normals) = data.normals else {
            bail!("{name} is a point cloud without normals: give a mesh, or a PLY with nx ny nz");
        };
        return Ok(Input {
            name,
            points: data.positions,
            normals,
            truth: None,
            to_source: None,
        });
    }
    nexus_engine::points::check_point_count(count).context("--points")?;
    let mesh = data.into_mesh();
    mesh.validate().with_context(|| format!("reading {name}"))?;
    let (mesh, to_source) = mesh
        .normalized()
        .with_context(|| format!("normalizing {name}"))?;
    let samples = sample_surface(&mesh, count, &mut Rng::new(seed))
        .with_context(|| format!("sampling points on {name}"))?;
    Ok(Input {
        name,
        points: samples.points,
        normals: samples.normals,
        truth: Some(mesh),
        to_source: Some(to_source),
    })
}

/// The bundle with the files of the models that `models` names from its
/// manifest: a model that will not run is neither read nor optimized.
fn load_bundle(
    bundle: Option<&Path>,
    models: impl FnOnce(&Manifest) -> Vec<ModelKind>,
) -> Result<(PathBuf, Bundle)> {
    let dir = bundle_dir(bundle)?;
    let loaded = Bundle::from_dir_models(&dir, models)
        .with_context(|| format!("loading the model bundle {}", dir.display()))?;
    Ok((dir, loaded))
}

/// A progress bar over every model evaluation, hidden under `--json`.
fn progress_bar(total: usize, hidden: bool) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    ProgressBar::new(total as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed}]")
            .expect("a valid template"),
    )
}

fn describe(p: &Progress) -> String {
    match p.level {
        Some(level) => format!("{} level {level}", p.stage.as_str()),
        None => p.stage.as_str().to_string(),
    }
}

/// The vertex stage's options, shared by `generate` and `vertices`.
#[derive(Args)]
pub struct VertexStageArgs {
    /// Face budget: the face count to aim at, 1 to 20000 (default 1000).
    #[arg(long)]
    faces: Option<u32>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Flow steps per octree level (default: the bundle's).
    #[arg(long)]
    steps: Option<usize>,
    /// threshold (child bits above 0) or budget (per octree level the
    /// model's expected child count, at most faces / 2 nodes; `generate`
    /// then keeps only the --faces strongest faces); default: the bundle's.
    #[arg(long)]
    selection: Option<String>,
    /// Points sampled from a mesh input (default: the bundle's dims.near_points, else dims.points).
    #[arg(long)]
    points: Option<usize>,
    /// Model bundle directory (default: models/nexus-tiny).
    #[arg(long)]
    bundle: Option<PathBuf>,
}

/// The options of `nexus generate`: one struct, flattened into the
/// command, turned into the engine's [`GenerateOptions`] by
/// [`GenerateArgs::options`].
#[derive(Args)]
pub struct GenerateArgs {
    /// A mesh (.ply, .obj, .stl, .gltf, .glb) or a point-cloud PLY with normals.
    input: Option<PathBuf>,
    /// Where to write the mesh (.glb, .obj or .ply).
    #[arg(short, long, default_value = "out.glb")]
    output: PathBuf,
    #[command(flatten)]
    stage: VertexStageArgs,
    /// Which models give the topology: predictor (one pass over the vertices
    /// and the input points around them) or latent (the topology denoiser's
    /// flow and decoder). Default: predictor where the bundle has one.
    #[arg(long, value_name = "SOURCE")]
    topology: Option<String>,
    /// Flow steps of the topology latents (default: the bundle's).
    #[arg(long)]
    topology_steps: Option<usize>,
    /// Topology samples whose decoded edge intervals are averaged, 1 to
    /// 64 (default: the bundle's).
    #[arg(long, value_name = "K")]
    topology_samples: Option<usize>,
    /// euler, heun or dpm-solver-2 (default: the bundle's).
    #[arg(long)]
    sampler: Option<String>,
    /// Stop the octree at this level (default: the bundle's depth).
    #[arg(long)]
    depth: Option<u8>,
    /// Where the vertices come from: farthest (farthest point sampling of
    /// the input points, faces / 2 of them; no model) or learned (the
    /// bundle's vertex models grow the octree).
    #[arg(long, default_value = "farthest", value_name = "SOURCE")]
    vertices: String,
    /// With --vertices learned: give the parts of the surface that the
    /// models left bare vertices from the input points, until every point
    /// lies within FACTOR median vertex spacings of a vertex (default: off).
    #[arg(long, value_name = "FACTOR")]
    cover: Option<f32>,
    #[command(flatten)]
    decoding: Decoding,
    /// Print counts and seconds per stage as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The options of `nexus vertices`.
#[derive(Args)]
pub struct VerticesArgs {
    input: PathBuf,
    /// Write the vertices as a point PLY (normalized frame of a mesh input).
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    stage: VertexStageArgs,
    #[arg(long)]
    json: bool,
}

impl GenerateArgs {
    /// The engine's options (names parsed, the decoding chosen).
    fn options(&self) -> Result<GenerateOptions> {
        Ok(GenerateOptions {
            faces: self.stage.faces,
            seed: self.stage.seed,
            vertex_steps: self.stage.steps,
            topology: self
                .topology
                .as_deref()
                .map(TopologySource::from_name)
                .transpose()?,
            topology_steps: self.topology_steps,
            topology_samples: self.topology_samples,
            sampler: self.sampler.as_deref().map(parse_sampler).transpose()?,
            selection: self
                .stage
                .selection
                .as_deref()
                .map(parse_selection)
                .transpose()?,
            depth: self.depth,
            faces_per_edge: self.decoding.rule.faces_per_edge,
            min_face_probability: self.decoding.rule.min_face_probability,
            surface: self.decoding.surface_options()?,
            vertices: VertexSource::from_name(&self.vertices, self.cover)?,
        })
    }
}

pub fn generate(args: &GenerateArgs) -> Result<()> {
    files::check_output(&args.output)?; // before seconds of generation, not after
    let start = Instant::now();
    let options = args.options()?;
    let (dir, bundle) = load_bundle(args.stage.bundle.as_deref(), |m| {
        generation_models(m, &options)
    })?;
    let pipeline = Pipeline::from_bundle(&bundle)
        .with_context(|| format!("loading the model bundle {}", dir.display()))?;
    let load_s = start.elapsed().as_secs_f64();
    let total = pipeline.progress_total(&options)?; // checks the options before the input is read
    let count = args.stage.points.unwrap_or(pipeline.vertex.near_points);
    let input = read_input(args.input.as_deref(), count, args.stage.seed)?;
    let bar = progress_bar(total, args.json);
    let mut on_progress = |p: &Progress| {
        if !p.heartbeat {
            bar.inc(1);
            bar.set_message(describe(p));
        }
        true
    };
    let generated = pipeline
        .generate(&input.points, &input.normals, &options, &mut on_progress)
        .with_context(|| format!("generating a mesh from {}", input.name))?;
    bar.finish_and_clear();
    let total_s = start.elapsed().as_secs_f64();
    let mut mesh = generated.mesh;
    if let Some(n) = input.to_source {
        for p in &mut mesh.positions {
            *p = n.invert(*p);
        }
    }
    let (vertices, faces) = (mesh.positions.len(), mesh.faces.len());
    files::write(&args.output, &files::mesh_data(mesh))?;

    let mut report = Map::new();
    report.insert("input".into(), json!(input.name));
    report.insert("points".into(), json!(input.points.len()));
    report.insert(
        "face_budget".into(),
        json!(args
            .stage
            .faces
            .unwrap_or(nexus_engine::pipeline::DEFAULT_FACE_BUDGET)),
    );
    report.insert("seed".into(), json!(args.stage.seed));
    report.insert("vertex_source".into(), json!(options.vertices.name()));
    report.insert("topology_source".into(), json!(generated.topology.name()));
    report.insert("vertices".into(), json!(vertices));
    report.insert("faces".into(), json!(faces));
    report.insert(
        "vertices_per_level".into(),
        json!(generated.vertices_per_level),
    );
    report.insert("level_s".into(), json!(generated.level_seconds));
    let stages: Map<String, Value> = generated
        .stage_seconds
        .iter()
        .map(|(stage, s)| (stage.as_str().to_string(), json!(s)))
        .collect();
    report.insert("stage_s".into(), Value::Object(stages));
    report.insert("load_s".into(), json!(load_s));
    report.insert("total_s".into(), json!(total_s));
    report.insert("output".into(), json!(args.output.display().to_string()));
    if !args.json {
        eprintln!(
            "{} points -> {vertices} vertices, {faces} faces in {total_s:.2} s -> {}",
            input.points.len(),
            args.output.display()
        );
    }
    crate::print_report(report, args.json, 20)
}

/// The share of `cells` with a cell of `truth` at Chebyshev distance <= 1.
fn within_one_cell(cells: &[[u32; 3]], truth: &[[u32; 3]]) -> f64 {
    let set: HashSet<[u32; 3]> = truth.iter().copied().collect();
    let near = |q: [u32; 3]| {
        (-1i64..=1).any(|dx| {
            (-1i64..=1).any(|dy| {
                (-1i64..=1).any(|dz| {
                    let n = [q[0] as i64 + dx, q[1] as i64 + dy, q[2] as i64 + dz];
                    n.iter().all(|&c| (0..=u32::MAX as i64).contains(&c))
                        && set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32])
                })
            })
        })
    };
    if cells.is_empty() {
        return 0.0;
    }
    cells.iter().filter(|&&q| near(q)).count() as f64 / cells.len() as f64
}

pub fn vertices(args: &VerticesArgs) -> Result<()> {
    if let Some(out) = &args.output {
        files::check_output(out)?;
    }
    let stage = &args.stage;
    let (dir, bundle) = load_bundle(stage.bundle.as_deref(), |_| {
        vec![ModelKind::ConditionEncoder, ModelKind::VertexDenoiser]
    })?;
    let models = VertexModels::from_bundle(&bundle)
        .with_context(|| format!("loading the vertex models of {}", dir.display()))?;
    let count = stage.points.unwrap_or(models.near_points);
    let input = read_input(Some(&args.input), count, stage.seed)?;
    let prepared = models.prepare(&input.points, &input.normals, stage.seed)?;
    let faces = stage
        .faces
        .unwrap_or(nexus_engine::pipeline::DEFAULT_FACE_BUDGET);
    let selection = stage
        .selection
        .as_deref()
        .map(parse_selection)
        .transpose()?
        .unwrap_or(models.selection);
    let start = Instant::now();
    let condition = models.condition(&prepared.points, &prepared.normals)?;
    let flow = FlowOptions {
        steps: stage.steps.unwrap_or(models.flow.steps),
        sampler: models.flow.sampler,
    };
    let bar = progress_bar(
        usize::from(models.depth) * flow.sampler.evaluations(flow.steps),
        args.json,
    );
    let mut on_progress = |p: &Progress| {
        bar.inc(1);
        bar.set_message(describe(p));
        true
    };
    let grown = models
        .grow(
            &condition,
            &GrowOptions {
                faces: faces as f32,
                level: models.depth,
                flow,
                selection,
                seed: stage.seed,
            },
            &mut on_progress,
        )
        .with_context(|| format!("generating vertices for {}", input.name))?;
    bar.finish_and_clear();
    let total_s = start.elapsed().as_secs_f64();
    let normalized: Vec<[f32; 3]> = grown
        .cells
        .iter()
        .map(|&q| dequantize_point(q, grown.level))
        .collect();

    let mut report = Map::new();
    report.insert("vertices".into(), json!(normalized.len()));
    report.insert("vertices_per_level".into(), json!(grown.per_level));
    report.insert("selection".into(), json!(selection.name()));
    report.insert("level_s".into(), json!(grown.level_seconds));
    report.insert("total_s".into(), json!(total_s));
    if let Some(truth) = &input.truth {
        let quantized = quantize_mesh(truth, grown.level)
            .with_context(|| format!("quantizing {}", input.name))?;
        let true_positions: Vec<[f32; 3]> = quantized
            .cells
            .iter()
            .map(|&q| dequantize_point(q, grown.level))
            .collect();
        // Generated vertices live in the points' frame: map them to the mesh's.
        let in_mesh_frame: Vec<[f32; 3]> = normalized
            .iter()
            .map(|&p| prepared.normalization.invert(p))
            .collect();
        let cd = chamfer_distance(&in_mesh_frame, &true_positions)?;
        report.insert("true_vertices".into(), json!(true_positions.len()));
        report.insert("vertex_cd".into(), json!(cd.chamfer));
        report.insert(
            "vertex_ratio".into(),
            json!(normalized.len() as f64 / true_positions.len() as f64),
        );
        report.insert(
            "within_one_cell".into(),
            json!(within_one_cell(&grown.cells, &quantized.cells)),
        );
    }
    if let Some(out) = &args.output {
        let positions = normalized
            .iter()
            .map(|&p| prepared.normalization.invert(p))
            .collect();
        files::write(
            out,
            &MeshData {
                positions,
                normals: None,
                faces: Vec::new(),
            },
        )?;
    }
    crate::print_report(report, args.json, 20)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn within_one_cell_counts_neighbours_by_hand() {
        let truth = [[5, 5, 5]];
        let cells = [[5, 5, 5], [6, 4, 5], [7, 5, 5], [0, 0, 0]];
        assert_eq!(within_one_cell(&cells, &truth), 0.5);
        assert_eq!(within_one_cell(&[], &truth), 0.0);
    }
}
