//! Benchmarks of the evaluation hot paths: Chamfer distance at the paper's
//! 50,000 x 50,000 points, the k-d tree build alone, and surface sampling.
//!
//! Run: `cargo bench -p nexus-core --bench metrics`

use core::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nexus_core::metrics::chamfer_distance;
use nexus_core::sample::sample_surface;
use nexus_core::spatial::KdTree;
use nexus_core::{Mesh, Rng};

const POINTS: usize = 50_000;

/// `n` points uniformly on the unit sphere centred at `centre`.
fn sphere_points(n: usize, centre: [f32; 3], rng: &mut Rng) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| loop {
            let p = [rng.next_normal(), rng.next_normal(), rng.next_normal()];
            let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if len > 1e-6 {
                break core::array::from_fn(|k| centre[k] + p[k] / len);
            }
        })
        .collect()
}

/// A UV sphere with `rings * segments * 2` triangles (poles fanned).
fn uv_sphere(rings: u32, segments: u32) -> Mesh {
    let mut positions = vec![[0.0, 0.0, 1.0]];
    for r in 1..rings {
        let theta = core::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = core::f32::consts::TAU * s as f32 / segments as f32;
            positions.push([
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ]);
        }
    }
    positions.push([0.0, 0.0, -1.0]);
    let south = positions.len() as u32 - 1;
    let at = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let mut faces = Vec::new();
    for s in 0..segments {
        faces.push([0, at(1, s), at(1, s + 1)]);
        faces.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            faces.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            faces.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    Mesh::new(positions, faces).expect("valid sphere")
}

fn metrics(c: &mut Criterion) {
    let mut rng = Rng::new(0);
    let a = sphere_points(POINTS, [0.0; 3], &mut rng);
    let b = sphere_points(POINTS, [0.02, -0.01, 0.015], &mut rng);
    let mesh = uv_sphere(32, 32);
    assert_eq!(mesh.faces.len(), 32 * 31 * 2);

    let mut group = c.benchmark_group("metrics");
    group.sample_size(10);
    group.bench_function("chamfer_distance 50k x 50k", |bench| {
        bench.iter(|| chamfer_distance(black_box(&a), black_box(&b)).expect("finite points"))
    });
    group.bench_function("kd_tree build 50k", |bench| {
        bench.iter(|| KdTree::new(black_box(&a)).expect("finite points"))
    });
    group.bench_function("sample_surface 50k on 1984 faces", |bench| {
        bench.iter(|| {
            sample_surface(black_box(&mesh), POINTS, &mut Rng::new(1)).expect("valid mesh")
        })
    });
    group.finish();
}

criterion_group!(benches, metrics);
criterion_main!(benches);
