//! Shapes shared by the unit tests of several modules.

use alloc::vec::Vec;

/// The regular icosahedron: 12 vertices and 20 consistently wound faces.
pub(crate) fn icosahedron() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let t = (1.0 + crate::math::sqrt(5.0)) / 2.0;
    let p = alloc::vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let f = alloc::vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    (p, f)
}

/// The icosahedron subdivided once and projected to its sphere: 42
/// vertices, 80 faces.
pub(crate) fn icosphere() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (mut p, f) = icosahedron();
    let radius = crate::math::sqrt(p[0][0] * p[0][0] + p[0][1] * p[0][1]);
    let mut mids = hashbrown::HashMap::new();
    let mut mid = |a: u32, b: u32, p: &mut Vec<[f32; 3]>| -> u32 {
        *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let m: [f32; 3] = core::array::from_fn(|k| (p[a as usize][k] + p[b as usize][k]) / 2.0);
            let l = crate::math::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
            p.push(m.map(|x| x * radius / l));
            (p.len() - 1) as u32
        })
    };
    let mut faces = Vec::new();
    for [a, b, c] in f {
        let (ab, bc, ca) = (mid(a, b, &mut p), mid(b, c, &mut p), mid(c, a, &mut p));
        faces.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    (p, faces)
}
