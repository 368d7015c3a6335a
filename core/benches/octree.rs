//! Octree encode and decode throughput at 10^3 to 10^6 vertices.
//!
//! Input cells are random points on a sphere quantized at depth 9 and
//! shuffled (so encoding pays for the Morton sort), the shape of real vertex
//! sets: a surface, not a filled volume.

use core::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nexus_core::{mesh::quantize_point, octree::encode_octree, Rng};

fn sphere_cells(n: usize, depth: u8, rng: &mut Rng) -> Vec<[u32; 3]> {
    (0..n)
        .map(|_| {
            let v = [rng.next_normal(), rng.next_normal(), rng.next_normal()];
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
            quantize_point(v.map(|c| 0.95 * c / len), depth)
        })
        .collect()
}

fn bench_octree(c: &mut Criterion) {
    let mut group = c.benchmark_group("octree");
    group.sample_size(10);
    group.measurement_time(core::time::Duration::from_secs(2));
    let mut rng = Rng::new(0);
    for &n in &[1_000usize, 10_000, 100_000, 1_000_000] {
        // Depth 16 keeps a million surface points (nearly) distinct.
        let depth = if n > 100_000 { 16 } else { 9 };
        let cells = sphere_cells(n, depth, &mut rng);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::new("encode", n), &cells, |b, cells| {
            b.iter(|| encode_octree(black_box(cells), depth).unwrap())
        });
        let octree = encode_octree(&cells, depth).unwrap();
        group.throughput(Throughput::Elements(octree.vertex_count() as u64));
        group.bench_with_input(BenchmarkId::new("decode", n), &octree, |b, o| {
            b.iter(|| black_box(o).decode().unwrap())
        });
        let bytes = octree.to_bytes();
        group.bench_with_input(
            BenchmarkId::new("parse_container", n),
            &bytes,
            |b, bytes| b.iter(|| nexus_core::octree::Octree::from_bytes(black_box(bytes)).unwrap()),
        );
    }
    group.finish();
}

criterion_group!(benches, bench_octree);
criterion_main!(benches);
