//! The engine on real ONNX files run by real tract.
//!
//! `tests/data/bundle/` holds small random-weight models with the contract's
//! I/O, made by `tests/make_test_model.py` (PyTorch, legacy exporter, opset
//! 17), with the PyTorch outputs at two vertex counts (`*.io.npz` at V=37,
//! F=70 and `*.io2.npz` at V=61, F=110). The weights are random, so these
//! tests check loading, the dynamic axes, numerical agreement with PyTorch
//! and the error paths, not model quality.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nexus_core::flow::{Sampler, VelocityField};
use nexus_core::interval::edge_interval;
use nexus_core::symmetry::{yaw_symmetry, YAW_SYMMETRIES};
use nexus_core::Rng;
use nexus_engine::bundle::{sha256_hex, MANIFEST_FILE};
use nexus_engine::model::Tensor;
use nexus_engine::topology::incidence_inputs;
use nexus_engine::ModelKind;

const ENCODER: &str = ModelKind::TopologyEncoder.name();
const DECODER: &str = ModelKind::TopologyDecoder.name();
const DENOISER: &str = ModelKind::TopologyDenoiser.name();
use nexus_engine::{Bundle, EngineError, OnnxModel, TopologyModels};

const TOLERANCE: f32 = 1e-4;

fn bundle_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bundle")
}

fn models() -> &'static TopologyModels {
    static MODELS: OnceLock<TopologyModels> = OnceLock::new();
    MODELS.get_or_init(|| {
        TopologyModels::from_bundle(&Bundle::from_dir(&bundle_dir()).unwrap()).unwrap()
    })
}

/// The npz arrays as (shape, values as f32), integer ones (`faces`) converted.
fn read_npz_at(path: &Path) -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    common::read_npz(path)
        .into_iter()
        .map(|(name, a)| (name, (a.shape().to_vec(), a.to_f32s())))
        .collect()
}

fn read_npz(name: &str, suffix: &str) -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    read_npz_at(&bundle_dir().join(format!("{name}.{suffix}.npz")))
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn model(name: &str) -> &'static OnnxModel {
    let m = models();
    match name {
        ENCODER => m.encoder.as_ref().unwrap(),
        DECODER => &m.decoder,
        _ => &m.denoiser,
    }
}

/// Runs `model` on the inputs of a reference file and compares every
/// output within `TOLERANCE * (1 + |reference|)`; returns V.
fn compare_with_reference(model: &OnnxModel, path: &Path) -> usize {
    let io = read_npz_at(path);
    let name = model.name();
    let inputs = model
        .inputs()
        .iter()
        .map(|s| {
            let (shape, data) = io
                .get(&s.name)
                .unwrap_or_else(|| panic!("{}: no input {}", path.display(), s.name));
            (s.name.as_str(), Tensor::from_shape(shape, data).unwrap())
        })
        .collect();
    let out = model.run(inputs).unwrap();
    assert_eq!(out.len(), model.outputs().len());
    for (spec, t) in model.outputs().iter().zip(&out) {
        let (shape, want) = &io[&spec.name];
        assert_eq!(t.shape(), shape.as_slice(), "{name} {}", spec.name);
        let got = t.to_plain_array_view::<f32>().unwrap();
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= TOLERANCE * (1.0 + w.abs()),
                "{}: {} [{i}] = {g}, PyTorch {w}",
                path.display(),
                spec.name
            );
        }
    }
    io["positions"].0[0]
}

/// Both reference files of a test model, through one plan.
fn check_against_pytorch(name: &str) {
    let model = model(name);
    let vertex_counts: Vec<usize> = ["io", "io2"]
        .iter()
        .map(|suffix| {
            compare_with_reference(model, &bundle_dir().join(format!("{name}.{suffix}.npz")))
        })
        .collect();
    assert_eq!(
        vertex_counts,
        vec![37, 61],
        "two different V through one plan"
    );
}

/// The shipped bundle (`models/nexus-tiny`, trained and exported by
/// `training/`) against the PyTorch reference file of each topology model
/// (the vertex models: `vertex_models.rs`).
#[test]
fn the_shipped_bundle_matches_its_pytorch_references() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    assert!(
        dir.join(MANIFEST_FILE).is_file(),
        "the shipped bundle is missing: {}",
        dir.display()
    );
    let bundle = Bundle::from_dir(&dir).unwrap();
    TopologyModels::from_bundle(&bundle).unwrap();
    for name in [ENCODER, DECODER, DENOISER] {
        let model = bundle.model(name).unwrap();
        compare_with_reference(&model, &dir.join(format!("{name}.io.npz")));
    }
}

#[test]
fn encoder_matches_pytorch_at_two_sizes() {
    check_against_pytorch(ENCODER);
}

#[test]
fn decoder_matches_pytorch_at_two_sizes() {
    check_against_pytorch(DECODER);
}

#[test]
fn denoiser_matches_pytorch_at_two_sizes() {
    check_against_pytorch(DENOISER);
}

fn positions_of(flat: &[f32]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

#[test]
fn encode_builds_the_same_graph_inputs_as_python() {
    for suffix in ["io", "io2"] {
        let io = read_npz(ENCODER, suffix);
        let positions = positions_of(&io["positions"].1);
        let faces: Vec<[u32; 3]> = io["faces"]
            .1
            .chunks_exact(3)
            .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
            .collect();
        let g = incidence_inputs(&positions, &faces).unwrap();
        assert!(max_diff(&g.face_centroids, &io["face_centroids"].1) <= 1e-6);
        assert!(max_diff(&g.vertex_from_face, &io["vertex_from_face"].1) <= 1e-6);
        assert!(max_diff(&g.face_from_vertex, &io["face_from_vertex"].1) <= 1e-6);
        let mean = models().encode(&positions, &faces).unwrap();
        assert!(max_diff(&mean, &io["mean"].1) <= TOLERANCE);
    }
}

#[test]
fn decode_splits_edge_then_face_channels() {
    let io = read_npz(DECODER, "io");
    let positions = positions_of(&io["positions"].1);
    let (edge, face) = models().decode(&io["latents"].1, &positions).unwrap();
    let (shape, emb) = &io["embeddings"];
    let (ce, cf) = (models().dims.edge_width, models().dims.face_width);
    assert_eq!(shape[1], ce + cf);
    let want_edge: Vec<f32> = emb.chunks(ce + cf).flat_map(|r| r[..ce].to_vec()).collect();
    let want_face: Vec<f32> = emb.chunks(ce + cf).flat_map(|r| r[ce..].to_vec()).collect();
    assert!(max_diff(&edge, &want_edge) <= TOLERANCE);
    assert!(max_diff(&face, &want_face) <= TOLERANCE);
}

#[test]
fn the_velocity_field_is_the_denoiser() {
    let io = read_npz(DENOISER, "io2");
    assert_eq!(io["t"].1, vec![0.7]);
    let positions = positions_of(&io["positions"].1);
    let mut field = models().velocity_field(&positions).unwrap();
    let x = &io["latents"].1;
    let mut out = vec![0.0; x.len()];
    field.velocity(x, 0.7, &mut out).unwrap();
    assert!(max_diff(&out, &io["velocity"].1) <= TOLERANCE);
    let mut short = vec![0.0; x.len() - 1];
    assert!(matches!(
        field.velocity(x, 0.7, &mut short),
        Err(EngineError::Length { .. })
    ));
}

#[test]
fn one_euler_step_is_noise_minus_velocity_at_one() {
    let io = read_npz(DENOISER, "io");
    let positions = positions_of(&io["positions"].1);
    let m = models();
    let latents = m
        .generate_latents(&positions, 1, Sampler::Euler, 7)
        .unwrap();
    let mut noise = vec![0.0; positions.len() * m.dims.latent];
    Rng::new(7).fill_normal(&mut noise);
    let mut v = vec![0.0; noise.len()];
    m.velocity_field(&positions)
        .unwrap()
        .velocity(&noise, 1.0, &mut v)
        .unwrap();
    let want: Vec<f32> = noise.iter().zip(&v).map(|(e, v)| e - v).collect();
    assert!(max_diff(&latents, &want) <= 1e-6);
    let again = m
        .generate_latents(&positions, 1, Sampler::Euler, 7)
        .unwrap();
    assert_eq!(latents, again, "same seed, same latents");
    let other = m
        .generate_latents(&positions, 1, Sampler::Euler, 8)
        .unwrap();
    assert_ne!(latents, other);
    let heun = m.generate_latents(&positions, 3, Sampler::Heun, 7).unwrap();
    assert!(heun.iter().all(|x| x.is_finite()));
    assert!(matches!(
        m.generate_latents(&positions, 0, Sampler::Euler, 7),
        Err(EngineError::Flow(_))
    ));
}

#[test]
fn pooled_samples_average_the_edge_intervals() {
    let io = read_npz(DENOISER, "io");
    let positions = positions_of(&io["positions"].1);
    let m = models();
    let flow = nexus_core::flow::FlowOptions {
        steps: 2,
        sampler: Sampler::Euler,
    };
    let mut evaluations = Vec::new();
    let latents = m
        .sample_latents(&positions, flow, 7, 3, &mut |p| {
            evaluations.push((p.step, p.steps));
            true
        })
        .unwrap();
    assert_eq!(evaluations, (0..6).map(|i| (i, 6)).collect::<Vec<_>>());
    assert_eq!(latents.len(), 3);
    assert_eq!(
        latents[0],
        m.generate_latents(&positions, 2, Sampler::Euler, 7)
            .unwrap(),
        "the first sample is generate_latents'"
    );
    assert_ne!(latents[0], latents[1]);
    let ce = m.dims.edge_width;
    let pooled = m.decode_samples(&latents, &positions).unwrap();
    assert_eq!(
        (pooled.edge_width, pooled.face_width),
        (3 * ce, 3 * m.dims.face_width)
    );
    let each: Vec<Vec<f32>> = latents
        .iter()
        .map(|x| m.decode(x, &positions).unwrap().0)
        .collect();
    let row = |z: &[f32], w: usize, i: usize| z[i * w..(i + 1) * w].to_vec();
    for (i, j) in [(0, 1), (2, 30), (5, 36)] {
        let mean = each
            .iter()
            .map(|z| edge_interval(&row(z, ce, i), &row(z, ce, j)))
            .sum::<f32>()
            / 3.0;
        let got = edge_interval(&row(&pooled.edge, 3 * ce, i), &row(&pooled.edge, 3 * ce, j));
        assert!(
            (got - mean).abs() <= 1e-4 * (1.0 + mean.abs()),
            "{i} {j}: {got} {mean}"
        );
    }
    let one = m.decode_samples(&latents[..1], &positions).unwrap();
    let (edge, face) = m.decode(&latents[0], &positions).unwrap();
    assert_eq!((one.edge, one.face), (edge, face));
    for k in [0, nexus_engine::topology::MAX_TOPOLOGY_SAMPLES + 1] {
        assert!(matches!(
            m.sample_latents(&positions, flow, 7, k, &mut |_| true),
            Err(EngineError::TopologySamples { .. })
        ));
    }
}

#[test]
fn the_symmetric_round_trip_pools_the_images_of_the_mesh() {
    let io = read_npz(ENCODER, "io");
    let positions = positions_of(&io["positions"].1);
    let faces: Vec<[u32; 3]> = io["faces"]
        .1
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect();
    let m = models();
    // Symmetry k of the mesh encoded and decoded by hand.
    let image = |k: usize| {
        let p: Vec<[f32; 3]> = positions.iter().map(|&x| yaw_symmetry(k, x)).collect();
        m.decode(&m.encode(&p, &faces).unwrap(), &p).unwrap()
    };
    let (plain, second) = (image(0), image(1));
    assert_ne!(plain.0, second.0, "an image is not the mesh");
    let one = m.roundtrip_embeddings(&positions, &faces, 1).unwrap();
    assert_eq!(
        (one.edge, one.face),
        plain,
        "one symmetry is the mesh as it is"
    );
    let ce = m.dims.edge_width;
    let row = |z: &[f32], w: usize, i: usize| z[i * w..(i + 1) * w].to_vec();
    let two = m.roundtrip_embeddings(&positions, &faces, 2).unwrap();
    for (i, j) in [(0, 1), (2, 30), (5, 36)] {
        let mean = (edge_interval(&row(&plain.0, ce, i), &row(&plain.0, ce, j))
            + edge_interval(&row(&second.0, ce, i), &row(&second.0, ce, j)))
            / 2.0;
        let got = edge_interval(&row(&two.edge, 2 * ce, i), &row(&two.edge, 2 * ce, j));
        assert!(
            (got - mean).abs() <= 1e-4 * (1.0 + mean.abs()),
            "{i} {j}: {got} {mean}"
        );
    }
    let all = m
        .roundtrip_embeddings(&positions, &faces, YAW_SYMMETRIES)
        .unwrap();
    assert_eq!(all.edge_width, YAW_SYMMETRIES * ce);
    for k in [0, YAW_SYMMETRIES + 1] {
        assert!(matches!(
            m.roundtrip_embeddings(&positions, &faces, k),
            Err(EngineError::Symmetries { .. })
        ));
    }
}

#[test]
fn wrong_shapes_are_errors_not_panics() {
    let m = models();
    let io = read_npz(DECODER, "io");
    let positions = positions_of(&io["positions"].1);
    // Latents for one vertex fewer than the positions.
    let l = m.dims.latent;
    let short = &io["latents"].1[l..];
    assert!(matches!(
        m.decode(short, &positions),
        Err(EngineError::Length { .. })
    ));
    let bad = m.decoder.run(vec![
        ("latents", Tensor::from_shape(&[36, l], short).unwrap()),
        (
            "positions",
            Tensor::from_shape(&[37, 3], &io["positions"].1).unwrap(),
        ),
    ]);
    assert!(
        matches!(&bad, Err(EngineError::ShapeMismatch { tensor, .. }) if tensor == "positions"),
        "{bad:?}"
    );
    let bad = m.decoder.run(vec![
        (
            "latents",
            Tensor::from_shape(&[37, l], &io["latents"].1).unwrap(),
        ),
        (
            "positions",
            Tensor::from_shape(&[111, 1], &io["positions"].1).unwrap(),
        ),
    ]);
    assert!(matches!(bad, Err(EngineError::ShapeMismatch { .. })));
    let bad = m.decoder.run(vec![(
        "latents",
        Tensor::from_shape(&[37, l], &io["latents"].1).unwrap(),
    )]);
    assert!(matches!(bad, Err(EngineError::WrongNames { .. })));
    assert!(matches!(
        m.encode(&positions, &[]),
        Err(EngineError::NoFaces)
    ));
    assert!(matches!(
        m.encode(&positions, &[[0, 1, 99]]),
        Err(EngineError::Mesh(_))
    ));
    let mut nan = positions.clone();
    nan[3][1] = f32::NAN;
    assert!(matches!(
        m.decode(&io["latents"].1, &nan),
        Err(EngineError::Mesh(_))
    ));
}

fn bundle_files() -> BTreeMap<String, Vec<u8>> {
    files_of(&bundle_dir())
}

fn files_of(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        files.insert(name, std::fs::read(&path).unwrap());
    }
    files
}

fn edit_manifest(files: &mut BTreeMap<String, Vec<u8>>, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut m: serde_json::Value = serde_json::from_slice(&files[MANIFEST_FILE]).unwrap();
    edit(&mut m);
    files.insert(MANIFEST_FILE.to_string(), serde_json::to_vec(&m).unwrap());
}

#[test]
fn an_in_memory_bundle_loads_like_the_directory() {
    let from_files = Bundle::from_files(bundle_files()).unwrap();
    let from_dir = Bundle::from_dir(&bundle_dir()).unwrap();
    assert_eq!(from_files.manifest(), from_dir.manifest());
    for name in [ENCODER, DECODER, DENOISER] {
        assert_eq!(
            from_files.model_bytes(name).unwrap(),
            from_dir.model_bytes(name).unwrap()
        );
    }
}

#[test]
fn a_changed_model_byte_is_a_hash_mismatch_naming_the_file() {
    let mut files = bundle_files();
    let bytes = files.get_mut("topology_decoder.onnx").unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    let e = Bundle::from_files(files).unwrap_err();
    assert!(
        matches!(&e, EngineError::HashMismatch { file, .. } if file == "topology_decoder.onnx"),
        "{e}"
    );
    assert!(e.to_string().contains("topology_decoder.onnx"));
}

#[test]
fn a_missing_model_file_is_named() {
    let mut files = bundle_files();
    files.remove("topology_denoiser.onnx");
    assert_eq!(
        Bundle::from_files(files).unwrap_err(),
        EngineError::MissingFile {
            file: "topology_denoiser.onnx".into()
        }
    );
    let dir = std::env::temp_dir().join(format!("nexus-engine-missing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(bundle_dir().join(MANIFEST_FILE), dir.join(MANIFEST_FILE)).unwrap();
    let e = Bundle::from_dir(&dir).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(
        matches!(&e, EngineError::MissingFile { file } if file.ends_with(".onnx")),
        "{e}"
    );
}

#[cfg(unix)]
#[test]
fn a_model_file_linked_out_of_the_bundle_or_to_a_device_is_refused() {
    for target in ["/dev/zero", "/etc/hostname"] {
        let dir = std::env::temp_dir().join(format!("nexus-engine-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for entry in std::fs::read_dir(bundle_dir()).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, dir.join(path.file_name().unwrap())).unwrap();
        }
        std::fs::remove_file(dir.join("topology_decoder.onnx")).unwrap();
        std::os::unix::fs::symlink(target, dir.join("topology_decoder.onnx")).unwrap();
        let e = Bundle::from_dir(&dir).unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(
            e.to_string().contains("outside its folder"),
            "{target}: {e}"
        );
    }
}

#[test]
fn truncated_onnx_is_an_onnx_error_naming_the_model() {
    let mut files = bundle_files();
    let bytes = files.get_mut("topology_decoder.onnx").unwrap();
    bytes.truncate(bytes.len() / 3);
    let sha = sha256_hex(bytes);
    edit_manifest(&mut files, |m| {
        m["models"][DECODER]["sha256"] = sha.into();
    });
    let bundle = Bundle::from_files(files).unwrap();
    let e = bundle.model(DECODER).unwrap_err();
    assert!(
        matches!(&e, EngineError::Onnx { model, .. } if model == DECODER),
        "{e}"
    );
    let line = e.to_string();
    assert!(!line.contains('\n') && line.contains(DECODER), "{line}");
}

#[test]
fn an_unknown_child_selection_is_refused() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let mut files = files_of(&shipped);
    edit_manifest(&mut files, |m| {
        m["sampler"]["vertex"]["selection"] = "median".into();
    });
    let bundle = Bundle::from_files(files).unwrap();
    let e = nexus_engine::VertexModels::from_bundle(&bundle).unwrap_err();
    assert!(
        matches!(&e, EngineError::UnknownSelection { name } if name == "median"),
        "{e}"
    );
}

#[test]
fn a_sample_count_out_of_range_is_refused() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    for samples in [0, 65] {
        let mut files = files_of(&shipped);
        edit_manifest(&mut files, |m| {
            m["sampler"]["samples"] = samples.into();
        });
        let bundle = Bundle::from_files(files).unwrap();
        let e = TopologyModels::from_bundle(&bundle).unwrap_err();
        assert!(
            matches!(&e, EngineError::InvalidManifest { message } if message.contains("sampler.samples")),
            "{e}"
        );
    }
}

#[test]
fn other_manifest_versions_are_refused() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| m["format"] = "nexus-bundle-v2".into());
    assert!(matches!(
        Bundle::from_files(files),
        Err(EngineError::FormatVersion { found, .. }) if found == "nexus-bundle-v2"
    ));
}

#[test]
fn manifest_names_must_be_the_graph_names() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        m["models"][DECODER]["inputs"][0]["name"] = "z".into();
    });
    let bundle = Bundle::from_files(files).unwrap();
    let e = bundle.model(DECODER).unwrap_err();
    assert!(
        matches!(&e, EngineError::WrongNames { model, .. } if model == DECODER),
        "{e}"
    );
}

#[test]
fn manifest_shapes_must_fit_the_dims() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| m["dims"]["latent"] = 9.into());
    let e = TopologyModels::from_bundle(&Bundle::from_files(files).unwrap()).unwrap_err();
    assert!(matches!(e, EngineError::WrongSpec { .. }), "{e}");
}

#[test]
fn a_bundle_without_encoder_still_generates() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        m["models"].as_object_mut().unwrap().remove(ENCODER);
    });
    let m = TopologyModels::from_bundle(&Bundle::from_files(files).unwrap()).unwrap();
    assert!(m.encoder.is_none());
    let positions = [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]];
    assert!(matches!(
        m.encode(&positions, &[[0, 1, 2]]),
        Err(EngineError::MissingModel { .. })
    ));
    let latents = m
        .generate_latents(&positions, 2, Sampler::Euler, 0)
        .unwrap();
    assert_eq!(latents.len(), 3 * m.dims.latent);
}

#[test]
fn manifest_shapes_must_be_the_graph_shapes() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        m["models"][DECODER]["outputs"][0]["shape"][1] = 17.into();
    });
    let e = Bundle::from_files(files)
        .unwrap()
        .model(DECODER)
        .unwrap_err();
    assert!(
        matches!(&e, EngineError::WrongSpec { model, tensor, .. } if model == DECODER && tensor == "embeddings"),
        "{e}"
    );
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        m["models"][DENOISER]["inputs"][2]["shape"] = serde_json::json!(["V", 3, 1]);
    });
    let e = Bundle::from_files(files)
        .unwrap()
        .model(DENOISER)
        .unwrap_err();
    assert!(
        matches!(&e, EngineError::WrongSpec { tensor, .. } if tensor == "positions"),
        "{e}"
    );
}

#[test]
fn a_manifest_with_bare_names_gets_the_contract_shapes() {
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        for model in m["models"].as_object_mut().unwrap().values_mut() {
            for key in ["inputs", "outputs"] {
                let names: Vec<serde_json::Value> = model[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| s["name"].clone())
                    .collect();
                model[key] = names.into();
            }
        }
    });
    let bundle = Bundle::from_files(files).unwrap();
    assert!(bundle.manifest().models[DECODER].inputs[0].shape.is_none());
    let m = TopologyModels::from_bundle(&bundle).unwrap();
    let io = read_npz(DECODER, "io");
    let l = m.dims.latent;
    let bad = m.decoder.run(vec![
        (
            "latents",
            Tensor::from_shape(&[36, l], &io["latents"].1[l..]).unwrap(),
        ),
        (
            "positions",
            Tensor::from_shape(&[37, 3], &io["positions"].1).unwrap(),
        ),
    ]);
    assert!(
        matches!(&bad, Err(EngineError::ShapeMismatch { tensor, .. }) if tensor == "positions"),
        "{bad:?}"
    );
    // And the graph's declared widths are checked against the dims.
    let mut files = bundle_files();
    edit_manifest(&mut files, |m| {
        m["dims"]["edge_width"] = 10.into();
        m["models"][DECODER]["outputs"] = serde_json::json!(["embeddings"]);
    });
    let e = TopologyModels::from_bundle(&Bundle::from_files(files).unwrap()).unwrap_err();
    assert!(
        matches!(&e, EngineError::WrongSpec { tensor, .. } if tensor == "embeddings"),
        "{e}"
    );
}
