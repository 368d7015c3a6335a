//! Random and farthest-point sampling of surfaces, edges and point sets.
//!
//! Surface samples feed the evaluation metrics ([`crate::metrics`]) and the
//! condition point cloud; farthest point sampling picks the VecSet condition
//! encoder's queries (M of P points).
//!
//! Untrusted input: every function validates its input (finite coordinates,
//! indices in range) and returns `Err` instead of panicking. Allocation is
//! `O(count)` plus `O(faces)` or `O(edges)`; `count` is the caller's choice,
//! never read from data, and an impossible one is an `Err`, not an abort.

use alloc::vec::Vec;
use core::fmt;

use crate::math;
use crate::mesh::{check_finite, Mesh, MeshError};
use crate::rng::Rng;

/// Errors of surface, edge and farthest point sampling.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SampleError {
    /// The mesh or point set failed validation (empty, NaN, bad index).
    Mesh(MeshError),
    /// The mesh has no faces to sample.
    NoFaces,
    /// Every face has zero area, so no surface point can be drawn.
    ZeroArea {
        /// How many faces there are.
        faces: usize,
    },
    /// There are no edges to sample.
    NoEdges,
    /// Every edge has zero length.
    ZeroLength {
        /// How many edges there are.
        edges: usize,
    },
    /// An edge refers to a vertex that does not exist.
    EdgeIndexOutOfRange {
        /// The first such edge.
        edge: usize,
        /// The index past the vertices it holds.
        index: u32,
        /// How many vertices there are.
        vertex_count: usize,
    },
    /// Farthest point sampling was given no points.
    NoPoints,
    /// The farthest point sampling start index is not a point.
    StartOutOfRange {
        /// The start index given.
        start: usize,
        /// How many points there are.
        len: usize,
    },
    /// More points than a `u32` index can address.
    TooManyPoints(usize),
    /// The requested number of samples cannot be allocated.
    TooManySamples(usize),
}

impl fmt::Display for SampleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SampleError::Mesh(e) => write!(f, "cannot sample: {e}"),
            SampleError::NoFaces => f.write_str("cannot sample a surface: the mesh has no faces"),
            SampleError::ZeroArea { faces } => {
                write!(
                    f,
                    "cannot sample a surface: all {faces} faces have zero area"
                )
            }
            SampleError::NoEdges => f.write_str("cannot sample edges: there are none"),
            SampleError::ZeroLength { edges } => {
                write!(f, "cannot sample edges: all {edges} edges have zero length")
            }
            SampleError::EdgeIndexOutOfRange {
                edge,
                index,
                vertex_count,
            } => write!(
                f,
                "edge {edge} refers to vertex {index}, but there are {vertex_count} vertices"
            ),
            SampleError::NoPoints => {
                f.write_str("farthest point sampling needs at least one point")
            }
            SampleError::StartOutOfRange { start, len } => write!(
                f,
                "farthest point sampling start {start} is out of range for {len} points"
            ),
            SampleError::TooManyPoints(n) => {
                write!(f, "{n} points exceed the u32 index range")
            }
            SampleError::TooManySamples(n) => write!(f, "cannot allocate {n} samples"),
        }
    }
}

impl core::error::Error for SampleError {}

impl From<MeshError> for SampleError {
    fn from(e: MeshError) -> Self {
        SampleError::Mesh(e)
    }
}

/// Points on a surface with the unit normal of the face each was drawn from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfaceSamples {
    /// Points drawn uniformly by area.
    pub points: Vec<[f32; 3]>,
    /// Unit face normals, right-handed with respect to the stored winding.
    pub normals: Vec<[f32; 3]>,
}

fn sub64(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    core::array::from_fn(|k| a[k] as f64 - b[k] as f64)
}

fn cross64(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm64(a: [f64; 3]) -> f64 {
    math::sqrt64(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
}

/// Twice the area vector of a triangle (the cross product of two edges), in
/// f64 so that no finite f32 input overflows.
fn face_cross(p: [f32; 3], q: [f32; 3], r: [f32; 3]) -> [f64; 3] {
    cross64(sub64(q, p), sub64(r, p))
}

/// The unit normal of a face from its stored winding and its area, or `None`
/// for a zero-area face.
pub(crate) fn face_normal(p: [f32; 3], q: [f32; 3], r: [f32; 3]) -> Option<([f64; 3], f64)> {
    let c = face_cross(p, q, r);
    let len = norm64(c);
    (len > 0.0).then(|| (c.map(|x| x / len), 0.5 * len))
}

/// Cumulative weights and a draw from them: the first index whose cumulative
/// weight exceeds `u * total`. Zero-weight items are never returned, because
/// their cumulative weight equals their predecessor's.
struct Cumulative {
    sums: Vec<f64>,
    /// The last item with positive weight, for the rare `u * total == total` rounding.
    last_positive: usize,
}

impl Cumulative {
    /// `None` when the total weight is zero.
    fn new(weights: impl Iterator<Item = f64>) -> Option<Cumulative> {
        let mut sums = Vec::with_capacity(weights.size_hint().0);
        let mut total = 0.0;
        let mut last_positive = None;
        for (i, w) in weights.enumerate() {
            if w > 0.0 {
                total += w;
                last_positive = Some(i);
            }
            sums.push(total);
        }
        Some(Cumulative {
            sums,
            last_positive: last_positive?,
        })
    }

    fn draw(&self, rng: &mut Rng) -> usize {
        let total = self.sums[self.last_positive];
        let r = rng.next_f64() * total;
        self.sums
            .partition_point(|&c| c <= r)
            .min(self.last_positive)
    }
}

/// An empty vector with room for `count` items, or `Err` instead of an
/// allocation panic when `count` is absurd.
fn reserve<T>(count: usize) -> Result<Vec<T>, SampleError> {
    let mut v = Vec::new();
    v.try_reserve_exact(count)
        .map_err(|_| SampleError::TooManySamples(count))?;
    Ok(v)
}

/// `count` points drawn uniformly by area on the surface of `mesh`, with the
/// unit normal of their face.
///
/// A face is chosen with probability proportional to its area (cumulative
/// areas in f64, binary search), then a point uniformly inside it with the
/// square-root barycentric trick. Zero-area faces are never chosen.
pub fn sample_surface(
    mesh: &Mesh,
    count: usize,
    rng: &mut Rng,
) -> Result<SurfaceSamples, SampleError> {
    mesh.validate()?;
    if mesh.faces.is_empty() {
        return Err(SampleError::NoFaces);
    }
    let corners = |f: &[u32; 3]| f.map(|i| mesh.positions[i as usize]);
    let mut normals = Vec::with_capacity(mesh.faces.len());
    let areas = mesh.faces.iter().map(|f| {
        let [p, q, r] = corners(f);
        let (n, area) = face_normal(p, q, r).unwrap_or(([0.0; 3], 0.0));
        normals.push(n.map(|x| x as f32));
        area
    });
    let cumulative = Cumulative::new(areas).ok_or(SampleError::ZeroArea {
        faces: mesh.faces.len(),
    })?;
    let mut out = SurfaceSamples {
        points: reserve(count)?,
        normals: reserve(count)?,
    };
    for _ in 0..count {
        let face = cumulative.draw(rng);
        let [p, q, r] = corners(&mesh.faces[face]);
        let s = math::sqrt64(rng.next_f64());
        let u = rng.next_f64();
        let (wp, wq, wr) = (1.0 - s, s * (1.0 - u), s * u);
        out.points.push(core::array::from_fn(|k| {
            (wp * p[k] as f64 + wq * q[k] as f64 + wr * r[k] as f64) as f32
        }));
        out.normals.push(normals[face]);
    }
    Ok(out)
}

/// `count` points drawn uniformly by length on the segments `edges` over
/// `positions`. Zero-length edges are never chosen.
pub fn sample_edges(
    positions: &[[f32; 3]],
    edges: &[[u32; 2]],
    count: usize,
    rng: &mut Rng,
) -> Result<Vec<[f32; 3]>, SampleError> {
    check_finite(positions)?;
    for (edge, e) in edges.iter().enumerate() {
        if let Some(&index) = e.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(SampleError::EdgeIndexOutOfRange {
                edge,
                index,
                vertex_count: positions.len(),
            });
        }
    }
    if edges.is_empty() {
        return Err(SampleError::NoEdges);
    }
    let ends = |e: &[u32; 2]| e.map(|i| positions[i as usize]);
    let lengths = edges.iter().map(|e| {
        let [a, b] = ends(e);
        norm64(sub64(b, a))
    });
    let cumulative =
        Cumulative::new(lengths).ok_or(SampleError::ZeroLength { edges: edges.len() })?;
    let mut out = reserve(count)?;
    for _ in 0..count {
        let [a, b] = ends(&edges[cumulative.draw(rng)]);
        let u = rng.next_f64();
        out.push(core::array::from_fn(|k| {
            (a[k] as f64 + u * (b[k] as f64 - a[k] as f64)) as f32
        }));
    }
    Ok(out)
}

fn dist2_64(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d = sub64(a, b);
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Farthest point sampling: the indices of `count` points of `points`, the
/// first being `start` and each next one the point farthest (Euclidean) from
/// those already chosen. `O(N * count)` time, `O(N)` memory.
///
/// Deterministic: ties go to the lowest index. When `count > N` the result
/// is clamped to all `N` points (every point is chosen once), so callers that
/// need exactly `count` queries must pad themselves. Exact duplicates are
/// chosen last, once every distinct position has been taken.
pub fn farthest_point_sampling(
    points: &[[f32; 3]],
    count: usize,
    start: usize,
) -> Result<Vec<u32>, SampleError> {
    check_finite(points)?;
    if points.is_empty() {
        return Err(SampleError::NoPoints);
    }
    if points.len() > u32::MAX as usize {
        return Err(SampleError::TooManyPoints(points.len()));
    }
    if start >= points.len() {
        return Err(SampleError::StartOutOfRange {
            start,
            len: points.len(),
        });
    }
    let count = count.min(points.len());
    if count == 0 {
        return Ok(Vec::new());
    }
    let mut min_d2 = alloc::vec![f64::INFINITY; points.len()];
    Ok(farthest_points(
        points,
        &mut min_d2,
        start,
        count,
        f64::NEG_INFINITY,
    ))
}

/// The input points that cover the gaps of a vertex set: farthest point
/// sampling of `points` continued from `vertices`, until every point lies
/// within `radius` of a vertex or a chosen point, or `max_added` are chosen.
/// The generated vertices of a learned stage can leave parts of the surface
/// bare; this gives those parts vertices, and nothing else. `O(N * added)`
/// time after an `O(N log V)` k-d tree query, deterministic as
/// [`farthest_point_sampling`].
pub fn cover_points(
    points: &[[f32; 3]],
    vertices: &[[f32; 3]],
    radius: f32,
    max_added: usize,
) -> Result<Vec<u32>, SampleError> {
    check_finite(points)?;
    if points.len() > u32::MAX as usize {
        return Err(SampleError::TooManyPoints(points.len()));
    }
    let r = f64::from(radius.max(0.0));
    let stop = r * r;
    let mut min_d2: Vec<f64> = match crate::spatial::KdTree::new(vertices) {
        Ok(tree) => points.iter().map(|&p| tree.nearest(p).1).collect(),
        // no vertices (or not finite ones): everything is a gap
        Err(_) => alloc::vec![f64::INFINITY; points.len()],
    };
    let Some(first) = farthest(&min_d2).filter(|&(d2, _)| d2 > stop) else {
        return Ok(Vec::new());
    };
    Ok(farthest_points(
        points,
        &mut min_d2,
        first.1,
        max_added,
        stop,
    ))
}

/// The largest entry and its lowest index, `None` when all are chosen (-1).
fn farthest(min_d2: &[f64]) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, &m) in min_d2.iter().enumerate() {
        if m >= 0.0 && best.is_none_or(|b| m > b.0) {
            best = Some((m, i));
        }
    }
    best
}

/// Farthest point sampling from `next`, given each point's squared distance
/// to what is already chosen: at most `count` picks, stopping once the
/// farthest point is within `sqrt(stop)`.
fn farthest_points(
    points: &[[f32; 3]],
    min_d2: &mut [f64],
    mut next: usize,
    count: usize,
    stop: f64,
) -> Vec<u32> {
    let mut chosen = Vec::with_capacity(count.min(points.len()));
    while chosen.len() < count {
        chosen.push(next as u32);
        let c = points[next];
        // chosen points hold -1, so that they are never picked again, even
        // among duplicates at distance 0
        min_d2[next] = -1.0;
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for (i, (p, m)) in points.iter().zip(min_d2.iter_mut()).enumerate() {
            if *m >= 0.0 {
                *m = m.min(dist2_64(*p, c));
            }
            if *m > best.0 {
                best = (*m, i);
            }
        }
        if best.1 == usize::MAX || best.0 <= stop {
            break;
        }
        next = best.1;
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use alloc::vec;
    use proptest::prelude::*;

    fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    /// Two triangles in the z = 0 plane: A = (0,0)-(1,0)-(0,1), area 1/2,
    /// counter-clockwise seen from +z; B = (2,0)-(2,3)-(3,0), area 3/2,
    /// clockwise seen from +z. Disjoint, so a point tells its triangle.
    fn two_triangles() -> Mesh {
        Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [2.0, 0.0, 0.0],
                [2.0, 3.0, 0.0],
                [3.0, 0.0, 0.0],
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        )
        .unwrap()
    }

    #[test]
    fn surface_samples_follow_area_lie_on_faces_and_carry_winding_normals() {
        let mesh = two_triangles();
        let n = 40_000;
        let s = sample_surface(&mesh, n, &mut Rng::new(3)).unwrap();
        assert_eq!((s.points.len(), s.normals.len()), (n, n));
        let mut in_b = 0usize;
        for (p, nrm) in s.points.iter().zip(&s.normals) {
            assert_eq!(p[2], 0.0);
            let [x, y, _] = *p;
            if x <= 1.0 {
                // Triangle A: x, y >= 0, x + y <= 1; normal +z.
                assert!(x >= 0.0 && y >= 0.0 && x + y <= 1.0 + 1e-6, "{p:?}");
                assert_eq!(*nrm, [0.0, 0.0, 1.0]);
            } else {
                // Triangle B: x >= 2, y >= 0, (x - 2) + y / 3 <= 1; normal -z.
                assert!(
                    x >= 2.0 && y >= 0.0 && (x - 2.0) + y / 3.0 <= 1.0 + 1e-6,
                    "{p:?}"
                );
                assert_eq!(*nrm, [0.0, 0.0, -1.0]);
                in_b += 1;
            }
        }
        // B holds 3/4 of the area; binomial sd = sqrt(n * 3/16) ~ 87.
        let expected = 0.75 * n as f64;
        assert!((in_b as f64 - expected).abs() < 5.0 * 87.0, "{in_b}");
    }

    #[test]
    fn surface_samples_are_uniform_within_a_triangle() {
        // On triangle A the density is uniform, so the region x + y <= 1/2
        // holds a quarter of the samples, and x <= 1/2 holds 3/4.
        let mesh = Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let n = 40_000;
        let s = sample_surface(&mesh, n, &mut Rng::new(9)).unwrap();
        let near = s.points.iter().filter(|p| p[0] + p[1] <= 0.5).count() as f64;
        let left = s.points.iter().filter(|p| p[0] <= 0.5).count() as f64;
        // sd = sqrt(n p (1 - p)) ~ 87 for p = 1/4 and 3/4.
        assert!((near - 0.25 * n as f64).abs() < 5.0 * 87.0, "{near}");
        assert!((left - 0.75 * n as f64).abs() < 5.0 * 87.0, "{left}");
    }

    #[test]
    fn degenerate_faces_are_never_chosen_and_normals_are_unit() {
        // A tilted triangle between two zero-area faces (a repeated index and
        // three collinear points).
        let mesh = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 1.0],
                [0.0, 2.0, 0.0],
                [2.0, 0.0, 2.0],
            ],
            vec![[0, 0, 1], [0, 1, 2], [0, 1, 3]],
        )
        .unwrap();
        let s = sample_surface(&mesh, 2000, &mut Rng::new(1)).unwrap();
        // (1,0,1) x (0,2,0) = (-2, 0, 2), so the unit normal is (-1, 0, 1)/sqrt 2.
        let h = core::f32::consts::FRAC_1_SQRT_2;
        for (p, n) in s.points.iter().zip(&s.normals) {
            assert!((dot(*n, *n) - 1.0).abs() < 1e-6);
            assert!((n[0] + h).abs() < 1e-6 && n[1] == 0.0 && (n[2] - h).abs() < 1e-6);
            // On the plane x = z, inside the triangle's projection.
            assert!((p[0] - p[2]).abs() < 1e-6 && p[1] >= 0.0 && p[0] + p[1] / 2.0 <= 1.0 + 1e-6);
        }
    }

    #[test]
    fn sampling_is_reproducible_from_the_seed() {
        let mesh = two_triangles();
        let a = sample_surface(&mesh, 100, &mut Rng::new(5)).unwrap();
        let b = sample_surface(&mesh, 100, &mut Rng::new(5)).unwrap();
        let c = sample_surface(&mesh, 100, &mut Rng::new(6)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let e = sample_edges(&mesh.positions, &[[0, 1], [3, 4]], 50, &mut Rng::new(5)).unwrap();
        let f = sample_edges(&mesh.positions, &[[0, 1], [3, 4]], 50, &mut Rng::new(5)).unwrap();
        assert_eq!(e, f);
    }

    #[test]
    fn surface_rejects_bad_meshes() {
        let mut rng = Rng::new(0);
        assert_eq!(
            sample_surface(&Mesh::default(), 1, &mut rng),
            Err(SampleError::Mesh(MeshError::Empty))
        );
        let points = Mesh::new(vec![[0.0; 3]; 3], vec![]).unwrap();
        assert_eq!(
            sample_surface(&points, 1, &mut rng),
            Err(SampleError::NoFaces)
        );
        let flat = Mesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2], [2, 1, 0]]).unwrap();
        assert_eq!(
            sample_surface(&flat, 1, &mut rng),
            Err(SampleError::ZeroArea { faces: 2 })
        );
        let nan = Mesh {
            positions: vec![[0.0; 3], [f32::NAN, 0.0, 0.0], [0.0; 3]],
            faces: vec![[0, 1, 2]],
        };
        assert_eq!(
            sample_surface(&nan, 1, &mut rng),
            Err(SampleError::Mesh(MeshError::NonFinite { vertex: 1 }))
        );
        let bad_index = Mesh {
            positions: vec![[0.0; 3]; 3],
            faces: vec![[0, 1, 7]],
        };
        assert!(matches!(
            sample_surface(&bad_index, 1, &mut rng),
            Err(SampleError::Mesh(MeshError::IndexOutOfRange {
                index: 7,
                ..
            }))
        ));
        assert_eq!(
            sample_surface(&two_triangles(), usize::MAX, &mut rng),
            Err(SampleError::TooManySamples(usize::MAX))
        );
        // Huge but finite coordinates do not overflow the f64 areas.
        let big = Mesh::new(
            vec![[0.0; 3], [f32::MAX, 0.0, 0.0], [0.0, f32::MAX, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let s = sample_surface(&big, 10, &mut rng).unwrap();
        assert!(s.points.iter().flatten().all(|c| c.is_finite()));
        assert_eq!(s.normals[0], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn edge_samples_follow_length_and_lie_on_edges() {
        // Edge 0 along x of length 1, edge 1 along y of length 3, a zero-length
        // edge 2 that must never be chosen.
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [5.0, 3.0, 0.0],
        ];
        let n = 40_000;
        let pts = sample_edges(&pos, &[[0, 1], [2, 3], [1, 1]], n, &mut Rng::new(2)).unwrap();
        assert_eq!(pts.len(), n);
        let mut on_long = 0usize;
        let mut low_half = 0usize;
        for p in &pts {
            assert_eq!(p[2], 0.0);
            if p[0] == 5.0 {
                assert!((0.0..=3.0).contains(&p[1]));
                on_long += 1;
                low_half += usize::from(p[1] < 1.5);
            } else {
                assert!(p[1] == 0.0 && (0.0..=1.0).contains(&p[0]), "{p:?}");
            }
        }
        // 3/4 of the length; sd ~ 87. Within the edge, uniform: half below 1.5.
        assert!(
            (on_long as f64 - 0.75 * n as f64).abs() < 5.0 * 87.0,
            "{on_long}"
        );
        let half = on_long as f64 / 2.0;
        assert!((low_half as f64 - half).abs() < 5.0 * (on_long as f64 / 4.0).sqrt());
    }

    #[test]
    fn edges_reject_bad_input() {
        let mut rng = Rng::new(0);
        let pos = [[0.0; 3], [1.0, 0.0, 0.0]];
        assert_eq!(
            sample_edges(&pos, &[], 1, &mut rng),
            Err(SampleError::NoEdges)
        );
        assert_eq!(
            sample_edges(&pos, &[[0, 0], [1, 1]], 1, &mut rng),
            Err(SampleError::ZeroLength { edges: 2 })
        );
        assert_eq!(
            sample_edges(&pos, &[[0, 1], [1, 2]], 1, &mut rng),
            Err(SampleError::EdgeIndexOutOfRange {
                edge: 1,
                index: 2,
                vertex_count: 2
            })
        );
        assert_eq!(
            sample_edges(
                &[[0.0; 3], [f32::INFINITY, 0.0, 0.0]],
                &[[0, 1]],
                1,
                &mut rng
            ),
            Err(SampleError::Mesh(MeshError::NonFinite { vertex: 1 }))
        );
    }

    #[test]
    fn fps_picks_the_extremes_of_a_known_configuration() {
        // A line of points 0..=10 on x plus a far outlier at y = 100.
        let mut pts: Vec<[f32; 3]> = (0..=10).map(|i| [i as f32, 0.0, 0.0]).collect();
        pts.push([5.0, 100.0, 0.0]);
        // From x = 0: the outlier (index 11) is farthest, then x = 10 (its
        // distance to {0, outlier} is 10 vs 100.1 from the outlier), then the
        // middle x = 5 (distance 5 to both ends; x = 4 and 6 are nearer).
        let idx = farthest_point_sampling(&pts, 4, 0).unwrap();
        assert_eq!(idx, vec![0, 11, 10, 5]);
        // Clamped: asking for more returns every point exactly once.
        let mut all = farthest_point_sampling(&pts, 100, 3).unwrap();
        assert_eq!(all[0], 3);
        all.sort_unstable();
        assert_eq!(all, (0..12).collect::<Vec<u32>>());
        assert!(farthest_point_sampling(&pts, 0, 0).unwrap().is_empty());
    }

    #[test]
    fn fps_breaks_ties_by_lowest_index_and_takes_duplicates_last() {
        // The corners of a square, its centre and a duplicate of the centre.
        let pts = [
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
            [1.0, -1.0, 0.0],
            [-1.0, -1.0, 0.0],
            [0.0, 0.0, 0.0],
        ];
        // From corner 1: its opposite 4 (distance^2 8), then corners 2 and 3
        // (4 from both chosen; the lower index first), then the centre and
        // its duplicate (2 from every corner; the duplicate last).
        let idx = farthest_point_sampling(&pts, 6, 1).unwrap();
        assert_eq!(idx, vec![1, 4, 2, 3, 0, 5]);
        // From the centre, all corners tie at distance^2 2, which is also
        // their distance to the centre after any corner is chosen.
        let idx = farthest_point_sampling(&pts, 6, 0).unwrap();
        assert_eq!(idx, vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn fps_rejects_bad_input() {
        assert_eq!(
            farthest_point_sampling(&[], 1, 0),
            Err(SampleError::NoPoints)
        );
        assert_eq!(
            farthest_point_sampling(&[[0.0; 3]], 1, 1),
            Err(SampleError::StartOutOfRange { start: 1, len: 1 })
        );
        assert_eq!(
            farthest_point_sampling(&[[f32::NAN; 3]], 1, 0),
            Err(SampleError::Mesh(MeshError::NonFinite { vertex: 0 }))
        );
    }

    #[test]
    fn cover_fills_the_bare_stretch_of_a_line() {
        // Points 0..=20 on x; vertices cover 0..=5 only.
        let pts: Vec<[f32; 3]> = (0..=20).map(|i| [i as f32, 0.0, 0.0]).collect();
        let vertices = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]];
        // Within 3: the farthest point 20 first, then 12 (7 from 5; its tie
        // 13 is 7 from 20, and the lower index wins), then the middles of
        // the gaps left, until every point is within 3.
        let added = cover_points(&pts, &vertices, 3.0, 100).unwrap();
        assert_eq!(added[..2], [20, 12]);
        let mut all: Vec<f32> = vertices.iter().map(|v| v[0]).collect();
        all.extend(added.iter().map(|&i| pts[i as usize][0]));
        for p in &pts {
            let gap = all
                .iter()
                .map(|v| (v - p[0]).abs())
                .fold(f32::MAX, f32::min);
            assert!(gap <= 3.0, "{p:?} is {gap} from the vertices");
        }
        // nothing on the covered part: every added point lies beyond x = 5
        assert!(added.iter().all(|&i| i > 5), "{added:?}");
        // the cap holds, and a covered set gets nothing
        assert_eq!(cover_points(&pts, &vertices, 3.0, 1).unwrap(), vec![20]);
        assert!(cover_points(&pts, &vertices, 20.0, 100).unwrap().is_empty());
        assert!(cover_points(&pts, &vertices, 3.0, 0).unwrap().is_empty());
        // no vertices: the plain farthest point sampling from point 0
        assert_eq!(
            cover_points(&pts, &[], 0.5, 3).unwrap(),
            farthest_point_sampling(&pts, 3, 0).unwrap()
        );
        assert!(matches!(
            cover_points(&[[f32::NAN; 3]], &vertices, 1.0, 1),
            Err(SampleError::Mesh(_))
        ));
    }

    proptest! {
        #[test]
        fn fps_matches_a_brute_force_reference(
            pts in proptest::collection::vec(proptest::array::uniform3(-4i8..4), 1..40),
            count in 0usize..50,
            start_seed in 0usize..1000,
        ) {
            let pts: Vec<[f32; 3]> = pts.iter().map(|p| p.map(f32::from)).collect();
            let start = start_seed % pts.len();
            let got = farthest_point_sampling(&pts, count, start).unwrap();
            // Reference: recompute each step's distances to the chosen set
            // from scratch (integer coordinates, so squared distances are exact).
            let d2 = |a: &[f32; 3], b: &[f32; 3]| -> i64 {
                (0..3).map(|k| { let d = (a[k] - b[k]) as i64; d * d }).sum()
            };
            let mut want = vec![start as u32];
            while want.len() < count.min(pts.len()) {
                let mut best: Option<(i64, usize)> = None;
                for (i, p) in pts.iter().enumerate() {
                    if want.contains(&(i as u32)) { continue; }
                    let m = want.iter().map(|&j| d2(p, &pts[j as usize])).min().unwrap();
                    if best.is_none_or(|(bd, _)| m > bd) { best = Some((m, i)); }
                }
                want.push(best.unwrap().1 as u32);
            }
            want.truncate(count.min(pts.len()));
            prop_assert_eq!(got, want);
        }
    }
}
