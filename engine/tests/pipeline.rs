//! The whole generation on the shipped bundle (`models/nexus-tiny`), run by
//! real tract: a real `val` mesh gives a valid mesh near it, the same seed
//! gives the same mesh, progress and cancellation work, and bad input gets
//! a clear error (empty, tiny, NaN, degenerate, huge, out-of-range options).
//!
//! Every case runs the bundle's default steps (tract is built optimized even
//! in test builds, so a generation takes about a second).

use std::path::Path;
use std::sync::OnceLock;

use nexus_core::mesh::mesh_info;
use nexus_core::metrics::{evaluate_meshes, EvalOptions};
use nexus_core::occupancy::Selection;
use nexus_core::sample::sample_surface;
use nexus_core::{Mesh, Rng};
use nexus_engine::pipeline::{
    generation_models, GenerateOptions, TopologySource, MAX_FACE_BUDGET, MIN_DECODED_FACES,
};
use nexus_engine::points::MIN_POINTS;
use nexus_engine::vertex::{budget_vertices, GrowOptions, VertexSource};
use nexus_engine::{Bundle, EngineError, Manifest, ModelKind, Pipeline, Progress, Stage};

/// CD (normalized frame, DESIGN.md protocol) the rock must come within. The
/// tiny CPU-trained bundle scores about 0.13 at 3x the rock's face count
/// (`nexus eval` on `nexus generate --faces 102`); the bound catches a
/// pipeline that loses the frame or the scale, which scores above 0.5.
const ROCK_CD_BOUND: f64 = 0.35;

fn pipeline() -> &'static Pipeline {
    static PIPELINE: OnceLock<Pipeline> = OnceLock::new();
    PIPELINE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
        Pipeline::from_bundle(&Bundle::from_dir(&dir).expect("the shipped bundle loads"))
            .expect("the shipped bundle has every generation model")
    })
}

/// The CC0 `val` mesh Rock1 (the CLI's fixture), normalized.
fn rock() -> Mesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/rock.ply");
    let mesh = nexus_formats::read_mesh_file(&path).unwrap().into_mesh();
    mesh.normalized().unwrap().0
}

fn cloud(mesh: &Mesh, n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let s = sample_surface(mesh, n, &mut Rng::new(1)).unwrap();
    (s.points, s.normals)
}

fn quick(faces: u32) -> GenerateOptions {
    GenerateOptions {
        faces: Some(faces),
        ..GenerateOptions::default()
    }
}

/// The latent topology models instead of the predictor.
fn latent(faces: u32) -> GenerateOptions {
    GenerateOptions {
        topology: Some(TopologySource::Latent),
        ..quick(faces)
    }
}

/// The vertex models' vertices, optionally covered.
fn learned(faces: u32, cover: Option<f32>) -> GenerateOptions {
    GenerateOptions {
        vertices: VertexSource::Learned { cover },
        ..quick(faces)
    }
}

fn run(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    options: &GenerateOptions,
) -> Result<Mesh, EngineError> {
    pipeline()
        .generate(points, normals, options, &mut |_| true)
        .map(|g| g.mesh)
}

fn assert_valid(mesh: &Mesh) {
    mesh.validate().expect("finite positions, indices in range");
    assert!(!mesh.faces.is_empty());
    for f in &mesh.faces {
        assert!(
            f[0] != f[1] && f[1] != f[2] && f[0] != f[2],
            "degenerate face {f:?}"
        );
    }
    let mut used = vec![false; mesh.positions.len()];
    mesh.faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    assert!(used.iter().all(|&u| u), "every vertex is used by a face");
}

#[test]
fn the_surface_decoding_gives_an_edge_manifold_mesh_within_the_budget() {
    let truth = rock();
    let (p, n) = cloud(&truth, 2048);
    let faces = 3 * truth.faces.len() as u32;
    let plain = run(
        &p,
        &n,
        &GenerateOptions {
            surface: None,
            ..quick(faces)
        },
    )
    .unwrap();
    assert!(GenerateOptions::default().surface.is_some(), "the default");
    let surface = run(&p, &n, &quick(faces)).unwrap();
    assert_valid(&surface);
    let info = mesh_info(&surface);
    assert_eq!(info.non_manifold_edges, 0, "{info:?}");
    assert!(surface.faces.len() <= faces as usize);
    // the same vertices and latents: only the decoding differs
    assert_ne!(surface.faces, plain.faces);
}

#[test]
fn a_real_val_mesh_gives_a_valid_mesh_near_it() {
    let truth = rock();
    let (p, n) = cloud(&truth, 2048);
    // 3x its own 34 faces: from the 17 vertices of its own budget the
    // topology stage closes little surface (the 0-99 bucket of the set
    // evaluation is the weakest)
    let faces = 3 * truth.faces.len() as u32;
    let generated = pipeline()
        .generate(
            &p,
            &n,
            &GenerateOptions {
                faces: Some(faces),
                ..GenerateOptions::default()
            },
            &mut |_| true,
        )
        .unwrap();
    assert_valid(&generated.mesh);
    assert_eq!(
        generated.vertices_per_level.len(),
        usize::from(pipeline().vertex.depth)
    );
    let report = evaluate_meshes(
        &generated.mesh,
        &truth,
        &EvalOptions {
            samples: 10_000,
            seed: 0,
        },
    )
    .unwrap();
    assert!(
        report.cd < ROCK_CD_BOUND,
        "CD {} against the rock",
        report.cd
    );
    let stages: Vec<Stage> = generated.stage_seconds.iter().map(|s| s.0).collect();
    let five = [
        Stage::Condition,
        Stage::Vertices,
        Stage::Topology,
        Stage::Decode,
        Stage::Orient,
    ];
    // a budget under MIN_DECODED_FACES is decoded denser, then simplified
    assert!(faces < MIN_DECODED_FACES);
    assert_eq!(stages[..5], five);
    assert_eq!(stages[5..], [Stage::Simplify]);
    assert!(generated.mesh.faces.len() <= faces as usize);
}

#[test]
fn the_budget_selection_lands_on_the_face_budget() {
    let (p, n) = cloud(&rock(), 2048);
    let vertex = &pipeline().vertex;
    let condition = vertex.condition(&p, &n).unwrap();
    for faces in [300u32, 1200] {
        let grown = vertex
            .grow(
                &condition,
                &GrowOptions {
                    faces: faces as f32,
                    level: vertex.depth,
                    flow: vertex.flow,
                    selection: Selection::Budget,
                    seed: 0,
                },
                &mut |_| true,
            )
            .unwrap();
        let target = budget_vertices(faces as f32);
        let levels = &grown.per_level;
        // no level past the budget unless its parents already were (one child each)
        for pair in levels.windows(2) {
            assert!(pair[1] <= pair[0].max(target), "{levels:?} for {target}");
        }
        assert_eq!(grown.cells.len(), *levels.last().unwrap());
        assert!(
            (target * 4 / 5..=target).contains(&grown.cells.len()),
            "{} vertices for a target of {target} ({levels:?})",
            grown.cells.len()
        );
    }
}

#[test]
fn a_cap_of_two_faces_per_edge_gives_an_edge_manifold_mesh() {
    let (p, n) = cloud(&rock(), 2048);
    for faces in [102u32, 600] {
        let capped = run(
            &p,
            &n,
            &GenerateOptions {
                faces_per_edge: Some(2),
                surface: None,
                ..quick(faces)
            },
        )
        .unwrap();
        assert_valid(&capped);
        assert_eq!(mesh_info(&capped).non_manifold_edges, 0);
        assert!(capped.faces.len() <= faces as usize);
    }
    // the surface decoding (the default) takes no cap: refused before any work
    let mut evaluations = 0;
    let err = pipeline()
        .generate(
            &p,
            &n,
            &GenerateOptions {
                faces_per_edge: Some(2),
                ..quick(102)
            },
            &mut |_| {
                evaluations += 1;
                true
            },
        )
        .unwrap_err();
    assert!(matches!(err, EngineError::FacesPerEdgeWithSurface), "{err}");
    assert_eq!(evaluations, 0);
}

#[test]
fn a_minimum_face_probability_decodes_a_valid_mesh_and_refuses_bad_values() {
    let (p, n) = cloud(&rock(), 2048);
    let options = GenerateOptions {
        faces_per_edge: Some(2),
        min_face_probability: Some(1.0 / 16.0),
        surface: None,
        ..quick(300)
    };
    let mesh = run(&p, &n, &options).unwrap();
    assert_valid(&mesh);
    assert_eq!(mesh_info(&mesh).non_manifold_edges, 0);
    for bad in [0.0, 1.0, -1.0, f64::NAN] {
        let options = GenerateOptions {
            min_face_probability: Some(bad),
            ..quick(300)
        };
        let mut evaluations = 0;
        let err = pipeline()
            .generate(&p, &n, &options, &mut |_| {
                evaluations += 1;
                true
            })
            .unwrap_err();
        assert!(matches!(err, EngineError::FaceProbability { .. }), "{err}");
        assert_eq!(evaluations, 0, "refused before any model runs");
    }
}

#[test]
fn pooled_topology_samples_give_a_valid_mesh_and_report_each_evaluation() {
    let (p, n) = cloud(&rock(), 1000);
    let flow = pipeline().topology.as_ref().unwrap().flow;
    let mut topology_steps = Vec::new();
    let options = GenerateOptions {
        topology_samples: Some(3),
        ..latent(300)
    };
    let pooled = pipeline()
        .generate(&p, &n, &options, &mut |p| {
            if p.stage == Stage::Topology {
                topology_steps.push((p.step, p.steps));
            }
            true
        })
        .unwrap()
        .mesh;
    assert_valid(&pooled);
    let evaluations = 3 * flow.sampler.evaluations(flow.steps);
    let want: Vec<_> = (0..evaluations).map(|i| (i, evaluations)).collect();
    assert_eq!(topology_steps, want);
    let one = GenerateOptions {
        topology_samples: Some(1),
        ..latent(300)
    };
    let single = run(&p, &n, &one).unwrap();
    assert_ne!(single.faces, pooled.faces);
    // Under the budget the pooled decoding never keeps fewer faces than its
    // first sample alone (the one-sample run of the same seed). Budgets from
    // MIN_DECODED_FACES on, where the decoded mesh is the result: under it
    // the simplifier sets the final count.
    let least = MIN_DECODED_FACES;
    for (faces, seed) in [(least, 0), (least, 2), (least + 40, 0), (least + 100, 3)] {
        let with = |k| GenerateOptions {
            seed,
            topology_samples: Some(k),
            selection: Some(nexus_core::occupancy::Selection::Budget),
            ..latent(faces)
        };
        let (one, four) = (
            run(&p, &n, &with(1)).unwrap(),
            run(&p, &n, &with(4)).unwrap(),
        );
        assert!(
            four.faces.len() >= one.faces.len(),
            "{} < {}",
            four.faces.len(),
            one.faces.len()
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_mesh_and_progress_is_in_order() {
    let (p, n) = cloud(&rock(), 1000);
    let mut seen: Vec<Progress> = Vec::new();
    let options = learned(300, None);
    let a = pipeline()
        .generate(&p, &n, &options, &mut |p| {
            if !p.heartbeat {
                seen.push(*p);
            }
            true
        })
        .unwrap()
        .mesh;
    let b = run(&p, &n, &options).unwrap();
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.faces, b.faces);
    let order = |s: Stage| {
        [
            Stage::Condition,
            Stage::Vertices,
            Stage::Topology,
            Stage::Decode,
            Stage::Orient,
        ]
        .iter()
        .position(|&x| x == s)
        .unwrap()
    };
    assert!(seen
        .windows(2)
        .all(|w| order(w[0].stage) <= order(w[1].stage)));
    let levels: Vec<u8> = seen.iter().filter_map(|p| p.level).collect();
    let depth = pipeline().vertex.depth;
    let steps = pipeline().vertex.flow.steps;
    let want: Vec<u8> = (1..=depth)
        .flat_map(|l| std::iter::repeat_n(l, steps))
        .collect();
    assert_eq!(levels, want, "one report per step of every level");
    assert!(seen.iter().all(|p| p.step < p.steps));
    // the bar's length: exactly the number of reports, for either source
    assert_eq!(pipeline().progress_total(&options).unwrap(), seen.len());
    let mut reports = 0;
    let c = pipeline()
        .generate(&p, &n, &quick(300), &mut |p| {
            reports += usize::from(!p.heartbeat);
            true
        })
        .unwrap()
        .mesh;
    assert_eq!(pipeline().progress_total(&quick(300)).unwrap(), reports);
    assert_eq!(c.faces, run(&p, &n, &quick(300)).unwrap().faces);
    // under MIN_DECODED_FACES: a denser pass, the simplification, and the
    // budget's pass or its share reported done; monotone stages either way
    for faces in [24, 60, 150] {
        let mut seen: Vec<Progress> = Vec::new();
        let mesh = pipeline()
            .generate(&p, &n, &quick(faces), &mut |p| {
                if !p.heartbeat {
                    seen.push(*p);
                }
                true
            })
            .unwrap()
            .mesh;
        assert_valid(&mesh);
        assert!(
            mesh.faces.len() <= faces as usize,
            "{} faces",
            mesh.faces.len()
        );
        assert_eq!(
            pipeline().progress_total(&quick(faces)).unwrap(),
            seen.len()
        );
        assert!(seen.iter().any(|p| p.stage == Stage::Simplify));
    }
}

#[test]
fn a_cancel_at_a_heartbeat_of_the_surface_decoding_stops_it() {
    // 500 vertices: the decoding runs far longer than a heartbeat's 20 ms
    // in a test build, so it asks in between
    let (p, n) = cloud(&rock(), 2048);
    let mut heartbeats = 0;
    let err = pipeline()
        .generate(&p, &n, &quick(1000), &mut |p| {
            let decoding = p.heartbeat && p.stage == Stage::Decode;
            heartbeats += usize::from(decoding);
            !decoding
        })
        .unwrap_err();
    assert!(matches!(err, EngineError::Cancelled), "{err}");
    assert_eq!(heartbeats, 1, "the first heartbeat's answer stops the work");
}

#[test]
fn a_cancel_during_the_predictors_run_stops_it_before_the_decoding() {
    // the predictor's one model run asks between the graph's nodes
    let (p, n) = cloud(&rock(), 2048);
    let (mut topology, mut later) = (0, 0);
    let err = pipeline()
        .generate(&p, &n, &quick(1000), &mut |p| {
            if p.stage == Stage::Topology && p.heartbeat {
                topology += 1;
                return false;
            }
            later += usize::from(matches!(p.stage, Stage::Decode | Stage::Orient));
            true
        })
        .unwrap_err();
    assert!(matches!(err, EngineError::Cancelled), "{err}");
    assert_eq!((topology, later), (1, 0), "stopped inside the model run");
}

#[test]
fn farthest_vertices_spread_evenly_and_learned_ones_can_be_covered() {
    let truth = rock();
    let (p, n) = cloud(&truth, 2048);
    let faces = 600;
    assert_eq!(GenerateOptions::default().vertices, VertexSource::Farthest);
    let farthest = run(&p, &n, &quick(faces)).unwrap();
    assert_valid(&farthest);
    // the budget's vertex count (cells shared by two points merge)
    let count = farthest.positions.len();
    assert!(
        (budget_vertices(faces as f32) * 4 / 5..=budget_vertices(faces as f32)).contains(&count),
        "{count}"
    );
    let learned_alone = run(&p, &n, &learned(faces, None)).unwrap();
    let covered = run(&p, &n, &learned(faces, Some(1.0))).unwrap();
    assert_valid(&covered);
    assert!(
        covered.positions.len() > learned_alone.positions.len(),
        "{} vertices covered, {} alone",
        covered.positions.len(),
        learned_alone.positions.len()
    );
    // a cover of nothing learned, or of no positive size, is refused before any work
    assert!(matches!(
        VertexSource::from_name("farthest", Some(2.0)),
        Err(EngineError::CoverWithoutModels)
    ));
    assert!(matches!(
        VertexSource::from_name("octree", None),
        Err(EngineError::UnknownVertexSource { .. })
    ));
    for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let mut evaluations = 0;
        let err = pipeline()
            .generate(&p, &n, &learned(faces, Some(bad)), &mut |_| {
                evaluations += 1;
                true
            })
            .unwrap_err();
        assert!(matches!(err, EngineError::Cover { .. }), "{err}");
        assert_eq!(evaluations, 0);
    }
}

#[test]
fn a_callback_returning_false_cancels() {
    let (p, n) = cloud(&rock(), 500);
    let mut calls = 0;
    let result = pipeline().generate(&p, &n, &quick(300), &mut |_| {
        calls += 1;
        calls < 4
    });
    assert!(matches!(result, Err(EngineError::Cancelled)), "{result:?}");
    assert_eq!(calls, 4);
}

#[test]
fn an_unnormalized_cloud_comes_back_in_its_own_frame() {
    let (p, n) = cloud(&rock(), 1000);
    let moved: Vec<[f32; 3]> = p
        .iter()
        .map(|q| [q[0] * 500.0 + 1e4, q[1] * 500.0, q[2] * 500.0 - 3e3])
        .collect();
    let mesh = run(&moved, &n, &quick(300)).unwrap();
    assert_valid(&mesh);
    for v in &mesh.positions {
        // The rock spans [-1, 1] before the move: cells stay inside 1.01x.
        assert!(
            (v[0] - 1e4).abs() < 505.0 && v[1].abs() < 505.0 && (v[2] + 3e3).abs() < 505.0,
            "{v:?}"
        );
    }
}

#[test]
fn bad_points_get_clear_errors() {
    let (p, n) = cloud(&rock(), 100);
    let o = quick(300);
    assert!(matches!(
        run(&[], &[], &o),
        Err(EngineError::TooFewPoints { found: 0, .. })
    ));
    let tiny = MIN_POINTS - 1;
    assert!(matches!(
        run(&p[..tiny], &n[..tiny], &o),
        Err(EngineError::TooFewPoints { .. })
    ));
    let err = run(&p, &n[..50], &o).unwrap_err();
    assert!(
        matches!(err, EngineError::NormalCount { points, normals: 50 } if points == p.len()),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        format!(
            "50 normals for {} points: give one normal per point",
            p.len()
        )
    );
    let mut nan = p.clone();
    nan[7][1] = f32::NAN;
    assert!(matches!(run(&nan, &n, &o), Err(EngineError::Mesh(_))));
    let mut inf = n.clone();
    inf[3][0] = f32::INFINITY;
    assert!(matches!(run(&p, &inf, &o), Err(EngineError::Mesh(_))));
    let same = vec![[0.25, 0.5, 0.75]; 100];
    let err = run(&same, &n, &o).unwrap_err();
    assert!(matches!(err, EngineError::NoExtent), "{err:?}");
    assert!(!err.to_string().is_empty());
}

#[test]
fn out_of_range_options_get_clear_errors() {
    let (p, n) = cloud(&rock(), 100);
    for faces in [0, MAX_FACE_BUDGET + 1] {
        let err = run(&p, &n, &quick(faces)).unwrap_err();
        assert!(matches!(err, EngineError::FaceBudget { .. }), "{err:?}");
    }
    for depth in [0, pipeline().vertex.depth + 1] {
        let o = GenerateOptions {
            depth: Some(depth),
            ..quick(300)
        };
        assert!(matches!(run(&p, &n, &o), Err(EngineError::Depth { .. })));
    }
    let o = GenerateOptions {
        vertex_steps: Some(0),
        ..quick(300)
    };
    assert!(matches!(run(&p, &n, &o), Err(EngineError::Flow(_))));
    for samples in [0, 65] {
        let o = GenerateOptions {
            topology_samples: Some(samples),
            ..quick(300)
        };
        assert!(matches!(
            run(&p, &n, &o),
            Err(EngineError::TopologySamples { .. })
        ));
    }
}

/// Points on a line or a plane: a mesh or a clear error, never a panic.
#[test]
fn degenerate_clouds_work_or_fail_clearly() {
    let line: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 / 100.0, 0.0, 0.0]).collect();
    let plane: Vec<[f32; 3]> = (0..400)
        .map(|i| [(i % 20) as f32, (i / 20) as f32, 0.0])
        .collect();
    for points in [line, plane] {
        let normals = vec![[0.0, 0.0, 1.0]; points.len()];
        match run(&points, &normals, &quick(200)) {
            Ok(mesh) => assert_valid(&mesh),
            Err(e) => assert!(
                matches!(
                    e,
                    EngineError::NothingGenerated { .. } | EngineError::TooLarge { .. }
                ),
                "{e:?}"
            ),
        }
    }
}

/// 10^7 points are subsampled to the bundle's point count, not refused.
#[test]
fn a_huge_cloud_is_subsampled() {
    let truth = rock();
    let s = sample_surface(&truth, 10_000_000, &mut Rng::new(3)).unwrap();
    let mesh = run(&s.points, &s.normals, &quick(300)).unwrap();
    assert_valid(&mesh);
}

/// The shipped bundle measures `near` to more points than its encoder reads
/// (`dims.near_points`), so the pipeline keeps that many of a large cloud.
#[test]
fn the_near_input_keeps_more_points_than_the_encoder_reads() {
    let vertex = &pipeline().vertex;
    assert!(
        vertex.near_points > vertex.points,
        "{} {}",
        vertex.near_points,
        vertex.points
    );
    let (p, n) = cloud(&rock(), vertex.near_points + 500);
    let prepared = vertex.prepare(&p, &n, 0).unwrap();
    assert_eq!(prepared.points.len(), vertex.near_points);
    let (few, few_n) = cloud(&rock(), vertex.points / 2);
    assert_eq!(
        vertex.prepare(&few, &few_n, 0).unwrap().points.len(),
        vertex.points / 2
    );
}

/// The shipped bundle's files by name.
fn shipped_files() -> std::collections::BTreeMap<String, Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let mut files = std::collections::BTreeMap::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        files.insert(name, std::fs::read(&path).unwrap());
    }
    files
}

#[test]
fn the_default_topology_is_the_predictor_in_one_evaluation() {
    let (p, n) = cloud(&rock(), 1000);
    let mut topology = Vec::new();
    let generated = pipeline()
        .generate(&p, &n, &quick(600), &mut |p| {
            // heartbeats within the model run are checks, not reports of work
            if p.stage == Stage::Topology && !p.heartbeat {
                topology.push((p.step, p.steps));
            }
            true
        })
        .unwrap();
    assert_eq!(generated.topology, TopologySource::Predictor);
    assert_eq!(topology, vec![(0, 1)], "one predictor run, one report");
    assert_valid(&generated.mesh);
    let other = run(&p, &n, &latent(600)).unwrap();
    assert_valid(&other);
    assert_ne!(
        other.faces, generated.mesh.faces,
        "the latent models differ"
    );
}

#[test]
fn the_default_generation_needs_only_the_predictor() {
    let mut files = shipped_files();
    for name in [
        "condition_encoder.onnx",
        "vertex_denoiser.onnx",
        "topology_encoder.onnx",
        "topology_decoder.onnx",
        "topology_denoiser.onnx",
    ] {
        assert!(files.remove(name).is_some(), "{name}");
    }
    assert!(
        Bundle::from_files(files.clone()).is_err(),
        "a full bundle needs every file"
    );
    let partial = Pipeline::from_bundle(&Bundle::from_available_files(files).unwrap()).unwrap();
    let (p, n) = cloud(&rock(), 1000);
    let mesh = partial
        .generate(&p, &n, &quick(300), &mut |_| true)
        .unwrap()
        .mesh;
    assert_valid(&mesh);
    // the same mesh as the full bundle's
    assert_eq!(mesh.faces, run(&p, &n, &quick(300)).unwrap().faces);
    // the learned vertices need what was left out: refused before any work
    let err = partial
        .generate(&p, &n, &learned(300, None), &mut |_| panic!("no work"))
        .unwrap_err();
    assert!(matches!(err, EngineError::ModelNotLoaded { .. }), "{err}");
    assert!(err.to_string().contains("condition_encoder"), "{err}");
    // and so do the latent topology models
    let err = partial
        .generate(&p, &n, &latent(300), &mut |_| panic!("no work"))
        .unwrap_err();
    assert!(err.to_string().contains("topology_denoiser"), "{err}");
}

#[test]
fn a_generation_reads_only_the_models_it_runs() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let files = shipped_files();
    let mut manifest = Manifest::parse(&files["manifest.json"]).unwrap();
    let latent_pair = vec![ModelKind::TopologyDenoiser, ModelKind::TopologyDecoder];
    assert_eq!(
        generation_models(&manifest, &GenerateOptions::default()),
        vec![ModelKind::TopologyPredictor]
    );
    assert_eq!(generation_models(&manifest, &latent(300)), latent_pair);
    assert_eq!(
        generation_models(&manifest, &learned(300, None)),
        vec![
            ModelKind::TopologyPredictor,
            ModelKind::ConditionEncoder,
            ModelKind::VertexDenoiser
        ]
    );
    manifest.models.remove("topology_predictor");
    assert_eq!(generation_models(&manifest, &quick(300)), latent_pair);

    // a copy whose unused files are damaged: the full load refuses it, the
    // default generation's load never reads them
    let dir = std::env::temp_dir().join(format!("nexus-only-models-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in &files {
        let damaged = name == "topology_denoiser.onnx" || name == "vertex_denoiser.onnx";
        std::fs::write(
            dir.join(name),
            if damaged { b"no model" } else { &bytes[..] },
        )
        .unwrap();
    }
    assert!(matches!(
        Bundle::from_dir(&dir),
        Err(EngineError::HashMismatch { .. })
    ));
    let default = |m: &Manifest| generation_models(m, &GenerateOptions::default());
    let bundle = Bundle::from_dir_models(&dir, default).unwrap();
    assert!(bundle.has_model("topology_predictor"));
    assert!(!bundle.has_model("topology_denoiser") && !bundle.has_model("condition_encoder"));
    let (p, n) = cloud(&rock(), 1000);
    let mesh = Pipeline::from_bundle(&bundle)
        .unwrap()
        .generate(&p, &n, &quick(300), &mut |_| true)
        .unwrap()
        .mesh;
    assert_eq!(mesh.faces, run(&p, &n, &quick(300)).unwrap().faces);
    // what the generation runs is still checked
    let err = Bundle::from_dir_models(&dir, |m| generation_models(m, &latent(300))).unwrap_err();
    assert!(matches!(err, EngineError::HashMismatch { .. }), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(Bundle::from_dir_models(&shipped, default).is_ok());
}

#[test]
fn a_manifest_deeper_than_the_vertex_models_is_refused() {
    // issue 28: depth 10 or 16 made tract's Gather of the level embedding panic
    let files = shipped_files();
    let manifest = String::from_utf8(files["manifest.json"].clone()).unwrap();
    assert!(manifest.contains("\"depth\": 9"), "the shipped depth");
    for depth in [10, 16] {
        let mut edited = files.clone();
        edited.insert(
            "manifest.json".into(),
            manifest
                .replace("\"depth\": 9", &format!("\"depth\": {depth}"))
                .into_bytes(),
        );
        let err = Pipeline::from_bundle(&Bundle::from_files(edited).unwrap()).unwrap_err();
        assert!(matches!(err, EngineError::InvalidDims { .. }), "{err}");
        assert!(
            err.to_string().contains("deeper than the 9 levels"),
            "{err}"
        );
    }
}
