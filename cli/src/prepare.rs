//! `nexus prepare`: meshes to training shards (layout in `docs/dataset.md`).
//!
//! Every mesh is normalized, quantized (cells in Morton order, faces
//! remapped, degenerate and duplicate faces dropped) and sampled on its
//! original surface in the same normalized frame. Meshes are processed in
//! parallel, but the output is a function of the input alone: results are
//! put back in input order and each mesh's sampling seed comes from its id,
//! so the bytes do not depend on `--threads`.
//!
//! A mesh that cannot be read, has no faces after quantization, has more
//! than `--max-faces` faces or cannot be sampled goes to `skipped.jsonl` and
//! is reported on stderr; it never stops the run. Bad arguments, a missing
//! or empty DATA_DIR and a malformed `manifest.jsonl` are errors.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use nexus_core::mesh::{check_depth, dequantize_point, quantize_mesh};
use nexus_core::rng::Rng;
use nexus_core::sample::sample_surface;
use nexus_engine::bundle::sha256_hex;
use safetensors::tensor::{Dtype, View};
use serde::Serialize;
use sha2::{Digest, Sha256};

/// Which split to keep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SplitFilter {
    Train,
    Val,
    All,
}

#[derive(clap::Args)]
pub struct PrepareArgs {
    /// A folder of meshes (searched recursively), or a dataset folder with
    /// `manifest.jsonl` and `meshes/`.
    data_dir: PathBuf,
    /// Output folder (created if needed).
    #[arg(short, long)]
    output: PathBuf,
    /// Quantization depth (1 to 16; the grid is 2^depth per axis).
    #[arg(long, default_value_t = nexus_core::mesh::DEFAULT_DEPTH)]
    depth: u8,
    /// Skip meshes with more faces than this after quantization.
    #[arg(long)]
    max_faces: Option<usize>,
    /// Surface points (with normals) per mesh.
    #[arg(long, default_value_t = 8192)]
    points: usize,
    /// Process only the meshes whose index is K modulo N (`K/N`).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Meshes per output file.
    #[arg(long, default_value_t = 256)]
    meshes_per_shard: usize,
    /// Keep one split (a plain folder: the split its meshes are given).
    #[arg(long, value_enum, default_value_t = SplitFilter::All)]
    split: SplitFilter,
    /// Base seed of the per-mesh sampling seeds.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: the available parallelism).
    #[arg(long)]
    threads: Option<usize>,
    /// Keep only the first N meshes after the split filter.
    #[arg(long)]
    limit: Option<usize>,
}

/// `--shard K/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Shard {
    k: usize,
    n: usize,
}

fn parse_shard(text: &str) -> Result<Shard> {
    let parsed = text
        .split_once('/')
        .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
    let Some((k, n)) = parsed else {
        bail!("--shard {text:?} is not K/N (for example 0/4)");
    };
    ensure!(n > 0, "--shard {text:?}: N must be at least 1");
    ensure!(k < n, "--shard {text:?}: K must be below N");
    Ok(Shard { k, n })
}

/// One mesh to process.
struct Item {
    path: PathBuf,
    /// Path relative to DATA_DIR, with `/` separators.
    source: String,
    id: String,
    split: String,
}

/// The id: the path under the mesh root without its extension.
fn mesh_id(relative: &str) -> String {
    match relative.rsplit_once('.') {
        Some((stem, ext)) if !stem.is_empty() && !ext.contains('/') => stem.to_string(),
        _ => relative.to_string(),
    }
}

/// The meshes of a dataset folder, through its `manifest.jsonl`.
fn manifest_items(data_dir: &Path, manifest: &Path) -> Result<Vec<Item>> {
    #[derive(serde::Deserialize)]
    struct Row {
        file: String,
        split: String,
    }
    let text = std::fs::read_to_string(manifest)
        .with_context(|| format!("reading {}", manifest.display()))?;
    let mut items = Vec::new();
    for (line, row) in text.lines().enumerate() {
        if row.trim().is_empty() {
            continue;
        }
        let row: Row = serde_json::from_str(row)
            .with_context(|| format!("{} line {}", manifest.display(), line + 1))?;
        // A row names a file inside `meshes/` only: no `../`, no link out.
        let path = nexus_formats::contained_path(&data_dir.join("meshes"), &row.file)
            .with_context(|| format!("{} line {}", manifest.display(), line + 1))?;
        items.push(Item {
            path,
            source: format!("meshes/{}", row.file),
            id: mesh_id(&row.file),
            split: row.split,
        });
    }
    Ok(items)
}

/// Every mesh file under `dir`, sorted by relative path.
fn folder_items(data_dir: &Path, split: SplitFilter) -> Result<Vec<Item>> {
    let files = crate::files::mesh_files_under(data_dir)?;
    let split = match split {
        SplitFilter::Val => "val",
        SplitFilter::Train | SplitFilter::All => "train",
    };
    Ok(files
        .into_iter()
        .map(|(source, path)| Item {
            path,
            id: mesh_id(&source),
            source,
            split: split.to_string(),
        })
        .collect())
}

/// The sampling seed of one mesh: the first 8 bytes (little endian) of
/// `sha256("{seed}/{id}")`, so a mesh gets the same points whatever the
/// filters, limits and shards around it.
fn mesh_seed(seed: u64, id: &str) -> u64 {
    let digest = Sha256::digest(format!("{seed}/{id}").as_bytes());
    let mut first = [0u8; 8];
    first.copy_from_slice(&digest[..8]);
    u64::from_le_bytes(first)
}

/// A processed mesh.
struct Prepared {
    sha256: String,
    cells: Vec<[u32; 3]>,
    faces: Vec<[u32; 3]>,
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    source_vertices: usize,
    source_faces: usize,
}

/// Why a mesh was skipped: a short kind for the summary and the detail.
struct Skip {
    kind: &'static str,
    detail: String,
}

impl Skip {
    fn new(kind: &'static str, detail: impl std::fmt::Display) -> Skip {
        Skip {
            kind,
            detail: detail.to_string(),
        }
    }
}

struct Settings {
    depth: u8,
    points: usize,
    max_faces: Option<usize>,
    seed: u64,
}

fn prepare_mesh(item: &Item, s: &Settings) -> Result<Prepared, Skip> {
    let bytes = std::fs::read(&item.path).map_err(|e| Skip::new("unreadable", e))?;
    let sha256 = sha256_hex(&bytes);
    drop(bytes);
    let mesh = nexus_formats::read_mesh_file(&item.path)
        .map_err(|e| Skip::new("unreadable", e))?
        .into_mesh();
    mesh.validate().map_err(|e| Skip::new("invalid", e))?;
    let (normalized, _) = mesh.normalized().map_err(|e| Skip::new("invalid", e))?;
    let quantized = quantize_mesh(&normalized, s.depth).map_err(|e| Skip::new("invalid", e))?;
    if quantized.faces.is_empty() {
        return Err(Skip::new(
            "no faces",
            format!(
                "no faces after quantization at depth {} ({} source faces)",
                s.depth,
                mesh.faces.len()
            ),
        ));
    }
    if let Some(max) = s.max_faces {
        if quantized.faces.len() > max {
            return Err(Skip::new(
                "too many faces",
                format!(
                    "{} faces after quantization, more than --max-faces {max}",
                    quantized.faces.len()
                ),
            ));
        }
    }
    let mut rng = Rng::new(mesh_seed(s.seed, &item.id));
    let samples = sample_surface(&normalized, s.points, &mut rng)
        .map_err(|e| Skip::new("unsampleable", e))?;
    Ok(Prepared {
        sha256,
        cells: quantized.cells,
        faces: quantized.faces,
        points: samples.points,
        normals: samples.normals,
        source_vertices: mesh.positions.len(),
        source_faces: mesh.faces.len(),
    })
}

/// A tensor owned as little-endian bytes.
struct Tensor {
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

impl View for &Tensor {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        std::borrow::Cow::Borrowed(&self.data)
    }
    fn data_len(&self) -> usize {
        self.data.len()
    }
}

/// A `[rows, 3]` tensor from the rows of several meshes, one after another.
fn rows_tensor<T: Copy, const W: usize>(
    dtype: Dtype,
    parts: &[&[[T; 3]]],
    to_le: impl Fn(T) -> [u8; W],
) -> Tensor {
    let rows: usize = parts.iter().map(|p| p.len()).sum();
    let mut data = Vec::with_capacity(rows * 3 * W);
    for row in parts.iter().flat_map(|p| p.iter()) {
        for &x in row {
            data.extend_from_slice(&to_le(x));
        }
    }
    Tensor {
        dtype,
        shape: vec![rows, 3],
        data,
    }
}

/// Cells are below 2^16, and local face indices below the vertex count,
/// which the readers cap at 2^26: both fit an i32.
fn i32_le(x: u32) -> [u8; 4] {
    (x as i32).to_le_bytes()
}

fn offsets_tensor(counts: impl Iterator<Item = usize>) -> Tensor {
    let mut data = Vec::new();
    let mut total = 0i64;
    data.extend(total.to_le_bytes());
    let mut len = 1;
    for c in counts {
        total += c as i64;
        data.extend(total.to_le_bytes());
        len += 1;
    }
    Tensor {
        dtype: Dtype::I64,
        shape: vec![len],
        data,
    }
}

/// The safetensors crate keeps the metadata in a `std` `HashMap`, whose
/// iteration order changes from process to process. Rewriting the header
/// JSON with sorted keys (same bytes, permuted, so the same length) makes
/// the file a function of its content. Readers order tensors by offset, not
/// by their place in the header.
fn canonical_header(mut bytes: Vec<u8>) -> Result<Vec<u8>> {
    let n = u64::from_le_bytes(bytes[..8].try_into()?) as usize;
    let header: BTreeMap<String, serde_json::Value> = serde_json::from_slice(&bytes[8..8 + n])?;
    let header: BTreeMap<String, serde_json::Value> = header
        .into_iter()
        .map(|(k, v)| {
            // Nested metadata: sort its keys too.
            let v = match v {
                serde_json::Value::Object(map) => serde_json::to_value(
                    map.into_iter()
                        .collect::<BTreeMap<String, serde_json::Value>>(),
                )?,
                v => v,
            };
            Ok((k, v))
        })
        .collect::<Result<_>>()?;
    let mut text = serde_json::to_vec(&header)?;
    ensure!(text.len() <= n, "safetensors header grew when sorted");
    text.resize(n, b' ');
    bytes[8..8 + n].copy_from_slice(&text);
    Ok(bytes)
}

/// The bytes of one shard file.
fn shard_bytes(meshes: &[(&Item, &Prepared)], depth: u8, points: usize) -> Result<Vec<u8>> {
    let cells: Vec<&[[u32; 3]]> = meshes.iter().map(|(_, p)| &p.cells[..]).collect();
    let faces: Vec<&[[u32; 3]]> = meshes.iter().map(|(_, p)| &p.faces[..]).collect();
    let centres: Vec<[f32; 3]> = cells
        .iter()
        .flat_map(|c| c.iter().map(|&q| dequantize_point(q, depth)))
        .collect();
    let samples = |f: fn(&Prepared) -> &[[f32; 3]]| {
        let parts: Vec<&[[f32; 3]]> = meshes.iter().map(|(_, p)| f(p)).collect();
        let mut t = rows_tensor(Dtype::F32, &parts, f32::to_le_bytes);
        t.shape = vec![meshes.len(), points, 3];
        t
    };
    let tensors = [
        ("cells", rows_tensor(Dtype::I32, &cells, i32_le)),
        (
            "positions",
            rows_tensor(Dtype::F32, &[&centres[..]], f32::to_le_bytes),
        ),
        ("faces", rows_tensor(Dtype::I32, &faces, i32_le)),
        (
            "vertex_offsets",
            offsets_tensor(meshes.iter().map(|(_, p)| p.cells.len())),
        ),
        (
            "face_offsets",
            offsets_tensor(meshes.iter().map(|(_, p)| p.faces.len())),
        ),
        ("points", samples(|p| &p.points)),
        ("normals", samples(|p| &p.normals)),
    ];
    let ids: Vec<&str> = meshes.iter().map(|(item, _)| item.id.as_str()).collect();
    let metadata = HashMap::from([
        ("format".to_string(), "nexus-shard-v1".to_string()),
        ("depth".to_string(), depth.to_string()),
        ("points".to_string(), points.to_string()),
        ("ids".to_string(), serde_json::to_string(&ids)?),
    ]);
    let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (*n, t)), Some(metadata))?;
    canonical_header(bytes)
}

#[derive(Serialize)]
struct ManifestRow<'a> {
    id: &'a str,
    source: &'a str,
    sha256: &'a str,
    split: &'a str,
    shard: &'a str,
    index: usize,
    vertices: usize,
    faces: usize,
    source_vertices: usize,
    source_faces: usize,
}

#[derive(Serialize)]
struct SkippedRow<'a> {
    source: &'a str,
    reason: &'a str,
}

/// The meshes of a split waiting for a full shard, and the next shard number.
type Pending<'a> = (Vec<(&'a Item, Prepared)>, usize);

/// Output state: per-split pending meshes and everything written so far.
struct Writer<'a> {
    out: &'a Path,
    suffix: String,
    depth: u8,
    points: usize,
    per_shard: usize,
    pending: BTreeMap<String, Pending<'a>>,
    shards: BTreeMap<String, String>,
    manifest: String,
    meshes: BTreeMap<String, usize>,
    vertices: usize,
    faces: usize,
}

impl<'a> Writer<'a> {
    fn push(&mut self, item: &'a Item, prepared: Prepared) -> Result<()> {
        let entry = self.pending.entry(item.split.clone()).or_default();
        entry.0.push((item, prepared));
        if entry.0.len() >= self.per_shard {
            self.flush(&item.split)?;
        }
        Ok(())
    }

    fn flush(&mut self, split: &str) -> Result<()> {
        let Some((pending, number)) = self.pending.get_mut(split) else {
            return Ok(());
        };
        if pending.is_empty() {
            return Ok(());
        }
        let meshes = std::mem::take(pending);
        let name = format!("{split}-{}{:05}.safetensors", self.suffix, number);
        *number += 1;
        let refs: Vec<(&Item, &Prepared)> = meshes.iter().map(|(i, p)| (*i, p)).collect();
        let bytes = shard_bytes(&refs, self.depth, self.points)?;
        let path = self.out.join(&name);
        std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        self.shards.insert(name.clone(), sha256_hex(&bytes));
        for (index, (item, p)) in meshes.iter().enumerate() {
            let row = ManifestRow {
                id: &item.id,
                source: &item.source,
                sha256: &p.sha256,
                split: &item.split,
                shard: &name,
                index,
                vertices: p.cells.len(),
                faces: p.faces.len(),
                source_vertices: p.source_vertices,
                source_faces: p.source_faces,
            };
            self.manifest.push_str(&serde_json::to_string(&row)?);
            self.manifest.push('\n');
            *self.meshes.entry(item.split.clone()).or_default() += 1;
            self.vertices += p.cells.len();
            self.faces += p.faces.len();
        }
        Ok(())
    }
}

fn collect_items(args: &PrepareArgs) -> Result<Vec<Item>> {
    let dir = &args.data_dir;
    ensure!(dir.is_dir(), "{} is not a folder", dir.display());
    let manifest = dir.join("manifest.jsonl");
    let mut items = if manifest.is_file() {
        manifest_items(dir, &manifest)?
    } else {
        folder_items(dir, args.split)?
    };
    match args.split {
        SplitFilter::All => {}
        SplitFilter::Train => items.retain(|i| i.split == "train"),
        SplitFilter::Val => items.retain(|i| i.split == "val"),
    }
    if let Some(limit) = args.limit {
        items.truncate(limit);
    }
    ensure!(!items.is_empty(), "no meshes found in {}", dir.display());
    Ok(items)
}

/// Most surface points per mesh in a shard (each is 24 bytes, per mesh).
pub const MAX_PREPARE_POINTS: usize = 1 << 20;

pub fn run(args: &PrepareArgs) -> Result<()> {
    let start = Instant::now();
    check_depth(args.depth).context("--depth")?;
    ensure!(
        args.meshes_per_shard > 0,
        "--meshes-per-shard must be at least 1"
    );
    // a shard without points trains nothing; more than a generation takes is no use
    ensure!(
        (1..=MAX_PREPARE_POINTS).contains(&args.points),
        "--points {} is outside 1..={MAX_PREPARE_POINTS}",
        args.points
    );
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let threads = match args.threads {
        Some(0) => bail!("--threads must be at least 1"),
        Some(t) => t,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut items = collect_items(args)?;
    if let Some(Shard { k, n }) = shard {
        items = items
            .into_iter()
            .enumerate()
            .filter(|(i, _)| i % n == k)
            .map(|(_, item)| item)
            .collect();
        ensure!(
            !items.is_empty(),
            "no meshes in shard {k}/{n} of {}",
            args.data_dir.display()
        );
    }
    let out = &args.output;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let suffix = shard.map_or(String::new(), |s| format!("k{}of{}-", s.k, s.n));
    let settings = Settings {
        depth: args.depth,
        points: args.points,
        max_faces: args.max_faces,
        seed: args.seed,
    };

    let bar = ProgressBar::new(items.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} meshes {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut writer = Writer {
        out,
        suffix: suffix.clone(),
        depth: args.depth,
        points: args.points,
        per_shard: args.meshes_per_shard,
        pending: BTreeMap::new(),
        shards: BTreeMap::new(),
        manifest: String::new(),
        meshes: BTreeMap::new(),
        vertices: 0,
        faces: 0,
    };
    // Blocks of items are processed in parallel while a writer thread
    // consumes the previous block in order, so shard writing overlaps the
    // meshing and memory stays bounded by two blocks plus the pending shards.
    let block = (threads * 16).max(64);
    let (send, receive) = std::sync::mpsc::sync_channel::<Vec<Result<Prepared, Skip>>>(1);
    let items = &items;
    let (writer, skipped, skip_kinds) = std::thread::scope(|scope| {
        let bar = &bar;
        let consumer = scope.spawn(move || -> Result<_> {
            let mut skipped = String::new();
            let mut skip_kinds: BTreeMap<&str, usize> = BTreeMap::new();
            for (chunk, results) in items.chunks(block).zip(receive) {
                for (item, result) in chunk.iter().zip(results) {
                    match result {
                        Ok(prepared) => writer.push(item, prepared)?,
                        Err(skip) => {
                            bar.suspend(|| eprintln!("skipped {}: {}", item.source, skip.detail));
                            *skip_kinds.entry(skip.kind).or_default() += 1;
                            skipped.push_str(&serde_json::to_string(&SkippedRow {
                                source: &item.source,
                                reason: &skip.detail,
                            })?);
                            skipped.push('\n');
                        }
                    }
                }
            }
            let splits: Vec<String> = writer.pending.keys().cloned().collect();
            for split in splits {
                writer.flush(&split)?;
            }
            Ok((writer, skipped, skip_kinds))
        });
        for chunk in items.chunks(block) {
            // A send fails only when the writer stopped on an error, which
            // `join` reports.
            if send.send(process(chunk, &settings, threads, bar)).is_err() {
                break;
            }
        }
        drop(send);
        consumer
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the shard writer panicked")))
    })?;
    bar.finish_and_clear();

    let tag = shard.map_or(String::new(), |s| format!("-k{}of{}", s.k, s.n));
    let write = |name: String, text: &str| -> Result<String> {
        let path = out.join(&name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        Ok(sha256_hex(text.as_bytes()))
    };
    let manifest_sha256 = write(format!("manifest{tag}.jsonl"), &writer.manifest)?;
    write(format!("skipped{tag}.jsonl"), &skipped)?;
    let skipped_count: usize = skip_kinds.values().sum();
    let written: usize = writer.meshes.values().sum();
    let dataset = serde_json::json!({
        "format": "nexus-dataset-v1",
        "depth": args.depth,
        "points": args.points,
        "max_faces": args.max_faces,
        "seed": args.seed,
        "shard": shard.map(|s| format!("{}/{}", s.k, s.n)),
        "data_dir": args.data_dir.display().to_string(),
        "meshes": written,
        "skipped": skipped_count,
        "shards": writer.shards,
        "manifest_sha256": manifest_sha256,
    });
    write(
        format!("dataset{tag}.json"),
        &(serde_json::to_string_pretty(&dataset)? + "\n"),
    )?;

    let per_split: Vec<String> = writer
        .meshes
        .iter()
        .map(|(s, n)| format!("{s} {n}"))
        .collect();
    let kinds: Vec<String> = skip_kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
    eprintln!(
        "prepared {written} meshes ({}) in {} shards, {} vertices, {} faces; skipped {skipped_count}{}; {:.1} s -> {}",
        if per_split.is_empty() { "none".to_string() } else { per_split.join(", ") },
        writer.shards.len(),
        writer.vertices,
        writer.faces,
        if kinds.is_empty() { String::new() } else { format!(" ({})", kinds.join(", ")) },
        start.elapsed().as_secs_f64(),
        out.display(),
    );
    Ok(())
}

/// Prepares `items` on `threads` workers; results in input order.
fn process(
    items: &[Item],
    settings: &Settings,
    threads: usize,
    bar: &ProgressBar,
) -> Vec<Result<Prepared, Skip>> {
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Result<Prepared, Skip>>>> =
        items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads.min(items.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let result = prepare_mesh(item, settings);
                if let Ok(mut slot) = slots[i].lock() {
                    *slot = Some(result);
                }
                bar.inc(1);
            });
        }
    });
    slots
        .into_iter()
        .map(|slot| {
            slot.into_inner()
                .ok()
                .flatten()
                .unwrap_or_else(|| Err(Skip::new("internal", "worker failed")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_syntax() {
        assert_eq!(parse_shard("1/4").unwrap(), Shard { k: 1, n: 4 });
        for bad in ["4/4", "0/0", "1", "a/2", "1/b", "-1/2", ""] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn ids_drop_the_extension_only() {
        assert_eq!(mesh_id("val/a/Match.ply"), "val/a/Match");
        assert_eq!(mesh_id("a.b/c"), "a.b/c");
        assert_eq!(mesh_id("x.tar.obj"), "x.tar");
    }

    #[test]
    fn seed_is_sha256_prefix() {
        // Python: int.from_bytes(hashlib.sha256(b"0/a").digest()[:8], "little")
        assert_eq!(mesh_seed(0, "a"), 9_900_254_242_217_337_299);
        assert_ne!(mesh_seed(0, "a"), mesh_seed(1, "a"));
    }
}
