//! Per-vertex normals for the GLB writer: crease-aware, so that a low-poly
//! mesh renders faceted along its sharp edges and smooth elsewhere.
//!
//! glTF has no per-corner normals, so a vertex whose faces should shade
//! differently must be split into copies. The rule, as in Blender's "smooth
//! by angle":
//!
//! - An edge shared by exactly two faces of nonzero area is *smooth* when the
//!   two face normals differ by at most the crease angle; every other edge (a
//!   sharper one, a boundary, a non-manifold edge) is a crease.
//! - Around each vertex, the faces joined through smooth edges form one
//!   smoothing group. Each group becomes one output vertex whose normal is the
//!   mean of the group's face normals weighted by the face's angle at the
//!   vertex (so it does not depend on how a flat region is triangulated);
//!   groups whose normals come out bit-identical share one copy.
//! - Faces of zero area have no normal and are left out of the edges. Their
//!   corners reuse the vertex's first copy, or, when every face at the vertex
//!   has zero area, a copy with the +z axis; vertices used by no face get +z.
//!
//! So a cube (90 degree edges) gets 24 vertices and a finely tessellated
//! sphere none extra; the output keeps the input's vertex order (copies of a
//! vertex sit together, the first where the vertex was) and its face order.
//! Every normal is finite and of unit length.

use glam::DVec3;

/// The normal written where there is no face to take one from.
const DEFAULT_NORMAL: [f32; 3] = [0.0, 0.0, 1.0];

/// A mesh with one normal per vertex, vertices split at creases.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Split {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
}

fn corners(positions: &[[f32; 3]], f: [u32; 3]) -> [DVec3; 3] {
    f.map(|i| DVec3::from(positions[i as usize].map(f64::from)))
}

/// The unit normal of each face, `None` for faces of zero area. In f64, the
/// cross product of two edges of finite f32 corners neither overflows nor
/// underflows.
fn face_normals(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<Option<DVec3>> {
    faces
        .iter()
        .map(|&f| {
            let p = corners(positions, f);
            (p[1] - p[0]).cross(p[2] - p[0]).try_normalize()
        })
        .collect()
}

/// The angle of face `f` at its corner `k`, in radians.
fn corner_angle(positions: &[[f32; 3]], f: [u32; 3], k: usize) -> f64 {
    let p = corners(positions, f);
    let (u, w) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
    u.cross(w).length().atan2(u.dot(w))
}

fn unit_f32(n: DVec3) -> [f32; 3] {
    n.as_vec3().to_array()
}

/// The smallest element of `x`'s set, halving paths on the way.
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (a, b) = (find(parent, a), find(parent, b));
    // The smaller corner becomes the root, so roots do not depend on the
    // order of the unions.
    let (lo, hi) = (a.min(b), a.max(b));
    parent[hi as usize] = lo;
}

/// The corner of face `f` at vertex `v` (`f` has distinct indices).
fn corner_at(faces: &[[u32; 3]], f: usize, v: u32) -> u32 {
    let k = faces[f].iter().position(|&i| i == v).unwrap_or(0);
    (3 * f + k) as u32
}

/// Splits `faces` at the edges sharper than `crease_degrees` and gives every
/// vertex the normal of its smoothing group (see the module doc).
///
/// The faces must index `positions` (as after [`crate::MeshData::validate`])
/// and `3 * faces.len()` must fit a `u32` (the GLB writer checks its size
/// first).
pub(crate) fn crease_normals(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    crease_degrees: f64,
) -> Split {
    debug_assert!(3 * faces.len() <= u32::MAX as usize);
    let cos_crease = crease_degrees.to_radians().cos();
    let normals = face_normals(positions, faces);

    // Undirected edges of the faces with an area, as (low, high, corner).
    let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(3 * faces.len());
    for (f, face) in faces.iter().enumerate() {
        if normals[f].is_none() {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), (3 * f + k) as u32));
        }
    }
    edges.sort_unstable();
    // Corners of one vertex joined through smooth edges share a set.
    let mut parent: Vec<u32> = (0..3 * faces.len() as u32).collect();
    let mut i = 0;
    while i < edges.len() {
        let (lo, hi, c) = edges[i];
        let run = edges[i..]
            .iter()
            .take_while(|e| (e.0, e.1) == (lo, hi))
            .count();
        if run == 2 {
            let (f, g) = (c as usize / 3, edges[i + 1].2 as usize / 3);
            // Both faces have an area (the others have no edges here).
            if let (Some(nf), Some(ng)) = (normals[f], normals[g]) {
                if nf.dot(ng) >= cos_crease {
                    for v in [lo, hi] {
                        union(&mut parent, corner_at(faces, f, v), corner_at(faces, g, v));
                    }
                }
            }
        }
        i += run;
    }
    drop(edges);

    // The corners of each vertex, in face order (a CSR table).
    let mut start = vec![0u32; positions.len() + 1];
    for &v in faces.iter().flatten() {
        start[v as usize + 1] += 1;
    }
    for v in 0..positions.len() {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut by_vertex = vec![0u32; 3 * faces.len()];
    for (c, &v) in faces.iter().flatten().enumerate() {
        by_vertex[fill[v as usize] as usize] = c as u32;
        fill[v as usize] += 1;
    }
    drop(fill);

    let mut out = Split {
        positions: Vec::with_capacity(positions.len()),
        normals: Vec::with_capacity(positions.len()),
        faces: vec![[0; 3]; faces.len()],
    };
    // Per vertex: (root, corner) pairs, and the groups as (first corner, range).
    let mut by_root: Vec<(u32, u32)> = Vec::new();
    let mut groups: Vec<(u32, usize, usize)> = Vec::new();
    // The copies made of the current vertex: (normal bits, output index).
    let mut copies: Vec<([u32; 3], u32)> = Vec::new();
    let mut zero_area: Vec<u32> = Vec::new();
    for (v, &p) in positions.iter().enumerate() {
        let mine = &by_vertex[start[v] as usize..start[v + 1] as usize];
        copies.clear();
        zero_area.clear();
        let push = |out: &mut Split, n: [f32; 3], copies: &mut Vec<([u32; 3], u32)>| {
            let bits = n.map(f32::to_bits);
            if let Some(&(_, index)) = copies.iter().find(|c| c.0 == bits) {
                return index;
            }
            let index = out.positions.len() as u32;
            out.positions.push(p);
            out.normals.push(n);
            copies.push((bits, index));
            index
        };
        if mine.is_empty() {
            push(&mut out, DEFAULT_NORMAL, &mut copies);
            continue;
        }
        by_root.clear();
        by_root.extend(mine.iter().map(|&c| (find(&mut parent, c), c)));
        by_root.sort_unstable();
        groups.clear();
        let mut g = 0;
        while g < by_root.len() {
            let root = by_root[g].0;
            let len = by_root[g..].iter().take_while(|r| r.0 == root).count();
            // The set's smallest corner is its root, so groups sort by first corner.
            groups.push((root, g, g + len));
            g += len;
        }
        groups.sort_unstable();
        for &(first, from, to) in &groups {
            let members = &by_root[from..to];
            let Some(own) = normals[first as usize / 3] else {
                zero_area.push(first);
                continue;
            };
            let sum: DVec3 = members
                .iter()
                .map(|&(_, c)| {
                    let (f, k) = (c as usize / 3, c as usize % 3);
                    corner_angle(positions, faces[f], k) * normals[f].unwrap_or(DVec3::ZERO)
                })
                .sum();
            // The faces of a group are within the crease angle of their
            // neighbours, but a long chain could still sum to nothing.
            let n = unit_f32(sum.try_normalize().unwrap_or(own));
            let index = push(&mut out, n, &mut copies);
            for m in members {
                out.faces[m.1 as usize / 3][m.1 as usize % 3] = index;
            }
        }
        for &c in &zero_area {
            let index = match copies.first() {
                Some(&(_, index)) => index,
                None => push(&mut out, DEFAULT_NORMAL, &mut copies),
            };
            out.faces[c as usize / 3][c as usize % 3] = index;
        }
    }
    out
}

/// The given normals made unit length for glTF: kept bit for bit when they
/// already are (within 1e-6), divided by their length otherwise, and a zero
/// normal replaced by the angle-weighted mean of the vertex's face normals
/// (or +z when it has no face with an area).
pub(crate) fn unit_normals(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    normals: &[[f32; 3]],
) -> Vec<[f32; 3]> {
    let mut smooth: Option<Vec<DVec3>> = None;
    normals
        .iter()
        .enumerate()
        .map(|(v, &n)| {
            let d = DVec3::from(n.map(f64::from));
            let len = d.length();
            if (len - 1.0).abs() <= 1e-6 {
                n
            } else if len > 0.0 && len.is_finite() {
                unit_f32(d / len)
            } else {
                let smooth = smooth.get_or_insert_with(|| {
                    let mut sum = vec![DVec3::ZERO; positions.len()];
                    for (&f, n) in faces.iter().zip(face_normals(positions, faces)) {
                        if let Some(n) = n {
                            for (k, &i) in f.iter().enumerate() {
                                sum[i as usize] += corner_angle(positions, f, k) * n;
                            }
                        }
                    }
                    sum
                });
                smooth[v].try_normalize().map_or(DEFAULT_NORMAL, unit_f32)
            }
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The unit cube, two triangles per side, outward winding.
    pub(crate) fn cube() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let positions = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, facing -z
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let faces = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (positions, faces)
    }

    /// A UV sphere: `rings` latitude bands of `segments` quads, poles shared.
    pub(crate) fn sphere(rings: u32, segments: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut positions = vec![[0.0, 0.0, 1.0]];
        for r in 1..rings {
            let theta = std::f64::consts::PI * f64::from(r) / f64::from(rings);
            for s in 0..segments {
                let phi = std::f64::consts::TAU * f64::from(s) / f64::from(segments);
                positions.push(
                    [
                        theta.sin() * phi.cos(),
                        theta.sin() * phi.sin(),
                        theta.cos(),
                    ]
                    .map(|c| c as f32),
                );
            }
        }
        positions.push([0.0, 0.0, -1.0]);
        let south = positions.len() as u32 - 1;
        let at = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
        let mut faces = Vec::new();
        for s in 0..segments {
            faces.push([0, at(1, s), at(1, s + 1)]);
            for r in 1..rings - 1 {
                let (a, b, c, d) = (at(r, s), at(r + 1, s), at(r + 1, s + 1), at(r, s + 1));
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            }
            faces.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
        }
        (positions, faces)
    }

    fn assert_unit(normals: &[[f32; 3]]) {
        for n in normals {
            let len = n.iter().map(|c| f64::from(*c).powi(2)).sum::<f64>().sqrt();
            assert!((len - 1.0).abs() < 1e-6, "{n:?} has length {len}");
        }
    }

    /// The corner positions of each face, as bits: what a renderer draws.
    fn triangles(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[[u32; 3]; 3]> {
        faces
            .iter()
            .map(|f| f.map(|i| positions[i as usize].map(f32::to_bits)))
            .collect()
    }

    #[test]
    fn a_cube_splits_into_24_vertices_with_its_side_normals() {
        let (positions, faces) = cube();
        let s = crease_normals(&positions, &faces, 40.0);
        assert_eq!(s.positions.len(), 24);
        assert_eq!(
            triangles(&s.positions, &s.faces),
            triangles(&positions, &faces)
        );
        assert_unit(&s.normals);
        // Every corner's normal is its side's axis, pointing out of the cube.
        for f in &s.faces {
            let n = s.normals[f[0] as usize];
            assert!(f.iter().all(|&i| s.normals[i as usize] == n));
            let axis = n.iter().position(|c| c.abs() == 1.0).unwrap();
            let side = s.positions[f[0] as usize][axis];
            assert_eq!(n[axis], if side == 1.0 { 1.0 } else { -1.0 }, "{n:?}");
        }
        // A crease angle above 90 degrees smooths the cube: 8 vertices.
        assert_eq!(crease_normals(&positions, &faces, 100.0).positions.len(), 8);
    }

    #[test]
    fn a_smooth_sphere_is_not_split_and_keeps_its_order() {
        let (positions, faces) = sphere(12, 24);
        let s = crease_normals(&positions, &faces, 40.0);
        assert_eq!(s.positions, positions);
        assert_eq!(s.faces, faces);
        assert_unit(&s.normals);
        // Smooth normals point outwards, close to the position itself.
        for (p, n) in s.positions.iter().zip(&s.normals) {
            let dot: f32 = (0..3).map(|a| p[a] * n[a]).sum();
            assert!(dot > 0.98, "{p:?} {n:?}");
        }
    }

    #[test]
    fn degenerate_faces_and_unused_vertices_get_finite_unit_normals() {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [2.0, 0.0, 0.0], // collinear with 0 and 1
            [5.0, 5.0, 5.0], // unused
            [7.0, 7.0, 7.0], // only in zero-area faces
        ];
        let faces = vec![[0, 1, 2], [0, 1, 3], [1, 1, 2], [5, 5, 5], [0, 0, 5]];
        let s = crease_normals(&positions, &faces, 40.0);
        assert_unit(&s.normals);
        assert!(s.normals.iter().flatten().all(|c| c.is_finite()));
        assert_eq!(
            triangles(&s.positions, &s.faces),
            triangles(&positions, &faces)
        );
        // Zero-area faces add no copies: each vertex appears once.
        assert_eq!(s.positions, positions);
        assert_eq!(s.normals[0], [0.0, 0.0, 1.0]);
        assert_eq!(s.normals[4], DEFAULT_NORMAL);
        assert_eq!(s.normals[5], DEFAULT_NORMAL);
        // All faces degenerate, or none at all.
        let s = crease_normals(&positions[..1], &[[0, 0, 0]], 40.0);
        assert_eq!(s.normals, vec![DEFAULT_NORMAL]);
        assert_eq!(crease_normals(&positions, &[], 40.0).normals.len(), 6);
    }

    #[test]
    fn extreme_coordinates_give_unit_normals() {
        let positions = vec![
            [f32::MAX, 0.0, 0.0],
            [-f32::MAX, f32::MAX, 0.0],
            [0.0, -f32::MAX, f32::MAX],
            [1e-45, 0.0, 0.0],
            [0.0, 1e-45, 0.0],
            [0.0, 0.0, 1e-45],
        ];
        let faces = vec![[0, 1, 2], [3, 4, 5]];
        let s = crease_normals(&positions, &faces, 40.0);
        assert_unit(&s.normals);
        assert_eq!(s.positions, positions);
    }

    #[test]
    fn given_normals_are_made_unit_and_zero_ones_replaced() {
        let (positions, faces) = cube();
        let mut normals = vec![[0.0, 0.0, 1.0]; 8];
        normals[1] = [0.0, 3.0, 4.0];
        normals[2] = [0.0, 0.0, 0.0];
        normals[3] = [0.6, 0.8, 0.0];
        let unit = unit_normals(&positions, &faces, &normals);
        assert_unit(&unit);
        assert_eq!(unit[0], [0.0, 0.0, 1.0]);
        assert_eq!(unit[1], [0.0, 0.6, 0.8]);
        // Already unit (to f32 precision): the same bits.
        assert_eq!(unit[3], [0.6, 0.8, 0.0]);
        // Vertex 2 = (0, 1, 0): the mean of its sides' normals, -z, +y, -x.
        let e = 1.0 / 3f32.sqrt();
        for (a, b) in unit[2].iter().zip([-e, e, -e]) {
            assert!((a - b).abs() < 1e-6, "{:?}", unit[2]);
        }
        assert_eq!(
            unit_normals(&positions[..1], &[], &[[0.0; 3]]),
            vec![DEFAULT_NORMAL]
        );
    }
}
