//! The built-in sample: a low-poly chess pawn made on the fly (a closed,
//! outward-wound lathe mesh), so the main command needs no input file.

use nexus_core::Mesh;

/// The pawn's profile, `(radius, height)` from the bottom to the top pole.
const PROFILE: [(f32, f32); 10] = [
    (0.50, 0.00),
    (0.50, 0.10),
    (0.36, 0.20),
    (0.22, 0.50),
    (0.32, 0.56),
    (0.16, 0.62),
    (0.24, 0.74),
    (0.26, 0.84),
    (0.20, 0.94),
    (0.10, 0.99),
];
const SEGMENTS: u32 = 12;

/// A closed pawn with `SEGMENTS` sides: 2 + 10 * 12 vertices, 2 * 12 * 10 faces.
pub fn pawn() -> Mesh {
    let mut positions = vec![[0.0, 0.0, 0.0]];
    for &(r, y) in &PROFILE {
        for s in 0..SEGMENTS {
            let a = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
            positions.push([r * a.cos(), y, r * a.sin()]);
        }
    }
    positions.push([0.0, 1.0, 0.0]);
    let ring = |k: usize, s: u32| 1 + k as u32 * SEGMENTS + s % SEGMENTS;
    let top = positions.len() as u32 - 1;
    let mut faces = Vec::new();
    for s in 0..SEGMENTS {
        // Bottom cap, seen from below: counter-clockwise about -y.
        faces.push([0, ring(0, s), ring(0, s + 1)]);
        for k in 0..PROFILE.len() - 1 {
            let (a, b) = (ring(k, s), ring(k, s + 1));
            let (c, d) = (ring(k + 1, s), ring(k + 1, s + 1));
            faces.push([a, c, b]);
            faces.push([b, c, d]);
        }
        faces.push([
            top,
            ring(PROFILE.len() - 1, s + 1),
            ring(PROFILE.len() - 1, s),
        ]);
    }
    Mesh { positions, faces }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nexus_core::mesh::mesh_info;

    #[test]
    fn pawn_is_closed_and_outward() {
        let mesh = pawn();
        mesh.validate().unwrap();
        let info = mesh_info(&mesh);
        assert!(info.watertight && info.consistently_oriented, "{info:?}");
        assert_eq!(info.components, 1);
        // Positive signed volume means the faces wind outward.
        let volume: f32 = mesh
            .faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| mesh.positions[i as usize]);
                (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0]))
                    / 6.0
            })
            .sum();
        assert!(volume > 0.05, "volume {volume}");
    }
}
