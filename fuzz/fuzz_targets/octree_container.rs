//! The container decoder must never panic, and whatever it accepts must
//! re-encode to the same bytes and decode to cells that re-encode to the
//! same octree.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nexus_core::octree::{encode_octree, Octree};

fuzz_target!(|data: &[u8]| {
    if let Ok(octree) = Octree::from_bytes(data) {
        assert_eq!(octree.to_bytes(), data);
        let cells = octree.decode().expect("a parsed container decodes");
        assert_eq!(
            encode_octree(&cells, octree.depth).expect("re-encode"),
            octree
        );
    }
});
