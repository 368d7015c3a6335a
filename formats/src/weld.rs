//! Welding: merging the vertices whose positions are exactly equal, shared by
//! the STL reader (a triangle soup) and the glTF reader (whose files split
//! vertices for their normals, as the GLB writer does at creases).
//!
//! Positions are equal when their `f32` bits are, with `-0.0` taken as
//! `0.0`; each position is kept once, at its first occurrence, in order, so
//! a mesh whose positions are already distinct comes back unchanged. The
//! merge is done in place with a hash table of `u32` indices into the kept
//! positions (5 bytes a slot, not the 17 of a map from positions), plus 4
//! bytes a vertex for the renumbering: 2^26 distinct positions take about
//! 1 GB at the peak, while the table grows, besides the mesh.

use core::hash::BuildHasher;

use hashbrown::hash_table::Entry;
use hashbrown::{DefaultHashBuilder, HashTable};
use nexus_core::mesh::dedup_faces;
use nexus_core::Mesh;

use crate::MeshData;

/// How far apart, per component, two normals of one welded vertex may be
/// and still be the same normal (unit normals: about 0.0001 degrees).
pub(crate) const NORMAL_TOLERANCE: f32 = 1e-6;

/// What positions weld on: their bits, `-0.0` made `0.0` (adding `0.0` does it).
fn key(p: [f32; 3]) -> [u32; 3] {
    p.map(|c| (c + 0.0).to_bits())
}

/// Merges the vertices with equal positions in place: each position is kept
/// at its first occurrence, in order. Returns the new index of every old
/// vertex (a first occurrence's is at most its old one).
pub(crate) fn merge_positions(positions: &mut Vec<[f32; 3]>) -> Vec<u32> {
    let state = DefaultHashBuilder::default();
    let hash = |p: [f32; 3]| state.hash_one(key(p));
    let mut table: HashTable<u32> = HashTable::new();
    let mut remap = Vec::with_capacity(positions.len());
    let mut kept = 0;
    for i in 0..positions.len() {
        let p = positions[i];
        let first = &positions[..kept];
        let index = match table.entry(
            hash(p),
            |&j| key(first[j as usize]) == key(p),
            |&j| hash(first[j as usize]),
        ) {
            Entry::Occupied(e) => *e.get(),
            Entry::Vacant(e) => {
                // `kept <= i < positions.len() <= u32::MAX` (the readers cap it far below).
                let index = kept as u32;
                e.insert(index);
                positions[kept] = p;
                kept += 1;
                index
            }
        };
        remap.push(index);
    }
    positions.truncate(kept);
    positions.shrink_to_fit();
    remap
}

/// The STL weld: positions merged, then every face with a repeated vertex or
/// the same vertex set as an earlier face dropped (as
/// [`nexus_core::mesh::weld_by_position`] does).
pub(crate) fn weld_soup(mut soup: Mesh) -> MeshData {
    let remap = merge_positions(&mut soup.positions);
    let faces = dedup_faces(soup.faces.iter().map(|f| f.map(|i| remap[i as usize])));
    MeshData {
        positions: soup.positions,
        normals: None,
        faces,
    }
}

fn distinct(f: [u32; 3]) -> bool {
    f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
}

/// The glTF weld: positions merged, faces renumbered, and the faces the
/// merge collapses (distinct vertices before, a repeated one after) dropped,
/// as the STL weld drops them; the file's other faces are kept as they are,
/// degenerate or repeated ones too. Normals are kept, the first occurrence's
/// for each position, when every merged vertex's normal is within
/// [`NORMAL_TOLERANCE`] of it; otherwise the mesh has none.
pub(crate) fn weld_indexed(mut mesh: MeshData) -> MeshData {
    let n = mesh.positions.len();
    let remap = merge_positions(&mut mesh.positions);
    if mesh.positions.len() == n {
        return mesh; // nothing merged: `remap` is the identity
    }
    if let Some(normals) = &mut mesh.normals {
        let mut kept = 0;
        let mut agree = true;
        for (i, &j) in remap.iter().enumerate() {
            let j = j as usize;
            if j == kept {
                normals[kept] = normals[i];
                kept += 1;
            } else if !same_normal(normals[j], normals[i]) {
                agree = false;
                break;
            }
        }
        if agree {
            normals.truncate(kept);
            normals.shrink_to_fit();
        } else {
            mesh.normals = None;
        }
    }
    mesh.faces.retain_mut(|f| {
        let welded = f.map(|i| remap[i as usize]);
        let keep = distinct(welded) || !distinct(*f);
        *f = welded;
        keep
    });
    mesh
}

fn same_normal(a: [f32; 3], b: [f32; 3]) -> bool {
    (0..3).all(|k| a[k].to_bits() == b[k].to_bits() || (a[k] - b[k]).abs() <= NORMAL_TOLERANCE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nexus_core::mesh::weld_by_position;
    use proptest::prelude::*;

    fn mesh(positions: &[[f32; 3]], normals: Option<&[[f32; 3]]>, faces: &[[u32; 3]]) -> MeshData {
        MeshData {
            positions: positions.to_vec(),
            normals: normals.map(<[_]>::to_vec),
            faces: faces.to_vec(),
        }
    }

    #[test]
    fn merges_equal_positions_keeping_first_occurrences_in_order() {
        let mut positions = vec![
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [-0.0, 0.0, -0.0],
            [2.0, 0.0, 0.0],
        ];
        let remap = merge_positions(&mut positions);
        assert_eq!(remap, vec![0, 1, 0, 1, 2]);
        assert_eq!(positions, vec![[1.0, 0.0, 0.0], [0.0; 3], [2.0, 0.0, 0.0]]);
        // The first occurrence's bits are kept, -0.0 included.
        let mut positions = vec![[-0.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        assert_eq!(merge_positions(&mut positions), vec![0, 0]);
        assert_eq!(positions[0][0].to_bits(), (-0.0f32).to_bits());
    }

    #[test]
    fn distinct_positions_are_left_alone() {
        let m = mesh(
            &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            Some(&[[0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [f32::NAN; 3]]),
            &[[0, 1, 2], [0, 0, 1], [2, 1, 0], [0, 1, 2]],
        );
        assert_eq!(format!("{:?}", weld_indexed(m.clone())), format!("{m:?}"));
    }

    #[test]
    fn the_faces_the_merge_collapses_are_dropped_the_files_own_kept() {
        // Vertex 3 is vertex 0 again; vertex 4 is vertex 1.
        let positions = [
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0; 3],
            [1.0, 0.0, 0.0],
        ];
        let faces = [[3, 4, 2], [0, 3, 2], [0, 0, 1], [4, 1, 3], [0, 1, 2]];
        let w = weld_indexed(mesh(&positions, None, &faces));
        assert_eq!(w.positions, positions[..3].to_vec());
        // [0, 3, 2] and [4, 1, 3] collapse; [0, 0, 1] was so in the file; the
        // last face repeats the first, as the file has it.
        assert_eq!(w.faces, vec![[0, 1, 2], [0, 0, 1], [0, 1, 2]]);
        assert_eq!(w.normals, None);
    }

    #[test]
    fn normals_stay_only_when_every_merged_vertex_agrees() {
        let positions = [[0.0; 3], [1.0, 0.0, 0.0], [0.0; 3], [0.0, 1.0, 0.0]];
        let faces = [[0, 1, 3], [2, 1, 3]];
        let up = [0.0, 0.0, 1.0];
        let near = [0.0, 5e-7, 1.0 - 5e-7];
        let w = weld_indexed(mesh(&positions, Some(&[up, up, near, up]), &faces));
        assert_eq!(w.normals, Some(vec![up; 3]));
        assert_eq!(w.faces, vec![[0, 1, 2], [0, 1, 2]]);
        let side = [1.0, 0.0, 0.0];
        let w = weld_indexed(mesh(&positions, Some(&[up, up, side, up]), &faces));
        assert_eq!(w.positions.len(), 3);
        assert_eq!(w.normals, None);
    }

    proptest! {
        /// The STL weld is core's `weld_by_position`, here without a hash map
        /// of positions.
        #[test]
        fn the_stl_weld_is_cores(
            positions in proptest::collection::vec(
                proptest::array::uniform3(prop_oneof![Just(0.0f32), Just(-0.0), Just(1.0), -2.0f32..2.0]),
                1..40,
            ),
            faces in proptest::collection::vec(proptest::array::uniform3(0u32..40), 0..40),
        ) {
            let n = positions.len() as u32;
            let soup = Mesh {
                positions,
                faces: faces.into_iter().map(|f| f.map(|i| i % n)).collect(),
            };
            let ours = weld_soup(soup.clone());
            let core = weld_by_position(&soup);
            prop_assert_eq!(ours.positions.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>(),
                core.positions.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>());
            prop_assert_eq!(ours.faces, core.faces);
        }
    }
}
