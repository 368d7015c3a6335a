//! The single-file commands.

use std::path::Path;

use anyhow::{bail, Context, Result};
use nexus_core::{
    mesh::{self, mesh_info, quantize_mesh, MeshInfo},
    octree::{encode_octree, Octree},
    orient::orient_faces,
    sample::sample_surface,
    surface::{Evidence, SurfaceOptions},
    topology::{decode_surface, decode_topology, DecodeOptions},
    Mesh, Rng,
};
use nexus_formats::MeshData;
use serde_json::json;

use crate::{embeddings, files};

pub fn info_json(info: &MeshInfo, normals: bool) -> serde_json::Value {
    json!({
        "vertices": info.vertices,
        "faces": info.faces,
        "edges": info.edges,
        "components": info.components,
        "isolated_vertices": info.isolated_vertices,
        "boundary_edges": info.boundary_edges,
        "non_manifold_edges": info.non_manifold_edges,
        "manifold": info.manifold,
        "watertight": info.watertight,
        "consistently_oriented": info.consistently_oriented,
        "normals": normals,
        "bbox": info.bounds.map(|b| json!({"min": b.min, "max": b.max})),
    })
}

pub fn info(path: &Path) -> Result<()> {
    let data = files::read(path)?;
    let normals = data.normals.is_some();
    let mesh = data.into_mesh();
    mesh.validate()
        .with_context(|| format!("reading {}", path.display()))?;
    out!(
        "{}",
        serde_json::to_string_pretty(&info_json(&mesh_info(&mesh), normals))?
    );
    Ok(())
}

/// The octree of a file's vertices, normalized and quantized at `depth`.
fn octree_of_file(path: &Path, depth: u8) -> Result<Octree> {
    mesh::check_depth(depth)?;
    let points = Mesh {
        positions: files::read_mesh(path)?.positions,
        faces: Vec::new(),
    };
    let (normalized, _) = points.normalized()?;
    let quantized = quantize_mesh(&normalized, depth)?;
    Ok(encode_octree(&quantized.cells, depth)?)
}

pub fn octree_encode(input: &Path, depth: u8, output: Option<&Path>) -> Result<()> {
    let octree = octree_of_file(input, depth)?;
    match output {
        Some(out) => {
            let bytes = octree.to_bytes();
            std::fs::write(out, &bytes).with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "{} vertices, depth {}, {} bytes -> {}",
                octree.vertex_count(),
                depth,
                bytes.len(),
                out.display()
            );
        }
        None => out!(
            "{}",
            json!({"depth": depth, "vertices": octree.vertex_count(), "levels": octree.levels})
        ),
    }
    Ok(())
}

/// Reads a container, or the JSON that `octree encode --json` prints.
fn read_octree(path: &Path) -> Result<Octree> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let context = || format!("reading {}", path.display());
    if bytes.first() == Some(&b'{') {
        #[derive(serde::Deserialize)]
        struct OctreeJson {
            depth: u8,
            levels: Vec<Vec<u8>>,
        }
        let parsed: OctreeJson = serde_json::from_slice(&bytes).with_context(context)?;
        let octree = Octree {
            depth: parsed.depth,
            levels: parsed.levels,
        };
        octree.validate().with_context(context)?;
        Ok(octree)
    } else {
        Octree::from_bytes(&bytes).with_context(context)
    }
}

pub fn octree_decode(input: &Path, output: &Path) -> Result<()> {
    files::check_output(output)?;
    let octree = read_octree(input)?;
    let cells = octree.decode()?;
    let positions: Vec<[f32; 3]> = cells
        .iter()
        .map(|&q| mesh::dequantize_point(q, octree.depth))
        .collect();
    let count = positions.len();
    files::write(
        output,
        &MeshData {
            positions,
            normals: None,
            faces: Vec::new(),
        },
    )?;
    eprintln!("{count} cell centres -> {}", output.display());
    Ok(())
}

pub fn topology_decode(
    input: &Path,
    output: Option<&Path>,
    json: bool,
    opts: &DecodeOptions,
    surface: Option<&SurfaceOptions>,
) -> Result<()> {
    if let Some(out) = output {
        files::check_output(out)?;
    }
    let e = embeddings::read(input)?;
    // the file's input points, if any, as `generate` reads its own
    let evidence = match (&e.evidence, surface) {
        (Some(input), Some(s)) if s.evidence_scale > 0.0 => Some(
            Evidence::new(&input.points, &input.normals)
                .context("the points of the embeddings file")?,
        ),
        _ => None,
    };
    let topology = match surface {
        None => decode_topology(&e.edge, e.edge_width, &e.face, e.face_width, opts),
        Some(s) => decode_surface(
            &e.edge,
            e.edge_width,
            &e.face,
            e.face_width,
            &e.positions,
            opts,
            s,
            evidence.as_ref(),
            &mut || true,
        ),
    }
    .with_context(|| format!("decoding {}", input.display()))?;
    let mut faces = topology.faces;
    orient_faces(&e.positions, &mut faces)?;
    if json {
        out!("{}", json!({"edges": topology.edges, "faces": faces}));
    }
    let summary = format!(
        "{} vertices: {} edges, {} faces",
        e.positions.len(),
        topology.edges.len(),
        faces.len()
    );
    if let Some(out) = output {
        files::write(
            out,
            &files::mesh_data(Mesh {
                positions: e.positions,
                faces,
            }),
        )?;
    }
    eprintln!("{summary}");
    Ok(())
}

pub fn sample(input: &Path, count: usize, seed: u64, output: &Path) -> Result<()> {
    files::check_output(output)?;
    let limit = nexus_engine::points::MAX_POINTS;
    if !(1..=limit).contains(&count) {
        bail!("--count {count} is outside 1..={limit} points");
    }
    let mesh = files::read_surface(input)?;
    let samples = sample_surface(&mesh, count, &mut Rng::new(seed))
        .with_context(|| format!("sampling {}", input.display()))?;
    let written = samples.points.len();
    files::write(
        output,
        &MeshData {
            positions: samples.points,
            normals: Some(samples.normals),
            faces: Vec::new(),
        },
    )?;
    eprintln!("{written} points with normals -> {}", output.display());
    Ok(())
}

pub fn orient(input: &Path, output: &Path) -> Result<()> {
    files::check_output(output)?;
    let mut mesh = files::read_surface(input)?;
    let stats = orient_faces(&mesh.positions, &mut mesh.faces)?;
    files::write(output, &files::mesh_data(mesh))?;
    eprintln!(
        "{} components ({} closed, {} non-orientable), {} faces flipped, {} non-manifold edges -> {}",
        stats.components,
        stats.closed_components,
        stats.non_orientable_components,
        stats.flipped_faces,
        stats.non_manifold_edges,
        output.display()
    );
    Ok(())
}
