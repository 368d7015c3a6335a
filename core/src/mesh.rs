//! Triangle meshes: validation, normalization, quantization and welding.
//!
//! Positions are `[f32; 3]` and faces `[u32; 3]` so that the same buffers
//! cross into wasm (`Float32Array`, `Uint32Array`) and Python (numpy) as-is.

use alloc::vec::Vec;
use core::fmt;

use hashbrown::HashMap;

use crate::morton::morton_encode;

/// The deepest supported quantization (a 65536^3 grid; Morton codes fit 48 bits).
pub const MAX_DEPTH: u8 = 16;
/// The default quantization depth (a 512^3 grid), as in the paper.
pub const DEFAULT_DEPTH: u8 = 9;

/// Errors of mesh validation, normalization and quantization.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum MeshError {
    /// The mesh or point set has no vertices.
    Empty,
    /// A coordinate is NaN or infinite.
    NonFinite {
        /// The first such vertex.
        vertex: usize,
    },
    /// A face refers to a vertex that does not exist.
    IndexOutOfRange {
        /// The first such face.
        face: usize,
        /// The index past the vertices it holds.
        index: u32,
        /// How many vertices there are.
        vertex_count: usize,
    },
    /// The quantization depth is outside `1..=16`.
    InvalidDepth(u8),
    /// More vertices than a `u32` index can address.
    TooManyVertices(usize),
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::Empty => f.write_str("the mesh has no vertices"),
            MeshError::NonFinite { vertex } => {
                write!(f, "vertex {vertex} has a NaN or infinite coordinate")
            }
            MeshError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            } => write!(
                f,
                "face {face} refers to vertex {index}, but the mesh has {vertex_count} vertices"
            ),
            MeshError::InvalidDepth(d) => {
                write!(f, "quantization depth {d} is outside 1..={MAX_DEPTH}")
            }
            MeshError::TooManyVertices(n) => {
                write!(f, "{n} vertices exceed the u32 index range")
            }
        }
    }
}

impl core::error::Error for MeshError {}

/// A triangle mesh. A point cloud is a mesh without faces.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, in any frame ([`normalize_positions`] maps them
    /// into `[-1, 1]^3`).
    pub positions: Vec<[f32; 3]>,
    /// Triangles as indices into `positions`.
    pub faces: Vec<[u32; 3]>,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// The least coordinate on each axis.
    pub min: [f32; 3],
    /// The greatest coordinate on each axis.
    pub max: [f32; 3],
}

impl Bounds {
    /// The box of `points`, or `None` when there are none. NaNs are ignored;
    /// call [`check_finite`] first where they matter.
    pub fn of(points: &[[f32; 3]]) -> Option<Bounds> {
        let first = *points.first()?;
        let mut b = Bounds {
            min: first,
            max: first,
        };
        for p in points {
            b.min = core::array::from_fn(|a| b.min[a].min(p[a]));
            b.max = core::array::from_fn(|a| b.max[a].max(p[a]));
        }
        Some(b)
    }

    /// The longest side.
    pub fn longest_side(&self) -> f32 {
        (0..3)
            .map(|a| self.max[a] - self.min[a])
            .fold(0.0, f32::max)
    }

    /// The midpoint of `min` and `max`, the normalization's origin.
    pub fn centre(&self) -> [f32; 3] {
        core::array::from_fn(|a| 0.5 * (self.min[a] + self.max[a]))
    }
}

/// The similarity that maps a shape into `[-1, 1]^3`: `x' = (x - centre) * scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    /// Moved to the origin: the bounding-box centre.
    pub centre: [f32; 3],
    /// `2 / longest side`, or 1 for a shape of zero extent.
    pub scale: f32,
}

impl Normalization {
    /// The normalization of `points`: bounding-box centre to the origin,
    /// longest side spanning `[-1, 1]`. A single point (zero extent) keeps
    /// scale 1, so it is only centred.
    pub fn of(points: &[[f32; 3]]) -> Result<Normalization, MeshError> {
        check_finite(points)?;
        let b = Bounds::of(points).ok_or(MeshError::Empty)?;
        let side = b.longest_side();
        let scale = if side > 0.0 && (2.0 / side).is_finite() {
            2.0 / side
        } else {
            1.0
        };
        Ok(Normalization {
            centre: b.centre(),
            scale,
        })
    }

    /// Maps a point into the normalized frame.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        core::array::from_fn(|a| (p[a] - self.centre[a]) * self.scale)
    }

    /// Maps a normalized point back to the input frame.
    pub fn invert(&self, p: [f32; 3]) -> [f32; 3] {
        core::array::from_fn(|a| p[a] / self.scale + self.centre[a])
    }
}

/// `Err(NonFinite)` for the first point with a NaN or infinite coordinate.
pub fn check_finite(points: &[[f32; 3]]) -> Result<(), MeshError> {
    match points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(vertex) => Err(MeshError::NonFinite { vertex }),
        None => Ok(()),
    }
}

/// Normalizes `points` in place (see [`Normalization::of`]) and returns the map.
pub fn normalize_positions(points: &mut [[f32; 3]]) -> Result<Normalization, MeshError> {
    let n = Normalization::of(points)?;
    for p in points.iter_mut() {
        *p = n.apply(*p);
    }
    Ok(n)
}

/// `Err(InvalidDepth)` unless `1 <= depth <= 16`.
pub fn check_depth(depth: u8) -> Result<(), MeshError> {
    if (1..=MAX_DEPTH).contains(&depth) {
        Ok(())
    } else {
        Err(MeshError::InvalidDepth(depth))
    }
}

/// The grid cell of a normalized coordinate:
/// `clamp(floor((x + 1) / 2 * 2^D), 0, 2^D - 1)` per axis. NaN maps to 0.
///
/// The arithmetic is done in f64 so that it is exact for every f32 input and
/// Python (float64 numpy) reproduces it bit for bit.
pub fn quantize_point(p: [f32; 3], depth: u8) -> [u32; 3] {
    debug_assert!((1..=MAX_DEPTH).contains(&depth));
    let cells = (1u32 << depth) as f64;
    core::array::from_fn(|a| {
        let q = crate::math::floor64((p[a] as f64 + 1.0) * 0.5 * cells);
        // `as` saturates and maps NaN to 0.
        (q.max(0.0) as u32).min((1u32 << depth) - 1)
    })
}

/// The centre of a grid cell: `((q + 0.5) / 2^D) * 2 - 1`.
pub fn dequantize_point(q: [u32; 3], depth: u8) -> [f32; 3] {
    let cells = (1u32 << depth) as f64;
    core::array::from_fn(|a| (((q[a] as f64 + 0.5) / cells) * 2.0 - 1.0) as f32)
}

/// A mesh on the quantization grid, its vertices in canonical Morton order.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantizedMesh {
    /// The quantization depth D: the grid is `2^D` cells per axis.
    pub depth: u8,
    /// Unique occupied cells, in Morton order.
    pub cells: Vec<[u32; 3]>,
    /// Faces over `cells`, degenerate and duplicate ones dropped, in input order.
    pub faces: Vec<[u32; 3]>,
    /// For each input vertex, the index of its cell in `cells`.
    pub vertex_map: Vec<u32>,
}

impl QuantizedMesh {
    /// The mesh of cell centres.
    pub fn to_mesh(&self) -> Mesh {
        Mesh {
            positions: self
                .cells
                .iter()
                .map(|&q| dequantize_point(q, self.depth))
                .collect(),
            faces: self.faces.clone(),
        }
    }
}

impl Mesh {
    /// A mesh, validated (see [`Mesh::validate`]).
    pub fn new(positions: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Mesh, MeshError> {
        let mesh = Mesh { positions, faces };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Checks that the mesh has vertices, every coordinate is finite and
    /// every face index is in range.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.positions.is_empty() {
            return Err(MeshError::Empty);
        }
        if self.positions.len() > u32::MAX as usize {
            return Err(MeshError::TooManyVertices(self.positions.len()));
        }
        check_finite(&self.positions)?;
        check_faces(&self.faces, self.positions.len())
    }

    /// A normalized copy (see [`Normalization::of`]) and the map used.
    pub fn normalized(&self) -> Result<(Mesh, Normalization), MeshError> {
        let mut mesh = self.clone();
        let n = normalize_positions(&mut mesh.positions)?;
        Ok((mesh, n))
    }
}

/// `Err(IndexOutOfRange)` for the first face index `>= vertex_count`.
pub fn check_faces(faces: &[[u32; 3]], vertex_count: usize) -> Result<(), MeshError> {
    for (face, f) in faces.iter().enumerate() {
        if let Some(&index) = f.iter().find(|&&i| i as usize >= vertex_count) {
            return Err(MeshError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            });
        }
    }
    Ok(())
}

/// Quantizes an already normalized mesh at `depth` (coordinates outside
/// `[-1, 1]` clamp to the border cells). Vertices sharing a cell merge, and
/// the cells come out in Morton order. Faces are remapped; a face with a
/// repeated index is dropped, and so is a face with the same vertex set as an
/// earlier one, whatever its winding (the first is kept).
pub fn quantize_mesh(mesh: &Mesh, depth: u8) -> Result<QuantizedMesh, MeshError> {
    check_depth(depth)?;
    mesh.validate()?;
    let keys: Vec<u64> = mesh
        .positions
        .iter()
        .map(|&p| morton_encode(quantize_point(p, depth)))
        .collect();
    let mut order: Vec<u32> = (0..keys.len() as u32).collect();
    order.sort_unstable_by_key(|&i| keys[i as usize]);
    let mut cells = Vec::new();
    let mut vertex_map = alloc::vec![0u32; keys.len()];
    let mut last = None;
    for &i in &order {
        let k = keys[i as usize];
        if last != Some(k) {
            cells.push(quantize_point(mesh.positions[i as usize], depth));
            last = Some(k);
        }
        vertex_map[i as usize] = (cells.len() - 1) as u32;
    }
    let faces = dedup_faces(mesh.faces.iter().map(|f| f.map(|i| vertex_map[i as usize])));
    Ok(QuantizedMesh {
        depth,
        cells,
        faces,
        vertex_map,
    })
}

/// Keeps the faces with three distinct indices whose vertex set was not seen
/// before, in order.
pub fn dedup_faces(faces: impl Iterator<Item = [u32; 3]>) -> Vec<[u32; 3]> {
    let mut seen = hashbrown::HashSet::new();
    faces
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .filter(|f| {
            let mut key = *f;
            key.sort_unstable();
            seen.insert(key)
        })
        .collect()
}

/// Merges vertices with exactly equal positions (`-0.0` equals `0.0`),
/// keeping first occurrences in order, and remaps the faces; degenerate and
/// duplicate faces are dropped as in [`quantize_mesh`].
pub fn weld_by_position(mesh: &Mesh) -> Mesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let remap: Vec<u32> = mesh
        .positions
        .iter()
        .map(|p| {
            // Adding 0.0 turns -0.0 into +0.0, so both weld.
            let key = p.map(|c| (c + 0.0).to_bits());
            *index.entry(key).or_insert_with(|| {
                positions.push(*p);
                (positions.len() - 1) as u32
            })
        })
        .collect();
    let faces = dedup_faces(
        mesh.faces
            .iter()
            .filter(|f| f.iter().all(|&i| (i as usize) < remap.len()))
            .map(|f| f.map(|i| remap[i as usize])),
    );
    Mesh { positions, faces }
}

/// What `nexus info` reports about a mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshInfo {
    /// All vertices, isolated ones included.
    pub vertices: usize,
    /// All faces, as stored (degenerate and repeated ones included).
    pub faces: usize,
    /// Unique undirected edges of the faces.
    pub edges: usize,
    /// Connected components of the faces (vertices joined by a face).
    pub components: usize,
    /// Vertices used by no face.
    pub isolated_vertices: usize,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with three or more faces.
    pub non_manifold_edges: usize,
    /// Edge-manifold: no edge has more than two faces.
    pub manifold: bool,
    /// Closed: faces exist and every edge has exactly two.
    pub watertight: bool,
    /// Every two-face edge is used once in each direction.
    pub consistently_oriented: bool,
    /// The box of all positions; `None` without vertices.
    pub bounds: Option<Bounds>,
}

fn find_root(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let grand = parent[parent[i as usize] as usize];
        parent[i as usize] = grand;
        i = grand;
    }
    i
}

/// The undirected edge of a half-edge `a -> b` packed as `a << 32 | b`: the
/// same packing of `min(a, b) -> max(a, b)`, the order [`mesh_info`] sorts by.
fn undirected(half_edge: u64) -> u64 {
    let (a, b) = (half_edge >> 32, half_edge & 0xFFFF_FFFF);
    (a.min(b) << 32) | a.max(b)
}

/// Whether a packed half-edge `a -> b` goes from the lower vertex up.
fn rises(half_edge: u64) -> bool {
    half_edge >> 32 < half_edge & 0xFFFF_FFFF
}

/// Counts, components and the manifold, watertight and orientation flags.
/// Faces are taken as they are (validate the mesh first for user data; out
/// of range indices are ignored here).
///
/// Memory is 8 bytes per half-edge plus 5 per vertex: the half-edges `a -> b`
/// are packed into `u64`s and sorted by their undirected edge, so each edge
/// is a run whose length is its face count, and components come from a
/// union-find over the vertices. A mesh of 2^26 vertices and 2^26 faces
/// needs about 1.9 GB (a hash map of the edges took about 4.5 GB).
pub fn mesh_info(mesh: &Mesh) -> MeshInfo {
    let n = mesh.positions.len();
    let in_range = |f: &&[u32; 3]| f.iter().all(|&i| (i as usize) < n);
    let mut half_edges: Vec<u64> = Vec::with_capacity(3 * mesh.faces.len());
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut used = alloc::vec![false; n];
    let mut any_face = false;
    for f in mesh.faces.iter().filter(in_range) {
        any_face = true;
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            used[a as usize] = true;
            if a == b {
                continue;
            }
            half_edges.push((u64::from(a) << 32) | u64::from(b));
            let (ra, rb) = (find_root(&mut parent, a), find_root(&mut parent, b));
            if ra != rb {
                parent[ra as usize] = rb;
            }
        }
    }
    half_edges.sort_unstable_by_key(|&h| undirected(h));
    let (mut edges, mut boundary_edges, mut non_manifold_edges) = (0, 0, 0);
    let mut consistently_oriented = true;
    for run in half_edges.chunk_by(|&x, &y| undirected(x) == undirected(y)) {
        edges += 1;
        match run.len() {
            1 => boundary_edges += 1,
            // Used once in each direction: one half-edge goes up, one down.
            2 => consistently_oriented &= rises(run[0]) != rises(run[1]),
            _ => non_manifold_edges += 1,
        }
    }
    drop(half_edges);
    // Unions join used vertices only, so every used set's root is used.
    let components = (0..n)
        .filter(|&i| used[i] && parent[i] as usize == i)
        .count();
    MeshInfo {
        vertices: n,
        faces: mesh.faces.len(),
        edges,
        components,
        isolated_vertices: used.iter().filter(|&&u| !u).count(),
        boundary_edges,
        non_manifold_edges,
        manifold: non_manifold_edges == 0,
        watertight: any_face && boundary_edges == 0 && non_manifold_edges == 0,
        consistently_oriented,
        bounds: Bounds::of(&mesh.positions),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;
    use proptest::prelude::*;

    #[test]
    fn validation_rejects_empty_nan_and_bad_indices() {
        assert_eq!(Mesh::new(vec![], vec![]), Err(MeshError::Empty));
        assert_eq!(
            Mesh::new(vec![[0.0; 3], [f32::NAN, 0.0, 0.0]], vec![]),
            Err(MeshError::NonFinite { vertex: 1 })
        );
        assert_eq!(
            Mesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2], [0, 1, 3]]),
            Err(MeshError::IndexOutOfRange {
                face: 1,
                index: 3,
                vertex_count: 3
            })
        );
        assert!(Mesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2]]).is_ok());
    }

    #[test]
    fn normalization_maps_longest_side_to_unit_box() {
        let mut pts = vec![[1.0, 2.0, 3.0], [5.0, 3.0, 4.0]];
        let n = normalize_positions(&mut pts).unwrap();
        assert_eq!(n.scale, 0.5);
        assert_eq!(pts[0], [-1.0, -0.25, -0.25]);
        assert_eq!(pts[1], [1.0, 0.25, 0.25]);
        assert_eq!(n.invert(pts[1]), [5.0, 3.0, 4.0]);
        // One point: centred, scale 1.
        let mut one = vec![[3.0, 3.0, 3.0]];
        assert_eq!(normalize_positions(&mut one).unwrap().scale, 1.0);
        assert_eq!(one[0], [0.0; 3]);
    }

    #[test]
    fn quantization_formula_edges() {
        assert_eq!(quantize_point([-1.0, 1.0, 0.0], 9), [0, 511, 256]);
        assert_eq!(quantize_point([-5.0, 5.0, f32::NAN], 9), [0, 511, 0]);
        // Just below a cell boundary stays in the lower cell.
        let below = (2.0f64 / 512.0 - 1.0) as f32 - f32::EPSILON;
        assert_eq!(quantize_point([below; 3], 9), [0; 3]);
        assert_eq!(dequantize_point([0, 511, 256], 9)[0], -1.0 + 1.0 / 512.0);
        assert_eq!(check_depth(0), Err(MeshError::InvalidDepth(0)));
        assert_eq!(check_depth(17), Err(MeshError::InvalidDepth(17)));
    }

    #[test]
    fn quantize_merges_and_drops_degenerate_and_duplicate_faces() {
        let mesh = Mesh::new(
            vec![
                [0.9, 0.9, 0.9],
                [-0.9, -0.9, -0.9],
                [0.9, -0.9, 0.0],
                [-0.9, -0.9, -0.9001], // same cell as vertex 1 at depth 4
            ],
            vec![[0, 1, 2], [0, 3, 2], [3, 1, 2], [2, 1, 0]],
        )
        .unwrap();
        let q = quantize_mesh(&mesh, 4).unwrap();
        assert_eq!(q.cells.len(), 3);
        // Morton order: the all-low cell comes first.
        assert_eq!(q.cells[0], quantize_point([-0.9; 3], 4));
        assert_eq!(q.vertex_map[1], q.vertex_map[3]);
        // [0,3,2] duplicates [0,1,2]; [3,1,2] is degenerate; [2,1,0] is the
        // same vertex set with the other winding.
        assert_eq!(q.faces.len(), 1);
        assert_eq!(quantize_mesh(&mesh, 0), Err(MeshError::InvalidDepth(0)));
    }

    #[test]
    fn weld_merges_exact_duplicates_only() {
        let mesh = Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [-0.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            faces: vec![[0, 1, 3], [2, 1, 3], [0, 2, 1]],
        };
        let w = weld_by_position(&mesh);
        assert_eq!(w.positions.len(), 3);
        assert_eq!(w.faces, vec![[0, 1, 2]]);
    }

    #[test]
    fn info_of_a_tetrahedron_and_a_flipped_open_pair() {
        let tet = Mesh {
            positions: vec![
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [5.0; 3],
            ],
            faces: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
        };
        let i = mesh_info(&tet);
        assert_eq!((i.vertices, i.faces, i.edges, i.components), (5, 4, 6, 1));
        assert_eq!(i.isolated_vertices, 1);
        assert!(i.manifold && i.watertight && i.consistently_oriented);
        // Two triangles on one edge with the same direction, plus a fin.
        let open = Mesh {
            positions: vec![[0.0; 3]; 5],
            faces: vec![[0, 1, 2], [0, 1, 3], [1, 0, 4]],
        };
        let i = mesh_info(&open);
        assert_eq!((i.edges, i.boundary_edges, i.non_manifold_edges), (7, 6, 1));
        assert!(!i.manifold && !i.watertight);
        let pair = Mesh {
            positions: vec![[0.0; 3]; 4],
            faces: vec![[0, 1, 2], [0, 1, 3]],
        };
        assert!(!mesh_info(&pair).consistently_oriented);
    }

    /// `mesh_info` as it was, with a hash map of the edges: the reference
    /// the lean one must agree with.
    fn mesh_info_with_a_hash_map(mesh: &Mesh) -> MeshInfo {
        let n = mesh.positions.len();
        let faces: Vec<[u32; 3]> = mesh
            .faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| (i as usize) < n))
            .collect();
        let mut edges: HashMap<(u32, u32), (u32, i32)> = HashMap::new();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        let mut used = vec![false; n];
        for f in &faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                used[a as usize] = true;
                if a == b {
                    continue;
                }
                let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                e.0 += 1;
                e.1 += if a < b { 1 } else { -1 };
                let (ra, rb) = (find_root(&mut parent, a), find_root(&mut parent, b));
                if ra != rb {
                    parent[ra as usize] = rb;
                }
            }
        }
        let mut roots = hashbrown::HashSet::new();
        for i in 0..n as u32 {
            if used[i as usize] {
                roots.insert(find_root(&mut parent, i));
            }
        }
        let boundary_edges = edges.values().filter(|e| e.0 == 1).count();
        let non_manifold_edges = edges.values().filter(|e| e.0 > 2).count();
        MeshInfo {
            vertices: n,
            faces: mesh.faces.len(),
            edges: edges.len(),
            components: roots.len(),
            isolated_vertices: used.iter().filter(|&&u| !u).count(),
            boundary_edges,
            non_manifold_edges,
            manifold: non_manifold_edges == 0,
            watertight: !faces.is_empty() && boundary_edges == 0 && non_manifold_edges == 0,
            consistently_oriented: edges.values().all(|e| e.0 != 2 || e.1 == 0),
            bounds: Bounds::of(&mesh.positions),
        }
    }

    #[test]
    fn info_counts_components_edges_and_orientation() {
        // Two tetrahedra, one with a face flipped, one vertex alone, an out
        // of range face and a degenerate one.
        let mut positions = vec![[0.0; 3]; 9];
        positions[8] = [2.0, 0.0, 0.0];
        let tet = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        let mut faces: Vec<[u32; 3]> = tet.to_vec();
        faces.extend(tet.iter().map(|f| f.map(|i| i + 4)));
        faces[7].swap(1, 2);
        faces.push([0, 1, 9]);
        faces.push([8, 8, 8]);
        let mesh = Mesh { positions, faces };
        let i = mesh_info(&mesh);
        assert_eq!((i.vertices, i.faces, i.edges, i.components), (9, 10, 12, 3));
        assert_eq!(
            (i.isolated_vertices, i.boundary_edges, i.non_manifold_edges),
            (0, 0, 0)
        );
        assert!(i.manifold && i.watertight && !i.consistently_oriented);
        assert_eq!(i, mesh_info_with_a_hash_map(&mesh));
        let empty = Mesh {
            positions: vec![[1.0; 3]; 2],
            faces: vec![],
        };
        let i = mesh_info(&empty);
        assert_eq!((i.edges, i.components, i.isolated_vertices), (0, 0, 2));
        assert!(!i.watertight && i.manifold && i.consistently_oriented);
        assert_eq!(i, mesh_info_with_a_hash_map(&empty));
    }

    proptest! {
        #[test]
        fn info_agrees_with_the_hash_map_version(
            n in 1usize..24,
            faces in proptest::collection::vec(proptest::array::uniform3(0u32..26), 0..60),
        ) {
            let mesh = Mesh { positions: (0..n).map(|i| [i as f32, 0.0, 0.0]).collect(), faces };
            prop_assert_eq!(mesh_info(&mesh), mesh_info_with_a_hash_map(&mesh));
        }

        #[test]
        fn quantize_is_idempotent_on_cell_centres(
            pts in proptest::collection::vec(proptest::array::uniform3(-1.5f32..1.5), 1..200),
            depth in 1u8..=16,
        ) {
            let mesh = Mesh { positions: pts, faces: vec![] };
            let q = quantize_mesh(&mesh, depth).unwrap();
            // Cells are unique and strictly increasing in Morton order.
            for w in q.cells.windows(2) {
                prop_assert!(morton_encode(w[0]) < morton_encode(w[1]));
            }
            // Every vertex maps to its own cell.
            for (i, p) in mesh.positions.iter().enumerate() {
                prop_assert_eq!(q.cells[q.vertex_map[i] as usize], quantize_point(*p, depth));
            }
            // Re-quantizing the cell centres is the identity.
            let again = quantize_mesh(&q.to_mesh(), depth).unwrap();
            prop_assert_eq!(&again.cells, &q.cells);
        }
    }
}
