//! The write-then-read oracle shared by the reader targets: what each writer
//! guarantees for a mesh that a reader accepted.
//!
//! OBJ and PLY give the mesh back exactly. GLB writes unit normals (given
//! ones made unit length; computed ones crease-aware, a vertex split into
//! copies at sharp edges), and the glTF reader welds equal positions. So a
//! GLB round trip gives the mesh's weld, found here the slow way: the first
//! vertex at each position (`-0.0` equal to `0.0`), in order, the faces
//! renumbered, less the ones the merge collapses. With distinct positions
//! (every mesh the STL and glTF readers return) that is the mesh itself.
//! Normals come back unit length, or not at all where merged vertices'
//! normals disagree; given normals with distinct positions always come back,
//! pointing the same way.

use std::collections::HashMap;

use nexus_formats::{read_mesh, write_mesh, Format, MeshData};

/// Writes `mesh` in each format, reads it back and checks what is guaranteed.
pub fn check(mesh: &MeshData, formats: &[Format]) {
    for &format in formats {
        let bytes = write_mesh(mesh, format).expect("a decoded mesh is writable");
        let again = read_mesh(&bytes, format).expect("written bytes are readable");
        if format == Format::Glb {
            check_glb(mesh, &again);
        } else {
            assert_eq!(&again, mesh, "{format} round trip");
        }
    }
}

fn bits(positions: &[[f32; 3]]) -> Vec<[u32; 3]> {
    positions.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn distinct(f: [u32; 3]) -> bool {
    f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
}

fn check_glb(mesh: &MeshData, again: &MeshData) {
    let mut first: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let remap: Vec<u32> = mesh
        .positions
        .iter()
        .map(|p| {
            *first
                .entry(p.map(|c| (c + 0.0).to_bits()))
                .or_insert_with(|| {
                    positions.push(*p);
                    positions.len() as u32 - 1
                })
        })
        .collect();
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|&f| (f, f.map(|i| remap[i as usize])))
        .filter(|&(f, w)| distinct(w) || !distinct(f))
        .map(|(_, w)| w)
        .collect();
    assert_eq!(bits(&again.positions), bits(&positions), "GLB positions");
    assert_eq!(again.faces, faces, "GLB faces");
    let unmerged = positions.len() == mesh.positions.len();
    match &mesh.normals {
        None if mesh.faces.is_empty() => assert_eq!(again.normals, None, "GLB point cloud"),
        // Given normals with distinct positions: nothing merges, they come back.
        Some(given) if unmerged => {
            let normals = again.normals.as_ref().expect("GLB keeps given normals");
            for (n, g) in normals.iter().zip(given) {
                let len = g
                    .iter()
                    .map(|&c| f64::from(c) * f64::from(c))
                    .sum::<f64>()
                    .sqrt();
                if len > 1e-3 && len.is_finite() {
                    let dot: f64 = (0..3)
                        .map(|a| f64::from(n[a]) * f64::from(g[a]) / len)
                        .sum();
                    assert!(dot > 0.9999, "GLB normal {n:?} for {g:?}");
                }
            }
        }
        // Computed normals, or given ones that merged vertices may disagree on.
        _ => {}
    }
    for n in again.normals.iter().flatten() {
        let len = n
            .iter()
            .map(|&c| f64::from(c) * f64::from(c))
            .sum::<f64>()
            .sqrt();
        assert!(
            (len - 1.0).abs() < 1e-5,
            "GLB normal {n:?} has length {len}"
        );
    }
}
