//! `nexus eval`: one pair of meshes, or two folders matched by relative path.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use nexus_core::metrics::{evaluate_meshes, EvalOptions, EvalReport, MAX_EVAL_SAMPLES};
use serde_json::{json, Value};

use crate::files;

fn report_json(r: &EvalReport, verts: usize, faces: usize) -> Value {
    json!({"cd": r.cd, "hd": r.hd, "ecd": r.ecd, "nc": r.nc, "verts": verts, "faces": faces})
}

fn evaluate_pair(pred: &Path, gt: &Path, options: &EvalOptions) -> Result<Value> {
    let p = files::read_surface(pred)?;
    let g = files::read_surface(gt)?;
    let report = evaluate_meshes(&p, &g, options)
        .with_context(|| format!("evaluating {} against {}", pred.display(), gt.display()))?;
    Ok(report_json(&report, p.positions.len(), p.faces.len()))
}

/// Mesh files under `root`, keyed by relative path without extension.
fn mesh_files(root: &Path) -> Result<BTreeMap<PathBuf, PathBuf>> {
    Ok(crate::files::mesh_files_under(root)?
        .into_iter()
        .map(|(relative, path)| (PathBuf::from(relative).with_extension(""), path))
        .collect())
}

pub fn run(pred: &Path, gt: &Path, samples: usize, seed: u64, json_out: bool) -> Result<()> {
    if !(1..=MAX_EVAL_SAMPLES).contains(&samples) {
        bail!("--samples must be from 1 to {MAX_EVAL_SAMPLES}, not {samples}");
    }
    let options = EvalOptions { samples, seed };
    match (pred.is_dir(), gt.is_dir()) {
        (false, false) => {
            let row = evaluate_pair(pred, gt, &options)?;
            if json_out {
                out!("{row}");
            } else {
                for key in ["cd", "hd", "ecd", "nc", "verts", "faces"] {
                    out!("{key:>6}: {}", row[key]);
                }
            }
            Ok(())
        }
        (true, true) => run_set(pred, gt, &options, json_out),
        _ => bail!("PRED and GT must both be files or both be folders"),
    }
}

fn run_set(pred: &Path, gt: &Path, options: &EvalOptions, json_out: bool) -> Result<()> {
    let preds = mesh_files(pred)?;
    let gts = mesh_files(gt)?;
    if preds.is_empty() {
        bail!("{} holds no mesh files", pred.display());
    }
    let bar = ProgressBar::new(preds.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed} < {eta}]")
            .expect("a valid template"),
    );
    let mut rows = Vec::new();
    for (key, pred_path) in &preds {
        bar.set_message(key.display().to_string());
        let row = match gts.get(key) {
            None => Err(anyhow::anyhow!("no ground truth for {}", key.display())),
            Some(gt_path) => evaluate_pair(pred_path, gt_path, options),
        };
        let mut row = row.unwrap_or_else(|e| json!({"error": format!("{e:#}")}));
        row["path"] = json!(key.display().to_string());
        rows.push(row);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let ok: Vec<&Value> = rows.iter().filter(|r| r.get("error").is_none()).collect();
    // over the meshes where the metric is defined (NC is null for a triangle soup)
    let mean = |k: &str| {
        let values: Vec<f64> = ok.iter().filter_map(|r| r[k].as_f64()).collect();
        if values.is_empty() {
            f64::NAN
        } else {
            values.iter().sum::<f64>() / values.len() as f64
        }
    };
    let keys = ["cd", "hd", "ecd", "nc", "verts", "faces"];
    let means: serde_json::Map<String, Value> = keys
        .iter()
        .map(|&k| (k.to_string(), json!(mean(k))))
        .collect();
    let failures = rows.len() - ok.len();
    if json_out {
        out!(
            "{}",
            json!({"count": ok.len(), "failures": failures, "mean": means, "meshes": rows})
        );
    } else {
        out!("| mesh | CD | HD | ECD | NC | #V | #F |");
        out!("|---|---|---|---|---|---|---|");
        for r in &rows {
            match r.get("error") {
                Some(e) => out!(
                    "| {} | failed: {} |||||",
                    r["path"].as_str().unwrap_or(""),
                    e
                ),
                None => out!(
                    "| {} | {:.5} | {:.5} | {:.5} | {} | {} | {} |",
                    r["path"].as_str().unwrap_or(""),
                    r["cd"].as_f64().unwrap_or(f64::NAN),
                    r["hd"].as_f64().unwrap_or(f64::NAN),
                    r["ecd"].as_f64().unwrap_or(f64::NAN),
                    r["nc"]
                        .as_f64()
                        .map_or_else(|| "-".to_string(), |nc| format!("{nc:.5}")),
                    r["verts"],
                    r["faces"]
                ),
            }
        }
        out!(
            "| **mean** ({} ok, {failures} failed) | {:.5} | {:.5} | {:.5} | {:.5} | {:.1} | {:.1} |",
            ok.len(),
            mean("cd"),
            mean("hd"),
            mean("ecd"),
            mean("nc"),
            mean("verts"),
            mean("faces")
        );
    }
    Ok(())
}
