//! The vertex models of the shipped generation bundle (`models/nexus-tiny`,
//! trained and exported by `training/nexus_training/vertex/export.py`) run
//! by real tract against their PyTorch reference files.
//!
//! Each model has two reference files at different sizes (`*.io.npz` and
//! `*.io2.npz`: the condition encoder at (P, M) and (P/2, M/2), the vertex
//! denoiser at two levels with different token counts), so one optimized
//! plan must serve both dynamic sizes.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{read_npz, Array};

use nexus_core::occupancy::Selection;
use nexus_engine::bundle::{sha256_hex, MANIFEST_FILE};
use nexus_engine::{Bundle, ModelKind, OnnxModel};

const TOLERANCE: f32 = 1e-4;
const CONDITION_ENCODER: &str = ModelKind::ConditionEncoder.name();
const VERTEX_DENOISER: &str = ModelKind::VertexDenoiser.name();
/// What a browser loads for a default generation (the manifest and the
/// topology predictor, `generationModels` in the npm package) must stay small.
const MAX_GENERATION_BYTES: u64 = 4_000_000;
/// The manifest and every model file: the vertex and latent topology models
/// load only when an option asks for them.
const MAX_BUNDLE_BYTES: u64 = 12_500_000;
/// The reference input/output files (tests only, never loaded by a page).
const MAX_REFERENCE_BYTES: u64 = 1_000_000;

fn bundle_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny")
}

fn bundle() -> &'static Bundle {
    static BUNDLE: OnceLock<Bundle> = OnceLock::new();
    BUNDLE.get_or_init(|| {
        let dir = bundle_dir();
        assert!(
            dir.join(MANIFEST_FILE).is_file(),
            "the generation bundle is missing: {}",
            dir.display()
        );
        Bundle::from_dir(&dir).unwrap()
    })
}

/// Runs `model` on the inputs of `path` and compares every output within
/// `TOLERANCE * (1 + |reference|)`; returns the reference arrays.
fn compare_with_reference(model: &OnnxModel, path: &Path) -> BTreeMap<String, Array> {
    let io = read_npz(path);
    let inputs = model
        .inputs()
        .iter()
        .map(|s| {
            let a = io
                .get(&s.name)
                .unwrap_or_else(|| panic!("{}: no input {}", path.display(), s.name));
            (s.name.as_str(), a.tensor())
        })
        .collect();
    let out = model.run(inputs).unwrap();
    assert_eq!(out.len(), model.outputs().len());
    for (spec, t) in model.outputs().iter().zip(&out) {
        let want = &io[&spec.name];
        assert_eq!(t.shape(), want.shape(), "{} {}", model.name(), spec.name);
        let got = t.to_plain_array_view::<f32>().unwrap();
        for (i, (g, w)) in got.iter().zip(want.f32s()).enumerate() {
            assert!(
                (g - w).abs() <= TOLERANCE * (1.0 + w.abs()),
                "{}: {} [{i}] = {g}, PyTorch {w}",
                path.display(),
                spec.name
            );
        }
    }
    io
}

/// Both reference files through one plan; returns each file's arrays.
fn check_two_sizes(name: &str) -> [BTreeMap<String, Array>; 2] {
    let model = bundle().model(name).unwrap();
    ["io", "io2"].map(|suffix| {
        compare_with_reference(&model, &bundle_dir().join(format!("{name}.{suffix}.npz")))
    })
}

fn dim(name: &str) -> usize {
    let dims = &bundle().manifest().dims;
    match name {
        "points" => dims.points,
        "condition_tokens" => dims.condition_tokens,
        "condition_width" => dims.condition_width,
        _ => None,
    }
    .unwrap_or_else(|| panic!("the bundle has no dims.{name}"))
}

#[test]
fn condition_encoder_matches_pytorch_at_two_sizes() {
    let [a, b] = check_two_sizes(CONDITION_ENCODER);
    let (p, m, c) = (
        dim("points"),
        dim("condition_tokens"),
        dim("condition_width"),
    );
    // the first file is at the bundle's default sizes, the second at other ones
    assert_eq!(a["points"].shape(), [p, 6]);
    assert_eq!(a["queries"].shape(), [m, 6]);
    assert_eq!(a["condition"].shape(), [m, c]);
    assert_ne!(b["points"].shape()[0], p);
    assert_ne!(b["condition"].shape()[0], m);
}

#[test]
fn vertex_denoiser_matches_pytorch_at_two_levels() {
    let [a, b] = check_two_sizes(VERTEX_DENOISER);
    let depth = bundle().manifest().dims.depth as i64;
    for io in [&a, &b] {
        let Array::I64(shape, level) = &io["level"] else {
            panic!("level is not int64")
        };
        assert_eq!(shape, &[1]);
        assert!((1..=depth).contains(&level[0]), "level {}", level[0]);
        let n = io["bits"].shape()[0];
        assert_eq!(io["parents"].shape(), [n, 3]);
        assert_eq!(io["near"].shape(), [n, 8]);
        assert_eq!(io["velocity"].shape(), [n, 8]);
        assert_eq!(
            io["condition"].shape(),
            [dim("condition_tokens"), dim("condition_width")]
        );
    }
    assert_ne!(
        a["bits"].shape()[0],
        b["bits"].shape()[0],
        "two token counts"
    );
}

/// The level a denoiser reference file creates, and its parents as integer
/// nodes of level d-1, read back from the centres
/// `((q + 0.5) / 2^(d-1)) * 2 - 1` (each must be such a centre).
fn parent_nodes(io: &BTreeMap<String, Array>) -> (u8, Vec<[u32; 3]>) {
    let Array::I64(_, level) = &io["level"] else {
        panic!("level is not int64")
    };
    let cells = f64::from(1u32 << (level[0] - 1));
    let nodes = io["parents"]
        .f32s()
        .chunks(3)
        .map(|p| {
            std::array::from_fn(|a| {
                let q = (f64::from(p[a]) + 1.0) / 2.0 * cells - 0.5;
                assert!((q - q.round()).abs() < 1e-4, "{} is not a centre", p[a]);
                q.round() as u32
            })
        })
        .collect();
    (level[0] as u8, nodes)
}

/// The parents of a reference file are in Morton order (strictly
/// increasing codes).
#[test]
fn denoiser_references_hold_parent_centres_in_morton_order() {
    for suffix in ["io", "io2"] {
        let io = read_npz(&bundle_dir().join(format!("{VERTEX_DENOISER}.{suffix}.npz")));
        let codes: Vec<u64> = parent_nodes(&io)
            .1
            .iter()
            .map(|&q| nexus_core::morton::morton_encode(q))
            .collect();
        assert!(
            codes.windows(2).all(|w| w[0] < w[1]),
            "{suffix}: not in Morton order"
        );
    }
}

/// The `near` input the engine computes (core `child_distances`) is the one
/// PyTorch was given (`geometry.child_distances`), from the same points.
#[test]
fn near_input_matches_python() {
    for suffix in ["io", "io2"] {
        let io = read_npz(&bundle_dir().join(format!("{VERTEX_DENOISER}.{suffix}.npz")));
        let (level, nodes) = parent_nodes(&io);
        let points: Vec<[f32; 3]> = io["near_points"]
            .f32s()
            .chunks(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        let tree = nexus_core::spatial::KdTree::new(&points).unwrap();
        let got = nexus_core::occupancy::child_distances(&nodes, level, &tree);
        let want = io["near"].f32s();
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                "{suffix} near[{i}]: {g} vs {w}"
            );
        }
    }
}

/// One bundle serves the whole generation: both stages, one depth.
#[test]
fn the_bundle_has_every_model_of_both_stages() {
    let ours = bundle().manifest();
    for name in [
        CONDITION_ENCODER,
        VERTEX_DENOISER,
        "topology_encoder",
        "topology_decoder",
        "topology_denoiser",
    ] {
        assert!(ours.models.contains_key(name), "{name} missing");
    }
    nexus_engine::Pipeline::from_bundle(bundle()).unwrap();
}

#[test]
fn the_bundle_is_small_and_its_reference_files_are_hashed() {
    let raw: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bundle_dir().join(MANIFEST_FILE)).unwrap()).unwrap();
    let size = |name: &str| std::fs::metadata(bundle_dir().join(name)).unwrap().len();
    let models = raw["models"].as_object().unwrap();
    let loaded: u64 = size(MANIFEST_FILE)
        + models
            .values()
            .map(|m| size(m["file"].as_str().unwrap()))
            .sum::<u64>();
    assert!(loaded <= MAX_BUNDLE_BYTES, "{loaded} bytes of models");
    let predictor = models[ModelKind::TopologyPredictor.name()]["file"]
        .as_str()
        .unwrap();
    let generation = size(MANIFEST_FILE) + size(predictor);
    assert!(
        generation <= MAX_GENERATION_BYTES,
        "{generation} bytes for a default generation"
    );
    let mut total = 0;
    for entry in std::fs::read_dir(bundle_dir()).unwrap() {
        total += entry.unwrap().metadata().unwrap().len();
    }
    assert!(
        total - loaded <= MAX_REFERENCE_BYTES,
        "{} bytes of reference files",
        total - loaded
    );
    for name in [CONDITION_ENCODER, VERTEX_DENOISER] {
        let entry = &raw["models"][name];
        let io = entry["io"].as_str().unwrap();
        let bytes = std::fs::read(bundle_dir().join(io)).unwrap();
        assert_eq!(
            entry["io_sha256"].as_str().unwrap(),
            sha256_hex(&bytes),
            "{io}"
        );
    }
    let vertex = &raw["sampler"]["vertex"];
    let steps = vertex["steps"].as_u64().unwrap();
    assert!((1..=8).contains(&steps), "vertex steps {steps}");
    assert_eq!(vertex["sampler"], "euler");
    let selection = vertex["selection"].as_str().unwrap_or("threshold");
    assert!(
        Selection::NAMES.contains(&selection),
        "selection {selection}"
    );
}
