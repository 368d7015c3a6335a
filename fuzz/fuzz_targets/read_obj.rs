//! OBJ reader: never panics; a decoded mesh survives OBJ and PLY round trips
//! exactly and a GLB one as far as the writer guarantees (`round_trip.rs`).
#![no_main]
use libfuzzer_sys::fuzz_target;
use nexus_formats::{read_mesh, Format};

mod round_trip;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = read_mesh(data, Format::Obj) {
        round_trip::check(&mesh, &[Format::Obj, Format::Ply, Format::Glb]);
    }
});
