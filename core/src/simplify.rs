//! Mesh simplification by quadric error edge collapse (Garland and Heckbert
//! 1997): each vertex carries the sum of the squared distances to the planes
//! of its faces, and the edge whose merged vertex strays least from those
//! planes collapses first. Flat parts lose their vertices first, corners
//! and creases keep theirs, which is how an artist spends a face budget.
//!
//! A collapse is refused when it would make the mesh non-manifold (the link
//! condition), flip or flatten a face, or join two boundaries through the
//! inside; boundary edges carry a plane across them, so open borders keep
//! their shape. Face winding is kept.

use alloc::collections::BinaryHeap;
use alloc::vec::Vec;
use core::cmp::Reverse;
use core::fmt;

use crate::math;
use crate::mesh::{Mesh, MeshError};

/// Eigenvalues of a quadric below this share of its largest are treated as
/// zero when its minimum is sought: along them the planes say nothing (a
/// flat or a crease direction), and the point stays at the anchor there.
const EIGEN_CUT: f64 = 1e-3;

/// Weight of the plane across a boundary edge, times its squared length
/// (a face's plane weighs its area). On the 27 val meshes under 300 faces,
/// simplified from 300: CD 0.0156 at 1, 0.0169 at 10, 0.0174 at 100, and
/// 0.0170 without these planes (HD 0.115, 0.117, 0.117, 0.146): a heavier
/// border pins the holes the decoding left and bends the rest around them.
const BOUNDARY_WEIGHT: f64 = 1.0;

/// A merged face whose normal turns by more than this (cosine) is a flip.
const MIN_NORMAL_COSINE: f64 = 0.2;

/// Why [`simplify`] refused its input.
#[derive(Debug, Clone, PartialEq)]
pub enum SimplifyError {
    /// The mesh failed validation (empty, NaN, bad index).
    Mesh(MeshError),
}

impl fmt::Display for SimplifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimplifyError::Mesh(e) => write!(f, "cannot simplify: {e}"),
        }
    }
}

impl core::error::Error for SimplifyError {}

/// A symmetric 4x4 quadric, the upper triangle row by row.
type Quadric = [f64; 10];

fn plane_quadric(n: [f64; 3], d: f64, w: f64) -> Quadric {
    let v = [n[0], n[1], n[2], d];
    let mut q = [0.0; 10];
    let mut k = 0;
    for i in 0..4 {
        for j in i..4 {
            q[k] = w * v[i] * v[j];
            k += 1;
        }
    }
    q
}

fn add(q: &mut Quadric, r: &Quadric) {
    for (a, b) in q.iter_mut().zip(r) {
        *a += b;
    }
}

/// `[x 1] Q [x 1]^T`.
fn error(q: &Quadric, x: [f64; 3]) -> f64 {
    let [a11, a12, a13, a14, a22, a23, a24, a33, a34, a44] = *q;
    let [x, y, z] = x;
    a11 * x * x
        + a22 * y * y
        + a33 * z * z
        + 2.0 * (a12 * x * y + a13 * x * z + a23 * y * z)
        + 2.0 * (a14 * x + a24 * y + a34 * z)
        + a44
}

/// The minimum of the quadric nearest to `anchor`: `anchor` moved along the
/// eigen-directions of its 3x3 part that are not cut by [`EIGEN_CUT`].
fn minimum(q: &Quadric, anchor: [f64; 3]) -> [f64; 3] {
    let a = [[q[0], q[1], q[2]], [q[1], q[4], q[5]], [q[2], q[5], q[7]]];
    let b = [-q[3], -q[6], -q[8]];
    let (values, vectors) = symmetric_eigen(a);
    let largest = values.iter().fold(0.0f64, |m, &l| m.max(l));
    if largest <= 0.0 {
        return anchor;
    }
    let aa = mat_vec(&a, anchor);
    let r = sub(b, aa);
    let mut x = anchor;
    for (l, u) in values.iter().zip(&vectors) {
        if *l > EIGEN_CUT * largest {
            let t = dot(*u, r) / l;
            for k in 0..3 {
                x[k] += t * u[k];
            }
        }
    }
    x
}

/// Eigenvalues and unit eigenvectors of a symmetric 3x3 matrix, by cyclic
/// Jacobi rotations (a few sweeps at this size).
fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..32 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let scale = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-24 * scale.max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let sign = if theta >= 0.0 { 1.0 } else { -1.0 };
            let t = sign / (theta.abs() + math::sqrt64(theta * theta + 1.0));
            let cos = 1.0 / math::sqrt64(t * t + 1.0);
            let sin = t * cos;
            // a <- J^T a J, v <- v J for the rotation J in the (p, q) plane
            for row in &mut a {
                let (akp, akq) = (row[p], row[q]);
                row[p] = cos * akp - sin * akq;
                row[q] = sin * akp + cos * akq;
            }
            let (rp, rq) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = cos * rp[k] - sin * rq[k];
                a[q][k] = sin * rp[k] + cos * rq[k];
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = cos * vp - sin * vq;
                row[q] = sin * vp + cos * vq;
            }
        }
    }
    let values = [a[0][0], a[1][1], a[2][2]];
    let vectors = core::array::from_fn(|k| [v[0][k], v[1][k], v[2][k]]);
    (values, vectors)
}

fn mat_vec(a: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    core::array::from_fn(|i| a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2])
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    math::sqrt64(dot(a, a))
}

/// Twice the area vector of a triangle.
fn area_vector(p: [[f64; 3]; 3]) -> [f64; 3] {
    cross(sub(p[1], p[0]), sub(p[2], p[0]))
}

/// A queued collapse: (error bits, the edge's ends, their stamps then).
type Candidate = Reverse<(u64, u32, u32, u32, u32)>;

/// The working state of one simplification.
struct Collapser {
    pos: Vec<[f64; 3]>,
    quadric: Vec<Quadric>,
    faces: Vec<[u32; 3]>,
    face_alive: Vec<bool>,
    /// Faces around each vertex (dead ones dropped as they are met).
    around: Vec<Vec<u32>>,
    vertex_alive: Vec<bool>,
    /// Bumped whenever a vertex moves, so that stale heap entries are skipped.
    stamp: Vec<u32>,
    live_faces: usize,
    heap: BinaryHeap<Candidate>,
}

impl Collapser {
    fn new(mesh: &Mesh) -> Collapser {
        let n = mesh.positions.len();
        let pos: Vec<[f64; 3]> = mesh.positions.iter().map(|p| p.map(f64::from)).collect();
        let mut around = alloc::vec![Vec::new(); n];
        let mut quadric = alloc::vec![[0.0; 10]; n];
        for (f, face) in mesh.faces.iter().enumerate() {
            for &v in face {
                around[v as usize].push(f as u32);
            }
            let p = face.map(|v| pos[v as usize]);
            let a = area_vector(p);
            let len = norm(a);
            if len > 0.0 {
                let nrm = a.map(|x| x / len);
                let q = plane_quadric(nrm, -dot(nrm, p[0]), len / 2.0);
                for &v in face {
                    add(&mut quadric[v as usize], &q);
                }
            }
        }
        let mut c = Collapser {
            pos,
            quadric,
            faces: mesh.faces.clone(),
            face_alive: alloc::vec![true; mesh.faces.len()],
            around,
            vertex_alive: alloc::vec![true; n],
            stamp: alloc::vec![0; n],
            live_faces: mesh.faces.len(),
            heap: BinaryHeap::new(),
        };
        // a plane across each boundary edge, perpendicular to its face
        for face in &mesh.faces {
            for k in 0..3 {
                let (a, b) = (face[k], face[(k + 1) % 3]);
                if c.faces_on_edge(a, b).len() == 1 {
                    let p = face.map(|v| c.pos[v as usize]);
                    let normal = area_vector(p);
                    let edge = sub(c.pos[b as usize], c.pos[a as usize]);
                    let across = cross(edge, normal);
                    let len = norm(across);
                    if len > 0.0 {
                        let u = across.map(|x| x / len);
                        let w = BOUNDARY_WEIGHT * dot(edge, edge);
                        let q = plane_quadric(u, -dot(u, c.pos[a as usize]), w);
                        add(&mut c.quadric[a as usize], &q);
                        add(&mut c.quadric[b as usize], &q);
                    }
                }
            }
        }
        for (a, b) in c.edges() {
            c.push(a, b);
        }
        c
    }

    fn live_around(&mut self, v: u32) -> Vec<u32> {
        let alive = &self.face_alive;
        self.around[v as usize].retain(|&f| alive[f as usize]);
        self.around[v as usize].clone()
    }

    fn faces_on_edge(&self, a: u32, b: u32) -> Vec<u32> {
        self.around[a as usize]
            .iter()
            .copied()
            .filter(|&f| self.face_alive[f as usize] && self.faces[f as usize].contains(&b))
            .collect()
    }

    /// The merged position of an edge and its error.
    fn target(&self, a: u32, b: u32) -> ([f64; 3], f64) {
        let mut q = self.quadric[a as usize];
        add(&mut q, &self.quadric[b as usize]);
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let mid = core::array::from_fn(|k| 0.5 * (pa[k] + pb[k]));
        let best = minimum(&q, mid);
        // the minimum may run off along a weakly constrained direction
        let reach = 2.0 * norm(sub(pa, pb));
        let mut choices = alloc::vec![pa, pb, mid];
        if norm(sub(best, mid)) <= reach {
            choices.push(best);
        }
        choices
            .into_iter()
            .map(|x| (x, error(&q, x).max(0.0)))
            .fold(
                (mid, f64::INFINITY),
                |acc, c| if c.1 < acc.1 { c } else { acc },
            )
    }

    fn push(&mut self, a: u32, b: u32) {
        let (_, cost) = self.target(a, b);
        if cost.is_finite() {
            // non-negative floats order as their bits
            let key = cost.to_bits();
            self.heap.push(Reverse((
                key,
                a,
                b,
                self.stamp[a as usize],
                self.stamp[b as usize],
            )));
        }
    }

    fn neighbours(&mut self, v: u32) -> Vec<u32> {
        let mut n: Vec<u32> = self
            .live_around(v)
            .iter()
            .flat_map(|&f| self.faces[f as usize])
            .filter(|&w| w != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    fn on_boundary(&mut self, v: u32) -> bool {
        let n = self.neighbours(v);
        n.iter().any(|&w| self.faces_on_edge(v, w).len() == 1)
    }

    /// Whether collapsing `b` into `a` at `x` keeps the mesh manifold and
    /// no face flips.
    fn can_collapse(&mut self, a: u32, b: u32, x: [f64; 3]) -> bool {
        let shared = self.faces_on_edge(a, b);
        if shared.is_empty() || shared.len() > 2 {
            return false;
        }
        // link condition: the common neighbours are the shared faces' tips
        let (na, nb) = (self.neighbours(a), self.neighbours(b));
        let common = na.iter().filter(|w| nb.binary_search(w).is_ok()).count();
        if common != shared.len() {
            return false;
        }
        // two boundaries are not joined through the inside
        if shared.len() == 2 && self.on_boundary(a) && self.on_boundary(b) {
            return false;
        }
        let mut merged: Vec<[u32; 3]> = Vec::new();
        for v in [a, b] {
            for f in self.live_around(v) {
                let face = self.faces[f as usize];
                if face.contains(&a) && face.contains(&b) {
                    continue;
                }
                let mut key = face.map(|w| if w == b { a } else { w });
                key.sort_unstable();
                merged.push(key);
                let before = area_vector(face.map(|w| self.pos[w as usize]));
                let after = area_vector(face.map(|w| {
                    if w == a || w == b {
                        x
                    } else {
                        self.pos[w as usize]
                    }
                }));
                let (lb, la) = (norm(before), norm(after));
                if la <= 1e-12 * lb.max(1e-300) || dot(before, after) < MIN_NORMAL_COSINE * lb * la
                {
                    return false;
                }
            }
        }
        // no two faces on the same corners (a tetrahedron folding flat)
        merged.sort_unstable();
        merged.windows(2).all(|w| w[0] != w[1])
    }

    fn collapse(&mut self, a: u32, b: u32, x: [f64; 3]) {
        self.pos[a as usize] = x;
        let qb = self.quadric[b as usize];
        add(&mut self.quadric[a as usize], &qb);
        for f in self.live_around(b) {
            let face = &mut self.faces[f as usize];
            if face.contains(&a) {
                self.face_alive[f as usize] = false;
                self.live_faces -= 1;
            } else {
                for w in face.iter_mut() {
                    if *w == b {
                        *w = a;
                    }
                }
                self.around[a as usize].push(f);
            }
        }
        self.around[b as usize].clear();
        self.vertex_alive[b as usize] = false;
        self.stamp[a as usize] = self.stamp[a as usize].wrapping_add(1);
        for w in self.neighbours(a) {
            self.push(a.min(w), a.max(w));
        }
    }

    fn run(&mut self, target: usize) {
        loop {
            let before = self.live_faces;
            while self.live_faces > target {
                let Some(Reverse((_, a, b, sa, sb))) = self.heap.pop() else {
                    break;
                };
                let (ua, ub) = (a as usize, b as usize);
                if !self.vertex_alive[ua]
                    || !self.vertex_alive[ub]
                    || self.stamp[ua] != sa
                    || self.stamp[ub] != sb
                {
                    continue;
                }
                let (x, _) = self.target(a, b);
                if self.can_collapse(a, b, x) {
                    self.collapse(a, b, x);
                }
            }
            // A refused edge leaves the heap; collapses around it since may
            // allow it now, so the edges are queued again while that helps.
            if self.live_faces <= target || self.live_faces == before {
                break;
            }
            self.heap.clear();
            for (a, b) in self.edges() {
                self.push(a, b);
            }
        }
    }

    /// The edges of the live faces, each once.
    fn edges(&self) -> Vec<(u32, u32)> {
        let mut edges: Vec<(u32, u32)> = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|f| *f.1)
            .flat_map(|(f, _)| {
                (0..3).map(move |k| (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3])))
            })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        edges
    }

    fn into_mesh(self) -> Mesh {
        let mut used = alloc::vec![false; self.pos.len()];
        for (face, _) in self.faces.iter().zip(&self.face_alive).filter(|f| *f.1) {
            for &v in face {
                used[v as usize] = true;
            }
        }
        // the kept vertices in their order
        let mut index = alloc::vec![u32::MAX; self.pos.len()];
        let mut positions = Vec::new();
        for (v, p) in self.pos.iter().enumerate() {
            if used[v] {
                index[v] = positions.len() as u32;
                positions.push(p.map(|x| x as f32));
            }
        }
        let faces = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|f| *f.1)
            .map(|(face, _)| face.map(|v| index[v as usize]))
            .collect();
        Mesh { positions, faces }
    }
}

/// Collapses edges of `mesh`, cheapest quadric error first, until at most
/// `target` faces remain or no collapse is allowed; unused vertices are
/// dropped, and the order of the remaining faces is kept.
pub fn simplify(mesh: &Mesh, target: usize) -> Result<Mesh, SimplifyError> {
    mesh.validate().map_err(SimplifyError::Mesh)?;
    let mut c = Collapser::new(mesh);
    c.run(target);
    Ok(c.into_mesh())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::mesh_info;

    #[test]
    fn jacobi_diagonalizes_a_symmetric_matrix() {
        let a = [[4.0, 1.0, 2.0], [1.0, 3.0, 0.5], [2.0, 0.5, 5.0]];
        let (values, vectors) = symmetric_eigen(a);
        for (l, u) in values.iter().zip(&vectors) {
            let au = mat_vec(&a, *u);
            for k in 0..3 {
                assert!((au[k] - l * u[k]).abs() < 1e-9, "{au:?} vs {l} {u:?}");
            }
            assert!((norm(*u) - 1.0).abs() < 1e-9);
        }
        assert!((values.iter().sum::<f64>() - 12.0).abs() < 1e-9);
    }

    #[test]
    fn three_planes_meet_at_their_corner() {
        let mut q = [0.0; 10];
        for (n, d) in [
            ([1.0, 0.0, 0.0], -1.0),
            ([0.0, 1.0, 0.0], -2.0),
            ([0.0, 0.0, 1.0], 0.5),
        ] {
            add(&mut q, &plane_quadric(n, d, 1.0));
        }
        let x = minimum(&q, [0.0; 3]);
        for (got, want) in x.iter().zip([1.0, 2.0, -0.5]) {
            assert!((got - want).abs() < 1e-9, "{x:?}");
        }
        assert!(error(&q, x).abs() < 1e-12);
        // one plane: the anchor moves onto it, and only across it
        let one = plane_quadric([0.0, 0.0, 1.0], -1.0, 1.0);
        let x = minimum(&one, [0.3, -0.2, 5.0]);
        assert!(
            (x[0] - 0.3).abs() < 1e-12 && (x[1] + 0.2).abs() < 1e-12 && (x[2] - 1.0).abs() < 1e-12
        );
    }

    /// An n x n grid of the unit square in z = 0, two triangles a cell,
    /// wound counter-clockwise seen from +z.
    fn grid(n: u32) -> Mesh {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                positions.push([i as f32 / n as f32, j as f32 / n as f32, 0.0]);
            }
        }
        let at = |i: u32, j: u32| j * (n + 1) + i;
        let mut faces = Vec::new();
        for j in 0..n {
            for i in 0..n {
                faces.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                faces.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        Mesh { positions, faces }
    }

    /// A cube [-1, 1]^3 with each side an n x n grid, closed and wound outwards.
    fn cube(n: u32) -> Mesh {
        let side = grid(n);
        let mut mesh = Mesh {
            positions: Vec::new(),
            faces: Vec::new(),
        };
        // (axis, sign): map the grid's (u, v) onto the side, outwards
        for (axis, sign) in [
            (0, 1.0f32),
            (0, -1.0),
            (1, 1.0),
            (1, -1.0),
            (2, 1.0),
            (2, -1.0),
        ] {
            let base = mesh.positions.len() as u32;
            for p in &side.positions {
                let (u, v) = (2.0 * p[0] - 1.0, 2.0 * p[1] - 1.0);
                let mut q = [0.0f32; 3];
                q[axis] = sign;
                q[(axis + 1) % 3] = u;
                q[(axis + 2) % 3] = v * sign;
                mesh.positions.push(q);
            }
            for f in &side.faces {
                mesh.faces.push(f.map(|v| v + base));
            }
        }
        // weld the sides' shared border vertices
        let mut unique: Vec<[f32; 3]> = Vec::new();
        let remap: Vec<u32> = mesh
            .positions
            .iter()
            .map(|p| match unique.iter().position(|q| q == p) {
                Some(i) => i as u32,
                None => {
                    unique.push(*p);
                    (unique.len() - 1) as u32
                }
            })
            .collect();
        mesh.positions = unique;
        for f in &mut mesh.faces {
            *f = f.map(|v| remap[v as usize]);
        }
        mesh
    }

    fn signed_volume(mesh: &Mesh) -> f64 {
        mesh.faces
            .iter()
            .map(|f| {
                let p = f.map(|v| mesh.positions[v as usize].map(f64::from));
                dot(p[0], cross(p[1], p[2])) / 6.0
            })
            .sum()
    }

    #[test]
    fn a_flat_grid_keeps_its_square_and_its_plane() {
        let mesh = grid(8);
        let out = simplify(&mesh, 10).unwrap();
        assert!(out.faces.len() <= 10, "{}", out.faces.len());
        assert!(out.positions.iter().all(|p| p[2].abs() < 1e-6));
        // the four corners survive (the boundary planes hold them)
        for c in [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]] {
            assert!(
                out.positions
                    .iter()
                    .any(|p| (p[0] - c[0]).abs() < 1e-5 && (p[1] - c[1]).abs() < 1e-5),
                "corner {c:?} lost: {:?}",
                out.positions
            );
        }
        // the area stays 1 and every face stays wound towards +z
        let area: f64 = out
            .faces
            .iter()
            .map(|f| area_vector(f.map(|v| out.positions[v as usize].map(f64::from)))[2] / 2.0)
            .sum();
        assert!((area - 1.0).abs() < 1e-5, "{area}");
        let info = mesh_info(&out);
        assert_eq!(info.non_manifold_edges, 0);
    }

    #[test]
    fn a_subdivided_cube_comes_back_to_its_corners() {
        let mesh = cube(4);
        assert_eq!(mesh_info(&mesh).boundary_edges, 0);
        let before = signed_volume(&mesh);
        let out = simplify(&mesh, 12).unwrap();
        assert_eq!(out.faces.len(), 12, "a cube needs 12 faces");
        assert_eq!(out.positions.len(), 8);
        for p in &out.positions {
            assert!(p.iter().all(|x| (x.abs() - 1.0).abs() < 1e-5), "{p:?}");
        }
        let info = mesh_info(&out);
        assert_eq!((info.boundary_edges, info.non_manifold_edges), (0, 0));
        assert!(
            (signed_volume(&out) - before).abs() < 1e-4,
            "winding and volume kept"
        );
    }

    #[test]
    fn a_target_above_the_face_count_changes_nothing_and_bad_meshes_are_refused() {
        let mesh = grid(3);
        assert_eq!(simplify(&mesh, 100).unwrap(), mesh);
        let bad = Mesh {
            positions: alloc::vec![[0.0; 3]; 2],
            faces: alloc::vec![[0, 1, 2]],
        };
        assert!(matches!(simplify(&bad, 0), Err(SimplifyError::Mesh(_))));
        // a tetrahedron cannot lose a face and stay a closed manifold
        let tet = Mesh {
            positions: alloc::vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0]
            ],
            faces: alloc::vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        assert_eq!(simplify(&tet, 0).unwrap().faces.len(), 4);
    }
}
