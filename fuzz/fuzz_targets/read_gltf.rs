//! glTF and GLB reader: never panics; a decoded mesh survives a PLY round
//! trip exactly and a GLB one as far as the writer guarantees (`round_trip.rs`:
//! the same positions and faces, as the reader's weld leaves them distinct).
#![no_main]
use libfuzzer_sys::fuzz_target;
use nexus_formats::{read_mesh, Format};

mod round_trip;

fuzz_target!(|data: &[u8]| {
    for input in [Format::Gltf, Format::Glb] {
        if let Ok(mesh) = read_mesh(data, input) {
            round_trip::check(&mesh, &[Format::Ply, Format::Glb]);
        }
    }
});
