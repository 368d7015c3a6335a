//! The input of `nexus topology decode`: per-vertex positions and edge and
//! face embeddings, from JSON (`{"positions": [[x,y,z],...], "edge": [[...],...],
//! "face": [[...],...]}`) or from an `.npz` with the same three arrays
//! (float32 or float64, C order), for large V. Optionally also `points` and
//! `normals` ([P][3] each, in the frame of the positions): the input point
//! cloud, the surface decoding's evidence.

use std::path::Path;

use anyhow::{bail, ensure, Context, Result};

/// The most values one array may declare, checked before it is
/// decompressed (256 MiB of f32: a million vertices at width 64).
const MAX_VALUES: u64 = 1 << 26;

pub struct Embeddings {
    pub positions: Vec<[f32; 3]>,
    pub edge: Vec<f32>,
    pub edge_width: usize,
    pub face: Vec<f32>,
    pub face_width: usize,
    /// The input points and their normals, when the file has them.
    pub evidence: Option<InputPoints>,
}

/// The input point cloud of an embeddings file: one normal per point.
pub struct InputPoints {
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

/// The arrays of one file: positions, edge, face, and points with normals.
type Arrays = (Matrix, Matrix, Matrix, Option<(Matrix, Matrix)>);

fn triples(m: Matrix, name: &str, path: &Path) -> Result<Vec<[f32; 3]>> {
    let (data, width) = rows_of(m, name)?;
    ensure!(width == 3, "{}: `{name}` must be [N][3]", path.display());
    Ok(data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

pub fn read(path: &Path) -> Result<Embeddings> {
    let context = || format!("reading {}", path.display());
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let (positions, edge, face, evidence) = if is_npz {
        read_npz(path).with_context(context)?
    } else {
        let bytes = std::fs::read(path).with_context(context)?;
        read_json(&bytes).with_context(context)?
    };
    let positions = triples(positions, "positions", path).with_context(context)?;
    let v = positions.len();
    let edge = rows_of(edge, "edge").with_context(context)?;
    let face = rows_of(face, "face").with_context(context)?;
    for (name, (data, width)) in [("edge", &edge), ("face", &face)] {
        ensure!(
            data.len() / width.max(&1) == v,
            "{}: `{name}` has {} rows but `positions` has {v}",
            path.display(),
            data.len() / width.max(&1)
        );
    }
    let evidence = match evidence {
        None => None,
        Some((points, normals)) => {
            let points = triples(points, "points", path).with_context(context)?;
            let normals = triples(normals, "normals", path).with_context(context)?;
            ensure!(
                points.len() == normals.len(),
                "{}: {} points but {} normals",
                path.display(),
                points.len(),
                normals.len()
            );
            Some(InputPoints { points, normals })
        }
    };
    Ok(Embeddings {
        positions,
        edge: edge.0,
        edge_width: edge.1,
        face: face.0,
        face_width: face.1,
        evidence,
    })
}

/// A matrix as its row-major data and row width.
enum Matrix {
    Rows(Vec<Vec<f32>>),
    Flat(Vec<f32>, usize),
}

fn rows_of(m: Matrix, name: &str) -> Result<(Vec<f32>, usize)> {
    match m {
        Matrix::Flat(data, width) => Ok((data, width)),
        Matrix::Rows(rows) => {
            let width = rows.first().map_or(0, Vec::len);
            ensure!(width > 0, "`{name}` is empty");
            if let Some(i) = rows.iter().position(|r| r.len() != width) {
                bail!(
                    "`{name}` row {i} has {} values, row 0 has {width}",
                    rows[i].len()
                );
            }
            Ok((rows.concat(), width))
        }
    }
}

fn read_json(bytes: &[u8]) -> Result<Arrays> {
    #[derive(serde::Deserialize)]
    struct Input {
        positions: Vec<Vec<f32>>,
        edge: Vec<Vec<f32>>,
        face: Vec<Vec<f32>>,
        points: Option<Vec<Vec<f32>>>,
        normals: Option<Vec<Vec<f32>>>,
    }
    let input: Input = serde_json::from_slice(bytes)?;
    let evidence = match (input.points, input.normals) {
        (None, None) => None,
        (Some(p), Some(n)) => Some((Matrix::Rows(p), Matrix::Rows(n))),
        _ => bail!("`points` and `normals` go together"),
    };
    Ok((
        Matrix::Rows(input.positions),
        Matrix::Rows(input.edge),
        Matrix::Rows(input.face),
        evidence,
    ))
}

fn read_npz(path: &Path) -> Result<Arrays> {
    let mut npz = npyz::npz::NpzArchive::open(path)?;
    let names: Vec<String> = npz.array_names().map(String::from).collect();
    let mut array = |name: &str| -> Result<Matrix> {
        let npy = npz
            .by_name(name)?
            .with_context(|| format!("no array `{name}`"))?;
        let shape = npy.shape().to_vec();
        ensure!(
            shape.len() == 2 && shape[1] > 0,
            "`{name}` must be a 2-D array with columns, found shape {shape:?}"
        );
        let values = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
        ensure!(
            values.is_some_and(|n| n <= MAX_VALUES),
            "`{name}` declares shape {shape:?}, above the limit of {MAX_VALUES} values per array"
        );
        ensure!(
            matches!(npy.order(), npyz::Order::C),
            "`{name}` must be in C order (numpy's default)"
        );
        let dtype = match npy.dtype() {
            npyz::DType::Plain(ty) => ty.to_string(),
            _ => bail!("`{name}` is a structured array; a float matrix is needed"),
        };
        let data: Vec<f32> = match dtype.trim_start_matches(['<', '>', '|', '=']) {
            "f4" => npy.into_vec::<f32>()?,
            "f8" => npy
                .into_vec::<f64>()?
                .into_iter()
                .map(|x| x as f32)
                .collect(),
            other => bail!("`{name}` has dtype {other}; float32 or float64 is needed"),
        };
        Ok(Matrix::Flat(data, shape[1] as usize))
    };
    let has = |name: &str| names.iter().any(|n| n == name);
    let evidence = match (has("points"), has("normals")) {
        (false, false) => None,
        (true, true) => Some((array("points")?, array("normals")?)),
        _ => bail!("`points` and `normals` go together"),
    };
    Ok((
        array("positions")?,
        array("edge")?,
        array("face")?,
        evidence,
    ))
}
