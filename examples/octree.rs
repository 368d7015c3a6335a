//! The vertex octree (DESIGN.md section 3): a mesh's vertices quantized on
//! the depth-9 grid, encoded level by level as occupancy bytes, written to
//! bytes and decoded back to the same cells.
//!
//! `cargo run -p nexus-examples --bin octree [-- MESH]` (default: the
//! repository's rock fixture).

use std::error::Error;
use std::path::{Path, PathBuf};

use nexus_core::mesh::quantize_mesh;
use nexus_core::octree::{encode_octree, Octree};
use nexus_formats::read_mesh_file;

fn main() -> Result<(), Box<dyn Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let input = std::env::args()
        .nth(1)
        .map_or(root.join("tests/fixtures/rock.ply"), PathBuf::from);

    let (normalized, _) = read_mesh_file(&input)?.into_mesh().normalized()?;
    let quantized = quantize_mesh(&normalized, 9)?;
    let octree = encode_octree(&quantized.cells, 9)?;
    let bytes = octree.to_bytes();
    println!(
        "{} vertices -> {} cells -> {} bytes",
        normalized.positions.len(),
        quantized.cells.len(),
        bytes.len()
    );
    for level in 0..9 {
        println!(
            "level {}: {} nodes",
            level + 1,
            octree.level_codes(level).len()
        );
    }

    let cells = Octree::from_bytes(&bytes)?.decode()?;
    assert_eq!(
        cells, quantized.cells,
        "decoded in Morton order, as quantized"
    );
    println!("decoded {} cells, equal to the quantized ones", cells.len());
    Ok(())
}
