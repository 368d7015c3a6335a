//! Edge decoding against a plain `f32` matrix product of the same shape
//! (`V x 32` times `32 x V`, tile by tile into a reused `tile x V` buffer),
//! and face decoding on a 5k-vertex mesh graph.
//!
//! `cargo bench -p nexus-core --bench topology`

use core::hint::black_box;
use core::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nexus_core::metrics::mesh_topology;
use nexus_core::rng::Rng;
use nexus_core::topology::{decode_edges, decode_faces, DecodeOptions};

/// Edge embedding width `ce`, as in the benchmark target.
const WIDTH: usize = 32;
/// Wanted positive pairs per vertex (an artist mesh has about 6).
const EDGES_PER_VERTEX: f64 = 6.0;
/// Rows per tile of the baseline product (the decoder's default too).
const TILE: usize = 128;

/// Gaussian embeddings whose temporal half is scaled so that about
/// `EDGES_PER_VERTEX` pairs per vertex are space-like: the scale is the
/// matching quantile of `|ds|^2 / |dt|^2` over sampled pairs.
fn embeddings(v: usize, rng: &mut Rng) -> Vec<f32> {
    let h = WIDTH / 2;
    let mut z = vec![0.0f32; v * WIDTH];
    rng.fill_normal(&mut z);
    let samples = 400_000;
    let mut ratios: Vec<f64> = (0..samples)
        .map(|_| {
            let (i, j) = (rng.below(v as u64) as usize, rng.below(v as u64) as usize);
            let d = |k: usize| (z[i * WIDTH + k] - z[j * WIDTH + k]) as f64;
            let s: f64 = (0..h).map(|k| d(k) * d(k)).sum();
            let t: f64 = (h..WIDTH).map(|k| d(k) * d(k)).sum();
            s / t.max(1e-30)
        })
        .collect();
    ratios.sort_by(|a, b| a.total_cmp(b));
    let p = EDGES_PER_VERTEX / (v - 1) as f64;
    let q = ratios[((1.0 - p) * samples as f64) as usize];
    let scale = q.sqrt() as f32;
    for (k, x) in z.iter_mut().enumerate() {
        if k % WIDTH >= h {
            *x *= scale;
        }
    }
    z
}

/// The baseline: the full `V x V` product `Z (J Z)^T`, a row tile at a time
/// (i-k-j loop order, which autovectorizes over `j`), summed so it is not
/// optimized away.
fn plain_matmul(a: &[f32], bt: &[f32], v: usize, buf: &mut [f32]) -> f32 {
    let mut total = 0.0f32;
    for i0 in (0..v).step_by(TILE) {
        let rows = TILE.min(v - i0);
        let out = &mut buf[..rows * v];
        out.fill(0.0);
        for r in 0..rows {
            let row = &mut out[r * v..(r + 1) * v];
            for k in 0..WIDTH {
                let x = a[(i0 + r) * WIDTH + k];
                for (o, &b) in row.iter_mut().zip(&bt[k * v..(k + 1) * v]) {
                    *o += x * b;
                }
            }
        }
        total += out.iter().sum::<f32>();
    }
    total
}

fn bench_edges(c: &mut Criterion) {
    let mut group = c.benchmark_group("topology");
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    let mut rng = Rng::new(1);
    for v in [1000usize, 5000, 10_000] {
        let z = embeddings(v, &mut rng);
        let opts = DecodeOptions::default();
        let found = decode_edges(&z, WIDTH, &opts).expect("decodable");
        eprintln!(
            "V = {v}: {} edges ({:.2} per vertex)",
            found.len(),
            2.0 * found.len() as f64 / v as f64
        );
        // (J z)^T: 32 x V, row-major.
        let mut bt = vec![0.0f32; WIDTH * v];
        for i in 0..v {
            for k in 0..WIDTH {
                let sign = if k < WIDTH / 2 { 1.0 } else { -1.0 };
                bt[k * v + i] = sign * z[i * WIDTH + k];
            }
        }
        let mut buf = vec![0.0f32; TILE * v];
        group.bench_with_input(BenchmarkId::new("decode_edges", v), &v, |b, _| {
            b.iter(|| decode_edges(black_box(&z), WIDTH, &opts).expect("decodable"))
        });
        group.bench_with_input(BenchmarkId::new("plain_matmul", v), &v, |b, &v| {
            b.iter(|| plain_matmul(black_box(&z), black_box(&bt), v, &mut buf))
        });
    }
    group.finish();
}

/// A `n x n` grid of vertices, two triangles per cell.
fn grid_faces(n: u32) -> Vec<[u32; 3]> {
    let mut f = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let i = y * n + x;
            f.push([i, i + 1, i + n + 1]);
            f.push([i, i + n + 1, i + n]);
        }
    }
    f
}

fn bench_faces(c: &mut Criterion) {
    let mut group = c.benchmark_group("topology");
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    let n = 71; // 5041 vertices
    let v = (n * n) as usize;
    let edges = mesh_topology(&grid_faces(n)).edges;
    let mut rng = Rng::new(2);
    let mut zf = vec![0.0f32; v * WIDTH];
    rng.fill_normal(&mut zf);
    let opts = DecodeOptions::default();
    let faces = decode_faces(&zf, WIDTH, &edges, &opts).expect("decodable");
    eprintln!(
        "faces: {} vertices, {} edges, {} kept faces",
        v,
        edges.len(),
        faces.len()
    );
    group.bench_function(BenchmarkId::new("decode_faces", v), |b| {
        b.iter(|| decode_faces(black_box(&zf), WIDTH, &edges, &opts).expect("decodable"))
    });
    group.finish();
}

criterion_group!(benches, bench_edges, bench_faces);
criterion_main!(benches);
