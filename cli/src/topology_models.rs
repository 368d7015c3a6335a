//! `nexus topology roundtrip` and `nexus topology generate`: the shipped
//! topology models run with tract (nexus-engine).
//!
//! Both normalize the mesh and quantize it at the bundle's depth (vertices
//! in Morton order), so the models see the cell centres they were trained
//! on, and score the decoded faces against the quantized mesh's own.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use nexus_core::{
    flow::FlowOptions,
    mesh::{mesh_info, quantize_mesh},
    metrics::{
        compare_topology, evaluate_meshes, mesh_topology, EvalOptions, Topology, TopologyScores,
    },
    orient::orient_faces,
    sample::sample_surface,
    surface::{Evidence, SurfaceOptions},
    topology::{decode_surface, decode_topology, DecodeOptions},
    Mesh, Rng,
};
use nexus_engine::{
    topology::{check_symmetries, check_topology_samples, Embeddings},
    Bundle, TopologyModels, TopologyPredictor, TopologySource,
};
use serde_json::{json, Map, Value};

use crate::files;

/// The default bundle, relative to the current directory or to the workspace.
const DEFAULT_BUNDLE: &str = "models/nexus-tiny";

/// `--bundle DIR`, or the default bundle in `./` or in the workspace this
/// binary was built from.
pub fn bundle_dir(bundle: Option<&Path>) -> Result<PathBuf> {
    if let Some(dir) = bundle {
        return Ok(dir.to_path_buf());
    }
    let here = PathBuf::from(DEFAULT_BUNDLE);
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(DEFAULT_BUNDLE);
    [here, workspace]
        .into_iter()
        .find(|d| d.join(nexus_engine::bundle::MANIFEST_FILE).is_file())
        .with_context(|| {
            format!("no model bundle found at {DEFAULT_BUNDLE} (in the current directory or the workspace); pass --bundle DIR")
        })
}

fn load_models(bundle: Option<&Path>) -> Result<TopologyModels> {
    let dir = bundle_dir(bundle)?;
    let context = || format!("loading the model bundle {}", dir.display());
    let bundle = Bundle::from_dir(&dir).with_context(context)?;
    TopologyModels::from_bundle(&bundle).with_context(context)
}

/// The input mesh normalized, and its quantized copy (cell centres).
fn quantized_input(path: &Path, depth: u8) -> Result<(Mesh, Mesh)> {
    let mesh = files::read_surface(path)?;
    let (normalized, _) = mesh
        .normalized()
        .with_context(|| format!("normalizing {}", path.display()))?;
    let quantized = quantize_mesh(&normalized, depth)
        .with_context(|| format!("quantizing {}", path.display()))?
        .to_mesh();
    anyhow::ensure!(
        !quantized.faces.is_empty(),
        "{} has no faces left after quantization at depth {depth}",
        path.display()
    );
    Ok((normalized, quantized))
}

/// Edges and faces of (pooled) embeddings.
fn decode(e: &Embeddings, opts: &DecodeOptions) -> Result<Topology> {
    decode_topology(&e.edge, e.edge_width, &e.face, e.face_width, opts)
        .context("decoding the topology")
}

fn scores_json(s: &TopologyScores) -> Map<String, Value> {
    let mut m = Map::new();
    for (kind, x) in [("edge", s.edge), ("face", s.face)] {
        m.insert(format!("{kind}_precision"), json!(x.precision));
        m.insert(format!("{kind}_recall"), json!(x.recall));
        m.insert(format!("{kind}_f1"), json!(x.f1));
    }
    m
}

/// `symmetries`: how many yaw symmetries of the mesh are encoded and decoded,
/// their embeddings pooled (1: the mesh as it is).
pub fn roundtrip(
    input: &Path,
    json: bool,
    opts: &DecodeOptions,
    symmetries: usize,
    bundle: Option<&Path>,
) -> Result<()> {
    check_symmetries(symmetries)?;
    let models = load_models(bundle)?;
    let (_, q) = quantized_input(input, models.dims.depth)?;
    if symmetries > 1 {
        eprintln!("encoding and decoding {symmetries} symmetric images of the mesh");
    }
    let embeddings = models.roundtrip_embeddings(&q.positions, &q.faces, symmetries)?;
    let decoded = decode(&embeddings, opts)?;
    let scores = compare_topology(&decoded, &mesh_topology(&q.faces));
    eprintln!(
        "{} vertices: {} edges, {} faces decoded ({} faces in the mesh)",
        q.positions.len(),
        decoded.edges.len(),
        decoded.faces.len(),
        q.faces.len()
    );
    crate::print_report(scores_json(&scores), json, 16)
}

pub struct GenerateArgs<'a> {
    pub input: &'a Path,
    /// Which models give the embeddings (default: the predictor where the
    /// bundle has one, as `nexus generate`).
    pub topology: Option<TopologySource>,
    pub steps: Option<usize>,
    pub seed: u64,
    /// Surface samples for CD and HD.
    pub samples: usize,
    /// Generated latents pooled into one decoding (default: the bundle's).
    pub topology_samples: Option<usize>,
    pub json: bool,
    pub output: Option<&'a Path>,
    /// The faces-per-edge cap and the minimum face probability.
    pub decode: DecodeOptions,
    /// Decode to a surface (`nexus_core::surface`) instead.
    pub surface: Option<SurfaceOptions>,
    pub bundle: Option<&'a Path>,
}

/// Points sampled on the mesh for the predictor and the surface decoding's
/// evidence: the shipped bundle's `dims.near_points`, what `nexus generate`
/// gives them.
const EVIDENCE_POINTS: usize = 8192;

/// The topology stage of `nexus generate` on a mesh's own quantized
/// vertices (the predictor, or the latent denoiser and decoder), then the
/// decoding, scored against the mesh.
pub fn generate(args: &GenerateArgs<'_>) -> Result<()> {
    let dir = bundle_dir(args.bundle)?;
    let context = || format!("loading the model bundle {}", dir.display());
    let bundle = Bundle::from_dir(&dir).with_context(context)?;
    let predictor = TopologyPredictor::from_bundle(&bundle).with_context(context)?;
    let source = TopologySource::or_default(args.topology, predictor.is_some());
    if let Some(k) = args.topology_samples {
        check_topology_samples(k)?; // as `nexus generate`, whichever source runs
    }
    let (mesh, q) = quantized_input(args.input, bundle.manifest().dims.depth)?;
    // the points a user would give: as `nexus generate` samples them
    let points = sample_surface(&mesh, EVIDENCE_POINTS, &mut Rng::new(args.seed))
        .context("sampling points on the mesh")?;
    let (embeddings, how) = match source {
        TopologySource::Predictor => {
            let predictor = predictor
                .with_context(|| format!("{} has no topology predictor", dir.display()))?;
            let e =
                predictor
                    .embeddings(&q.positions, &points.points, &points.normals, &mut || true)?;
            (e, "the predictor".to_string())
        }
        TopologySource::Latent => {
            let models = TopologyModels::from_bundle(&bundle).with_context(context)?;
            let flow = FlowOptions {
                steps: args.steps.unwrap_or(models.flow.steps),
                sampler: models.flow.sampler,
            };
            let samples = args.topology_samples.unwrap_or(models.samples);
            let latents =
                models.sample_latents(&q.positions, flow, args.seed, samples, &mut |_| true)?;
            let e = models.decode_samples(&latents, &q.positions)?;
            let how = format!(
                "{samples} latent samples of {} steps ({:?})",
                flow.steps, flow.sampler
            );
            (e, how)
        }
    };
    let decoded = match &args.surface {
        None => decode(&embeddings, &args.decode)?,
        Some(surface) => {
            let evidence = if surface.evidence_scale > 0.0 {
                Some(Evidence::new(&points.points, &points.normals)?)
            } else {
                None
            };
            decode_surface(
                &embeddings.edge,
                embeddings.edge_width,
                &embeddings.face,
                embeddings.face_width,
                &q.positions,
                &args.decode,
                surface,
                evidence.as_ref(),
                &mut || true,
            )
            .context("decoding the topology")?
        }
    };
    let scores = compare_topology(&decoded, &mesh_topology(&q.faces));
    let mut faces = decoded.faces;
    let stats = orient_faces(&q.positions, &mut faces).context("orienting the generated faces")?;
    let edges = mesh_topology(&faces).edges.len();
    let generated = Mesh {
        positions: q.positions,
        faces,
    };
    let mut report = scores_json(&scores);
    // CD and HD need a surface: none when no face was generated.
    let (cd, hd) = if generated.faces.is_empty() {
        (Value::Null, Value::Null)
    } else {
        let r = evaluate_meshes(
            &generated,
            &mesh,
            &EvalOptions {
                samples: args.samples,
                seed: args.seed,
            },
        )
        .context("evaluating the generated mesh")?;
        (json!(r.cd), json!(r.hd))
    };
    report.insert("cd".into(), cd);
    report.insert("hd".into(), hd);
    report.insert("faces".into(), json!(generated.faces.len()));
    report.insert("true_faces".into(), json!(q.faces.len()));
    report.insert("topology_source".into(), json!(source.name()));
    // Edges with more than two faces, and edges with one (the holes' rims),
    // as shares of the generated edges.
    report.insert(
        "non_manifold_share".into(),
        json!(stats.non_manifold_edges as f64 / edges.max(1) as f64),
    );
    report.insert(
        "boundary_share".into(),
        json!(mesh_info(&generated).boundary_edges as f64 / edges.max(1) as f64),
    );
    eprintln!(
        "{} vertices, {how}: {} faces generated",
        generated.positions.len(),
        generated.faces.len()
    );
    if let Some(out) = args.output {
        files::write(out, &files::mesh_data(generated))?;
        eprintln!("-> {}", out.display());
    }
    crate::print_report(report, args.json, 16)
}
