//! `nexus`: the command line of Nexus, native triangle-mesh generation.
//!
//! Every command exits non-zero with one `error: ...` line on bad input;
//! JSON goes to stdout, progress and summaries to stderr.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use decoding::{Decoding, FaceRule};

/// `println!` for the commands' output: a closed pipe (`nexus ... --json |
/// head`) becomes an error that ends the command quietly (see `main`),
/// where `println!` would panic. Only in functions that return `Result`.
macro_rules! out {
    ($($t:tt)*) => {
        $crate::write_line(format_args!($($t)*))?
    };
}

/// One line on stdout.
fn write_line(line: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    stdout.write_fmt(line)?;
    stdout.write_all(b"\n")
}

/// A report as one JSON object (`json`), or as `key  value` lines with the
/// keys right-aligned in `width`.
fn print_report(
    report: serde_json::Map<String, serde_json::Value>,
    json: bool,
    width: usize,
) -> Result<()> {
    if json {
        out!("{}", serde_json::Value::Object(report));
    } else {
        for (k, v) in &report {
            out!("{k:>width$}  {v}");
        }
    }
    Ok(())
}

mod commands;
mod decoding;
mod embeddings;
mod eval;
mod files;
mod generate;
mod prepare;
mod sample_mesh;
mod topology_models;

#[derive(Parser)]
#[command(
    name = "nexus",
    version,
    about = "Nexus mesh toolkit: octree codec, spacetime-interval topology decoding, orientation, sampling and evaluation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a mesh from a point cloud with normals, or from a mesh (a
    /// point cloud is sampled from its surface); without INPUT, from the
    /// built-in sample.
    Generate(generate::GenerateArgs),
    /// Generate only the vertices (the octree stage) for a mesh or a point
    /// cloud with normals; against a mesh, the Chamfer distance to its
    /// quantized vertices.
    Vertices(generate::VerticesArgs),
    /// Counts, bounding box, components, manifold and watertight flags (JSON).
    Info {
        /// A mesh or point file (.ply, .obj, .stl, .gltf, .glb).
        file: PathBuf,
    },
    /// The vertex octree codec.
    #[command(subcommand)]
    Octree(OctreeCommand),
    /// Topology decoding from spacetime embeddings.
    #[command(subcommand)]
    Topology(TopologyCommand),
    /// Sample points with normals uniformly by area on a mesh surface.
    Sample {
        input: PathBuf,
        /// Number of points.
        #[arg(short = 'n', long = "count", default_value_t = 8192)]
        count: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output point file (.ply keeps the normals).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Chamfer, Hausdorff, edge Chamfer and normal consistency of PRED
    /// against GT, or of two folders matched by relative path.
    Eval {
        pred: PathBuf,
        gt: PathBuf,
        /// Surface (and edge) samples per mesh.
        #[arg(long, default_value_t = 50_000)]
        samples: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print JSON on stdout instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Make the winding consistent and closed components outward.
    Orient {
        input: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Normalize, quantize and sample a mesh collection into training shards.
    Prepare(prepare::PrepareArgs),
}

#[derive(Subcommand)]
enum OctreeCommand {
    /// Normalize and quantize a file's vertices and encode their octree.
    Encode {
        input: PathBuf,
        /// Quantization depth (1 to 16; the grid is 2^depth per axis).
        #[arg(long, default_value_t = nexus_core::mesh::DEFAULT_DEPTH)]
        depth: u8,
        /// Print the levels as JSON (the default without -o).
        #[arg(long, conflicts_with = "output")]
        json: bool,
        /// Write the binary container instead.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Decode a container (or the JSON of `encode --json`) to cell centres.
    Decode {
        input: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
}

#[derive(Subcommand)]
enum TopologyCommand {
    /// Decode edges and faces from per-vertex embeddings and orient them.
    Decode {
        /// JSON or .npz with `positions` [V][3], `edge` [V][ce], `face` [V][cf].
        input: PathBuf,
        /// Write the mesh (.glb, .obj or .ply).
        #[arg(short, long, required_unless_present = "json")]
        output: Option<PathBuf>,
        /// Print `{"edges": [...], "faces": [...]}` on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        decoding: Decoding,
    },
    /// Encode and decode a mesh's own topology through the autoencoder;
    /// edge and face precision, recall and F1 against the mesh.
    Roundtrip {
        mesh: PathBuf,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        rule: FaceRule,
        /// Encode and decode the first K of the 8 yaw symmetries of the mesh
        /// (x and z swapped and negated) and average their edge intervals,
        /// 1 to 8; 1: the mesh as it is.
        #[arg(long, value_name = "K", default_value_t = 1)]
        symmetries: usize,
        /// Model bundle directory (default: models/nexus-tiny).
        #[arg(long)]
        bundle: Option<PathBuf>,
    },
    /// Generate faces for a mesh's quantized vertices with the topology
    /// stage of `nexus generate`; face F1 against its faces, CD and HD
    /// against the mesh.
    Generate {
        mesh: PathBuf,
        /// Which models give the topology: predictor or latent (default:
        /// the predictor where the bundle has one).
        #[arg(long, value_name = "SOURCE")]
        topology: Option<String>,
        /// Flow steps of the latent topology (default: the bundle's).
        #[arg(long)]
        steps: Option<usize>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Surface samples per mesh for CD and HD (as `nexus eval`).
        #[arg(long, default_value_t = 50_000)]
        samples: usize,
        /// Generated latents whose decoded edge intervals are averaged, 1 to
        /// 64 (default: the bundle's).
        #[arg(long, value_name = "K")]
        topology_samples: Option<usize>,
        #[arg(long)]
        json: bool,
        /// Write the generated mesh (normalized frame; .glb, .obj or .ply).
        #[arg(short, long)]
        output: Option<PathBuf>,
        #[command(flatten)]
        decoding: Decoding,
        /// Model bundle directory (default: models/nexus-tiny).
        #[arg(long)]
        bundle: Option<PathBuf>,
    },
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Generate(args) => generate::generate(&args),
        Command::Vertices(args) => generate::vertices(&args),
        Command::Info { file } => commands::info(&file),
        Command::Octree(OctreeCommand::Encode {
            input,
            depth,
            json: _,
            output,
        }) => commands::octree_encode(&input, depth, output.as_deref()),
        Command::Octree(OctreeCommand::Decode { input, output }) => {
            commands::octree_decode(&input, &output)
        }
        Command::Topology(TopologyCommand::Decode {
            input,
            output,
            json,
            decoding,
        }) => commands::topology_decode(
            &input,
            output.as_deref(),
            json,
            &decoding.rule.decode_options(),
            decoding.surface_options()?.as_ref(),
        ),
        Command::Topology(TopologyCommand::Roundtrip {
            mesh,
            json,
            rule,
            symmetries,
            bundle,
        }) => topology_models::roundtrip(
            &mesh,
            json,
            &rule.decode_options(),
            symmetries,
            bundle.as_deref(),
        ),
        Command::Topology(TopologyCommand::Generate {
            mesh,
            topology,
            steps,
            seed,
            samples,
            topology_samples,
            json,
            output,
            decoding,
            bundle,
        }) => topology_models::generate(&topology_models::GenerateArgs {
            input: &mesh,
            topology: topology
                .as_deref()
                .map(nexus_engine::TopologySource::from_name)
                .transpose()?,
            steps,
            seed,
            samples,
            topology_samples,
            json,
            output: output.as_deref(),
            decode: decoding.rule.decode_options(),
            surface: decoding.surface_options()?,
            bundle: bundle.as_deref(),
        }),
        Command::Sample {
            input,
            count,
            seed,
            output,
        } => commands::sample(&input, count, seed, &output),
        Command::Eval {
            pred,
            gt,
            samples,
            seed,
            json,
        } => eval::run(&pred, &gt, samples, seed, json),
        Command::Orient { input, output } => commands::orient(&input, &output),
        Command::Prepare(args) => prepare::run(&args),
    }
}

/// Argument errors keep the CLI's promise too: one `error:` line and exit
/// 1 (clap's own are several lines and exit 2); help and version print as
/// clap prints them.
fn parse() -> Result<Cli, ExitCode> {
    use clap::error::ErrorKind;
    match Cli::try_parse() {
        Ok(cli) => Ok(cli),
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) =>
        {
            let _ = e.print();
            Err(if e.use_stderr() {
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            })
        }
        Err(e) => {
            // clap's message up to its usage, on one line
            let text = e.render().to_string();
            let lines: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("{} (see --help)", lines.join(" "));
            Err(ExitCode::FAILURE)
        }
    }
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // the reader went away (`| head`): nothing more to say
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // `{:#}` joins the context chain into one line.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
