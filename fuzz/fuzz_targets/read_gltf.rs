//! glTF and GLB reader: never panics; a decoded mesh survives PLY and GLB round trips exactly.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nexus_formats::{read_mesh, write_mesh, Format};

fuzz_target!(|data: &[u8]| {
    for input in [Format::Gltf, Format::Glb] {
        if let Ok(mesh) = read_mesh(data, input) {
            for format in [Format::Ply, Format::Glb] {
                let bytes = write_mesh(&mesh, format).expect("a decoded mesh is writable");
                let again = read_mesh(&bytes, format).expect("written bytes are readable");
                assert_eq!(again, mesh, "{format} round trip");
            }
        }
    }
});
