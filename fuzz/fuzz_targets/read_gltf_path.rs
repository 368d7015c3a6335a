//! The path-based glTF loader with external buffers: never panics, and never
//! reads a file outside the glTF's own folder. The folder holds `buf.bin`
//! (three vertices); beside the folder lies `secret.bin`, whose floats are
//! all `SECRET`, so a mesh with that coordinate was read from outside. The
//! corpus (`fuzz/seeds/read_gltf_path`) seeds escaping URIs: `../`, its
//! percent-encodings, absolute paths, schemes, and `..` inside a path.
#![no_main]
use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use nexus_formats::read_mesh_file;

const SECRET: f32 = 12345.0;

/// `<tmp>/nexus-fuzz-gltf-<pid>/{secret.bin, model/buf.bin}`, made once.
fn folder() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let root = std::env::temp_dir().join(format!("nexus-fuzz-gltf-{}", std::process::id()));
        let model = root.join("model");
        std::fs::create_dir_all(&model).unwrap();
        let secret: Vec<u8> = (0..90).flat_map(|_| SECRET.to_le_bytes()).collect();
        std::fs::write(root.join("secret.bin"), secret).unwrap();
        let inside: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        std::fs::write(model.join("buf.bin"), inside).unwrap();
        model
    })
}

fuzz_target!(|data: &[u8]| {
    let path = folder().join("x.gltf");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(mesh) = read_mesh_file(&path) {
        assert!(
            mesh.positions.iter().flatten().all(|&c| c != SECRET),
            "a buffer outside the glTF's folder was read"
        );
    }
});
