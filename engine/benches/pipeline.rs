//! The whole generation on the shipped bundle `models/nexus-tiny` at several
//! face budgets, from 2048 points sampled on the CC0 `val` rock fixture, with
//! the bundle's default steps. Before each budget is measured, one run prints
//! where the time goes (seconds per stage and per octree level).
//! Run: `cargo bench -p nexus-engine --bench pipeline`.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nexus_core::sample::sample_surface;
use nexus_core::Rng;
use nexus_engine::{Bundle, GenerateOptions, Pipeline};

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let pipeline =
        Pipeline::from_bundle(&Bundle::from_dir(&root.join("models/nexus-tiny")).unwrap()).unwrap();
    let rock = nexus_formats::read_mesh_file(&root.join("tests/fixtures/rock.ply"))
        .unwrap()
        .into_mesh();
    let cloud = sample_surface(&rock, 2048, &mut Rng::new(0)).unwrap();
    let mut group = c.benchmark_group("pipeline");
    group.sample_size(10);
    for faces in [250u32, 1000, 2000] {
        let options = GenerateOptions {
            faces: Some(faces),
            ..GenerateOptions::default()
        };
        let run = || {
            pipeline
                .generate(&cloud.points, &cloud.normals, &options, &mut |_| true)
                .unwrap()
        };
        let once = run();
        let stages: Vec<String> = once
            .stage_seconds
            .iter()
            .map(|(s, t)| format!("{} {t:.3}", s.as_str()))
            .collect();
        let levels: Vec<String> = once
            .level_seconds
            .iter()
            .map(|t| format!("{t:.3}"))
            .collect();
        eprintln!(
            "faces {faces}: {} vertices, {} faces; stages (s): {}; levels (s): {}",
            once.mesh.positions.len(),
            once.mesh.faces.len(),
            stages.join(", "),
            levels.join(" ")
        );
        group.bench_with_input(BenchmarkId::new("generate", faces), &faces, |b, _| {
            b.iter(|| black_box(run()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
