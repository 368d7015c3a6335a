//! Forward time of the topology decoder and denoiser in tract at
//! V = 256, 1024, 4096, on the shipped bundle `models/nexus-tiny`.
//! Run: `cargo bench -p nexus-engine`.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nexus_core::flow::VelocityField;
use nexus_core::Rng;
use nexus_engine::{Bundle, TopologyModels};

fn inputs(v: usize, latent: usize) -> (Vec<[f32; 3]>, Vec<f32>) {
    let mut rng = Rng::new(v as u64);
    let cells = 512.0;
    let positions = (0..v)
        .map(|_| [0; 3].map(|_| ((rng.below(512) as f32 + 0.5) / cells) * 2.0 - 1.0))
        .collect();
    let mut latents = vec![0.0; v * latent];
    rng.fill_normal(&mut latents);
    (positions, latents)
}

fn bench(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/nexus-tiny");
    let models = TopologyModels::from_bundle(&Bundle::from_dir(&dir).unwrap()).unwrap();
    let mut group = c.benchmark_group("topology");
    group.sample_size(10);
    for v in [256, 1024, 4096] {
        let (positions, latents) = inputs(v, models.dims.latent);
        group.bench_with_input(BenchmarkId::new("decoder", v), &v, |b, _| {
            b.iter(|| black_box(models.decode(&latents, &positions).unwrap()))
        });
        let mut field = models.velocity_field(&positions).unwrap();
        let mut out = vec![0.0; latents.len()];
        group.bench_with_input(BenchmarkId::new("denoiser", v), &v, |b, _| {
            b.iter(|| {
                field.velocity(&latents, 0.5, &mut out).unwrap();
                black_box(&out);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
