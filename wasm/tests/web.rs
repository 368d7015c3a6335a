//! The bindings under a real JS engine: `wasm-pack test --node` and
//! `wasm-pack test --headless --chrome` (tools/test-web.sh runs both). The
//! expected values are worked out by hand from the conventions of
//! DESIGN.md section 3, or come from PyTorch (the bundle's `*.io.npz`).
#![cfg(target_arch = "wasm32")]

use std::collections::BTreeMap;

use js_sys::{Float32Array, Map, Reflect, Uint32Array, Uint8Array};
use nexus_wasm::*;
use wasm_bindgen::prelude::*;
use wasm_bindgen_test::*;

fn get(obj: &JsValue, key: &str) -> JsValue {
    Reflect::get(obj, &key.into()).unwrap()
}

fn f32s(obj: &JsValue, key: &str) -> Vec<f32> {
    get(obj, key).dyn_into::<Float32Array>().unwrap().to_vec()
}

fn u32s(obj: &JsValue, key: &str) -> Vec<u32> {
    get(obj, key).dyn_into::<Uint32Array>().unwrap().to_vec()
}

/// The message of the JS `Error` an `Err` becomes.
fn message<T>(result: Result<T, JsError>) -> String {
    let Err(e) = result else {
        panic!("expected an error")
    };
    let value = JsValue::from(e);
    assert!(value.is_instance_of::<js_sys::Error>(), "a JS Error");
    get(&value, "message").as_string().unwrap()
}

/// A unit right tetrahedron in OBJ.
const TETRA_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
const TETRA_POSITIONS: [f32; 12] = [0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1.];
const TETRA_INDICES: [u32; 12] = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];

#[wasm_bindgen_test]
fn reads_obj_as_written() {
    let mesh = read_mesh(TETRA_OBJ.as_bytes(), None).unwrap();
    assert_eq!(get(&mesh, "format").as_string().unwrap(), "obj");
    assert_eq!(f32s(&mesh, "positions"), TETRA_POSITIONS);
    assert_eq!(u32s(&mesh, "indices"), TETRA_INDICES);
    assert!(get(&mesh, "normals").is_null());
}

#[wasm_bindgen_test]
fn glb_and_obj_round_trip() {
    for format in ["glb", "obj", "ply"] {
        let bytes = write_mesh(&TETRA_POSITIONS, &TETRA_INDICES, format, None).unwrap();
        let mesh = read_mesh(&bytes, Some(format.into())).unwrap();
        assert_eq!(f32s(&mesh, "positions"), TETRA_POSITIONS, "{format}");
        assert_eq!(u32s(&mesh, "indices"), TETRA_INDICES, "{format}");
    }
    let glb = write_mesh(&TETRA_POSITIONS, &TETRA_INDICES, "glb", None).unwrap();
    assert_eq!(&glb[..4], b"glTF");
}

#[wasm_bindgen_test]
fn bad_files_are_js_errors_with_clear_messages() {
    let m = message(read_mesh(b"this is not a mesh", None));
    assert!(m.contains("unrecognised mesh file"), "{m}");
    let m = message(read_mesh(
        b"v 0 0 0\nv 1 0 0\nf 1 2 7\n",
        Some("obj".into()),
    ));
    // the index as written (OBJ's are 1-based), with its line
    assert!(m.contains("line 3: vertex index 7"), "{m}");
    let m = message(read_mesh(
        b"ply\nformat ascii 1.0\nelement vertex 3\n",
        None,
    ));
    assert!(!m.is_empty());
    let m = message(read_mesh(b"glTF\x02\x00\x00\x00", None));
    assert!(!m.is_empty());
    let m = message(read_mesh(TETRA_OBJ.as_bytes(), Some("fbx".into())));
    assert!(m.contains("unknown mesh format \"fbx\""), "{m}");
    let m = message(write_mesh(&[0.0; 7], &[], "glb", None));
    assert!(m.contains("positions has 7 values"), "{m}");
    let m = message(write_mesh(&TETRA_POSITIONS, &[0, 1, 9], "obj", None));
    assert!(m.contains('9'), "{m}");
    let m = message(write_mesh(&[f32::NAN, 0., 0.], &[], "obj", None));
    assert!(!m.is_empty());
}

#[wasm_bindgen_test]
fn samples_lie_on_the_surface_with_its_normal() {
    // The unit square in z = 0, wound counter-clockwise seen from +z.
    let square = [0., 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.];
    let s = sample_surface(&square, &[0, 1, 2, 0, 2, 3], 500, 7.0).unwrap();
    let (p, n) = (f32s(&s, "points"), f32s(&s, "normals"));
    assert_eq!((p.len(), n.len()), (1500, 1500));
    for (q, m) in p.chunks(3).zip(n.chunks(3)) {
        assert!((0.0..=1.0).contains(&q[0]) && (0.0..=1.0).contains(&q[1]) && q[2] == 0.0);
        assert_eq!(m, [0.0, 0.0, 1.0]);
    }
    // Both halves get points (each has half the area).
    let below = p.chunks(3).filter(|q| q[1] < q[0]).count();
    assert!((150..350).contains(&below), "{below}");
    assert_eq!(s_points(7.0), s_points(7.0), "the same seed");
    assert_ne!(s_points(7.0), s_points(8.0));
    assert!(message(sample_surface(&square, &[0, 1, 2], 0, 0.0)).contains("sample count 0"));
    assert!(message(sample_surface(&square, &[0, 1, 2], 1, 0.5)).contains("seed"));
}

fn s_points(seed: f64) -> Vec<f32> {
    let square = [0., 0., 0., 1., 0., 0., 1., 1., 0.];
    f32s(
        &sample_surface(&square, &[0, 1, 2], 20, seed).unwrap(),
        "points",
    )
}

#[wasm_bindgen_test]
fn normalize_maps_the_longest_side_to_minus_one_one() {
    let n = normalize(&[1., 2., 3., 5., 3., 4.]).unwrap();
    assert_eq!(f32s(&n, "positions"), [-1., -0.25, -0.25, 1., 0.25, 0.25]);
    assert_eq!(f32s(&n, "centre"), [3., 2.5, 3.5]);
    assert_eq!(get(&n, "scale").as_f64().unwrap(), 0.5);
    assert!(message(normalize(&[])).contains("empty") || message(normalize(&[])).len() > 3);
}

#[wasm_bindgen_test]
fn octree_round_trips_cell_centres_in_morton_order() {
    // Depth 2: cell centres are ((q + 0.5) / 4) * 2 - 1 = -0.75, -0.25, 0.25, 0.75.
    // Cells (3,0,0) and (0,0,1): Morton order puts (0,0,1) first (x is the
    // most significant bit of each triple).
    let input = [0.75, -0.75, -0.75, -0.75, -0.75, -0.25, 0.7, -0.8, -0.7];
    let bytes = encode_octree(&input, 2).unwrap();
    assert_eq!(&bytes[..4], b"NXOT");
    let decoded = decode_octree(&bytes).unwrap();
    assert_eq!(get(&decoded, "depth").as_f64().unwrap(), 2.0);
    assert_eq!(
        f32s(&decoded, "positions"),
        [-0.75, -0.75, -0.25, 0.75, -0.75, -0.75]
    );
    // Level 0: the root has children (0,0,0) (k = 0) and (1,0,0) (k = 4).
    // Level 1: (0,0,0) has child (0,0,1) (k = 1); (1,0,0) has child (3,0,0),
    // whose low bits are (1,0,0) (k = 4).
    let levels: Vec<Vec<u8>> = js_sys::Array::from(&get(&decoded, "levels"))
        .iter()
        .map(|l| l.dyn_into::<Uint8Array>().unwrap().to_vec())
        .collect();
    assert_eq!(
        levels,
        vec![vec![0b0001_0001], vec![0b0000_0010, 0b0001_0000]]
    );
    assert!(!message(decode_octree(&bytes[..bytes.len() - 1])).is_empty());
    assert!(!message(decode_octree(b"NXOT")).is_empty());
    assert!(message(encode_octree(&input, 0)).contains("depth"));
}

#[wasm_bindgen_test]
fn topology_decodes_space_like_edges_and_faces() {
    // Edge embeddings [s, t] (ce = 2): vertices 0..2 are space-like to each
    // other (d = ds^2 > 0); vertex 3 is time-like to all (t = 10).
    let edge = [0., 0., 1., 0., 2., 0., 0.5, 10.];
    // Face embeddings [s1, s2, t1, t2] (cf = 4): a non-degenerate spatial
    // triangle, so As^2 = (2 * area)^2 > 0 and At^2 = 0.
    let face = [
        0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 3., 3., 0., 0.,
    ];
    let t = decode_topology(&edge, 2, &face, 4).unwrap();
    assert_eq!(u32s(&t, "edges"), [0, 1, 0, 2, 1, 2]);
    assert_eq!(u32s(&t, "faces"), [0, 1, 2]);
    assert!(!message(decode_topology(&edge, 3, &face, 4)).is_empty());
    assert!(!message(decode_topology(&edge, 2, &face[..12], 4)).is_empty());
    assert!(!message(decode_topology(&[f32::NAN, 0.], 2, &[0.; 4], 4)).is_empty());
}

#[wasm_bindgen_test]
fn orientation_faces_a_closed_mesh_outward() {
    // The tetrahedron with two faces flipped.
    let flipped = [0, 1, 2, 0, 1, 3, 0, 2, 3, 1, 2, 3];
    let oriented = orient_faces(&TETRA_POSITIONS, &flipped).unwrap();
    let info = mesh_info(&TETRA_POSITIONS, &oriented).unwrap();
    assert_eq!(get(&info, "consistentlyOriented"), JsValue::TRUE);
    assert_eq!(get(&info, "watertight"), JsValue::TRUE);
    assert_eq!(get(&info, "faces").as_f64(), Some(4.0));
    assert_eq!(get(&info, "edges").as_f64(), Some(6.0));
    // Outward: the face on z = 0 (vertices 0, 1, 2) runs clockwise seen
    // from +z, as TETRA_INDICES has it.
    let base = oriented.chunks(3).find(|f| !f.contains(&3)).unwrap();
    let rotations = [[0, 2, 1], [2, 1, 0], [1, 0, 2]];
    assert!(rotations.contains(&[base[0], base[1], base[2]]), "{base:?}");
}

#[wasm_bindgen_test]
fn metrics_of_known_shapes() {
    let c = chamfer_distance(&[0., 0., 0.], &[3., 4., 0., 0., 0., 1.]).unwrap();
    // a -> b: 1; b -> a: 5 and 1, mean 3; CD = (1 + 3) / 2, HD = 5.
    assert_eq!(get(&c, "chamfer").as_f64(), Some(2.0));
    assert_eq!(get(&c, "hausdorff").as_f64(), Some(5.0));
    let opts = js_sys::Object::new();
    Reflect::set(&opts, &"samples".into(), &2000.into()).unwrap();
    let r = evaluate_meshes(
        &TETRA_POSITIONS,
        &TETRA_INDICES,
        &TETRA_POSITIONS,
        &TETRA_INDICES,
        opts.clone().into(),
    )
    .unwrap();
    // A mesh against itself scores only sampling noise.
    assert!(get(&r, "cd").as_f64().unwrap() < 0.05);
    assert!(get(&r, "nc").as_f64().unwrap() > 0.0);
    Reflect::set(&opts, &"samples".into(), &(-1).into()).unwrap();
    let m = message(evaluate_meshes(
        &TETRA_POSITIONS,
        &TETRA_INDICES,
        &TETRA_POSITIONS,
        &TETRA_INDICES,
        opts.into(),
    ));
    assert!(m.contains("option samples"), "{m}");
}

#[wasm_bindgen_test]
#[should_panic(expected = "boom")]
fn a_panic_reaches_the_hook() {
    test_panic("boom");
}

// --- the shipped bundle, models/nexus-tiny ---------------------------------

macro_rules! tiny_file {
    ($name:literal) => {
        (
            $name,
            include_bytes!(concat!("../../models/nexus-tiny/", $name)).as_slice(),
        )
    };
}

fn bundle_files() -> Vec<(&'static str, &'static [u8])> {
    vec![
        tiny_file!("manifest.json"),
        tiny_file!("topology_encoder.onnx"),
        tiny_file!("condition_encoder.onnx"),
        tiny_file!("vertex_denoiser.onnx"),
        tiny_file!("topology_decoder.onnx"),
        tiny_file!("topology_denoiser.onnx"),
        tiny_file!("topology_predictor.onnx"),
    ]
}

/// One array of an `.npz` reference file.
struct Npy {
    shape: Vec<usize>,
    /// `f4`, `f8`, `i4`, `i8` (little-endian) or `b1`.
    kind: String,
    data: Vec<u8>,
}

impl Npy {
    fn f32s(&self) -> Vec<f32> {
        let size = if self.kind.ends_with('8') { 8 } else { 4 };
        self.data
            .chunks_exact(size)
            .map(|c| match self.kind.as_str() {
                "f4" => f32::from_le_bytes(c.try_into().unwrap()),
                "f8" => f64::from_le_bytes(c.try_into().unwrap()) as f32,
                "i4" => i32::from_le_bytes(c.try_into().unwrap()) as f32,
                "i8" => i64::from_le_bytes(c.try_into().unwrap()) as f32,
                other => panic!("dtype {other}"),
            })
            .collect()
    }

    fn i64s(&self) -> Vec<i64> {
        assert_eq!(self.kind, "i8");
        self.data
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }
}

fn le16(b: &[u8], at: usize) -> usize {
    u16::from_le_bytes([b[at], b[at + 1]]) as usize
}

fn le32(b: &[u8], at: usize) -> usize {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize
}

/// The arrays of an `.npz` file as numpy's `savez` writes it: a zip of
/// stored (uncompressed) `.npy` files, little-endian, C order. A small
/// reader, so that the test build needs no extra crates and shares its
/// compiled dependencies with the package build.
fn npz_arrays(zip: &[u8]) -> BTreeMap<String, Npy> {
    let mut out = BTreeMap::new();
    let mut at = 0;
    while at + 30 <= zip.len() && le32(zip, at) == 0x0403_4b50 {
        let (flags, method) = (le16(zip, at + 6), le16(zip, at + 8));
        assert!(
            method == 0 && flags & 8 == 0,
            "only stored entries with sizes"
        );
        let (name_len, extra_len) = (le16(zip, at + 26), le16(zip, at + 28));
        let name = std::str::from_utf8(&zip[at + 30..at + 30 + name_len]).unwrap();
        let extra = &zip[at + 30 + name_len..at + 30 + name_len + extra_len];
        let mut size = le32(zip, at + 18);
        if size == 0xffff_ffff {
            // numpy writes zip64 entries: the size is in the zip64 extra field
            // (id 1: uncompressed size, then compressed size, as u64).
            assert_eq!(le16(extra, 0), 1, "zip64 extra field");
            size = u64::from_le_bytes(extra[12..20].try_into().unwrap()) as usize;
        }
        let start = at + 30 + name_len + extra_len;
        let npy = &zip[start..start + size];
        assert_eq!(&npy[..6], b"\x93NUMPY");
        let (header_len, header_start) = if npy[6] == 1 {
            (le16(npy, 8), 10)
        } else {
            (le32(npy, 8), 12)
        };
        let header = std::str::from_utf8(&npy[header_start..header_start + header_len]).unwrap();
        assert!(header.contains("'fortran_order': False"), "{header}");
        let descr = header.split("'descr': '").nth(1).unwrap();
        let kind = descr[..descr.find('\'').unwrap()].trim_start_matches(['<', '|']);
        let dims = header.split("'shape': (").nth(1).unwrap();
        let shape = dims[..dims.find(')').unwrap()]
            .split(',')
            .filter(|d| !d.trim().is_empty())
            .map(|d| d.trim().parse().unwrap())
            .collect();
        out.insert(
            name.trim_end_matches(".npy").to_string(),
            Npy {
                shape,
                kind: kind.to_string(),
                data: npy[header_start + header_len..].to_vec(),
            },
        );
        at = start + size;
    }
    assert!(!out.is_empty(), "no arrays");
    out
}

fn npz(bytes: &[u8]) -> BTreeMap<String, Vec<f32>> {
    npz_arrays(bytes)
        .into_iter()
        .map(|(n, a)| (n, a.f32s()))
        .collect()
}

/// Within 1e-4 * (1 + |reference|), the engine tests' tolerance.
fn assert_close(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
            "{what}[{i}] = {g}, PyTorch {w}"
        );
    }
}

fn load_bundle() -> ModelBundle {
    let files = Map::new();
    for (name, bytes) in bundle_files() {
        files.set(&name.into(), &Uint8Array::from(bytes).into());
    }
    ModelBundle::from_files(&files.into(), None).unwrap()
}

#[wasm_bindgen_test]
fn the_shipped_topology_bundle_matches_pytorch_and_round_trips() {
    let bundle = load_bundle();
    assert_eq!(bundle.name(), "nexus-tiny");
    let models = TopologyModels::from_bundle(&bundle).unwrap();
    let (ce, cf) = (models.edge_width(), models.face_width());

    // The encoder, graph inputs included, against PyTorch.
    let enc = npz(include_bytes!(
        "../../models/nexus-tiny/topology_encoder.io.npz"
    ));
    // The faces are the three non-zero columns of each `face_from_vertex`
    // row (the graph inputs do not depend on the winding).
    let v = enc["positions"].len() / 3;
    let faces: Vec<u32> = enc["face_from_vertex"]
        .chunks(v)
        .flat_map(|row| (0..v as u32).filter(|&i| row[i as usize] != 0.0))
        .collect();
    assert_eq!(faces.len(), enc["face_centroids"].len());
    let mean = models.encode(&enc["positions"], &faces).unwrap();
    assert_close(&mean, &enc["mean"], "encoder mean");

    // The decoder against PyTorch.
    let dec = npz(include_bytes!(
        "../../models/nexus-tiny/topology_decoder.io.npz"
    ));
    let out = models.decode(&dec["latents"], &dec["positions"]).unwrap();
    let (edge, face) = (f32s(&out, "edge"), f32s(&out, "face"));
    let emb = &dec["embeddings"];
    let want_edge: Vec<f32> = emb.chunks(ce + cf).flat_map(|r| r[..ce].to_vec()).collect();
    let want_face: Vec<f32> = emb.chunks(ce + cf).flat_map(|r| r[ce..].to_vec()).collect();
    assert_close(&edge, &want_edge, "edge embeddings");
    assert_close(&face, &want_face, "face embeddings");

    // The round trip of the encoder's reference mesh: encode, decode, read
    // off the edges, and score them against the mesh's own edges. The
    // shipped autoencoder recovers most of them (README: edge F1 0.79 on
    // val); an untrained or mis-wired model scores near 0.
    let out = models.decode(&mean, &enc["positions"]).unwrap();
    let t = decode_topology(&f32s(&out, "edge"), ce, &f32s(&out, "face"), cf).unwrap();
    let decoded_edges: Vec<[u32; 2]> = u32s(&t, "edges").chunks(2).map(|e| [e[0], e[1]]).collect();
    let mut truth: Vec<[u32; 2]> = faces
        .chunks(3)
        .flat_map(|f| [[f[0], f[1]], [f[1], f[2]], [f[2], f[0]]])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    truth.sort_unstable();
    truth.dedup();
    let hits = decoded_edges
        .iter()
        .filter(|e| truth.binary_search(e).is_ok())
        .count();
    let f1 = 2.0 * hits as f64 / (decoded_edges.len() + truth.len()) as f64;
    assert!(f1 > 0.5, "edge F1 {f1}");

    // Generation of latents runs and is reproducible.
    let a = models
        .generate_latents(&enc["positions"], Some(2), 3.0)
        .unwrap();
    let b = models
        .generate_latents(&enc["positions"], Some(2), 3.0)
        .unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), enc["positions"].len() / 3 * models.latent());
    assert!(a.iter().all(|x| x.is_finite()));
}

#[wasm_bindgen_test]
fn a_broken_bundle_is_an_error_naming_the_file() {
    let files = Map::new();
    for (name, bytes) in bundle_files() {
        let mut bytes = bytes.to_vec();
        if name == "topology_decoder.onnx" {
            bytes[1000] ^= 1;
        }
        files.set(&name.into(), &Uint8Array::from(bytes.as_slice()).into());
    }
    let m = message(ModelBundle::from_files(&files.clone().into(), None));
    assert!(
        m.contains("sha256 mismatch for topology_decoder.onnx"),
        "{m}"
    );
    files.delete(&"manifest.json".into());
    let m = message(ModelBundle::from_files(&files.into(), None));
    assert!(m.contains("manifest.json"), "{m}");
    let m = message(ModelBundle::from_files(&JsValue::from(3), None));
    assert!(m.contains("Map or an object"), "{m}");
    let obj = js_sys::Object::new();
    Reflect::set(&obj, &"manifest.json".into(), &"text".into()).unwrap();
    let m = message(ModelBundle::from_files(&obj.into(), None));
    assert!(
        m.contains("bundle file manifest.json must be a Uint8Array"),
        "{m}"
    );
}

// --- generation on the shipped bundle, models/nexus-tiny -------------------

fn generation_pipeline() -> Pipeline {
    Pipeline::from_bundle(&load_bundle()).unwrap()
}

/// 2048 points with normals on the CC0 rock (tests/fixtures), normalized.
fn rock_cloud() -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<u32>) {
    let rock = read_mesh(
        include_bytes!("../../tests/fixtures/rock.ply"),
        Some("ply".into()),
    )
    .unwrap();
    let positions = f32s(&normalize(&f32s(&rock, "positions")).unwrap(), "positions");
    let indices = u32s(&rock, "indices");
    let s = sample_surface(&positions, &indices, 2048, 1.0).unwrap();
    (f32s(&s, "points"), f32s(&s, "normals"), positions, indices)
}

fn options(fields: &[(&str, JsValue)]) -> JsValue {
    let o = js_sys::Object::new();
    for (k, v) in fields {
        Reflect::set(&o, &(*k).into(), v).unwrap();
    }
    o.into()
}

fn error_message(e: JsValue) -> (String, String) {
    (
        get(&e, "name").as_string().unwrap_or_default(),
        get(&e, "message").as_string().unwrap_or_default(),
    )
}

#[wasm_bindgen_test]
fn the_shipped_bundle_generates_a_mesh_near_its_input() {
    let pipeline = generation_pipeline();
    let (points, normals, positions, indices) = rock_cloud();
    // 3x the rock's own face count as the budget, as the engine test does.
    let faces = 3 * (indices.len() / 3) as u32;
    let opts = || options(&[("faces", faces.into())]);
    let count = js_sys::Function::new_with_args(
        "p",
        "globalThis.nexusStages = (globalThis.nexusStages || []).concat([p.stage]); return true",
    );
    let r = pipeline
        .generate(&points, &normals, opts(), Some(count))
        .unwrap();
    let (p, f) = (f32s(&r, "positions"), u32s(&r, "indices"));
    assert!(!f.is_empty() && f.len() % 3 == 0);
    assert!(f.iter().all(|&i| (i as usize) < p.len() / 3));
    // The same seed gives the same mesh.
    let again = pipeline.generate(&points, &normals, opts(), None).unwrap();
    assert_eq!(f32s(&again, "positions"), p);
    assert_eq!(u32s(&again, "indices"), f);
    // Every stage reported progress, in order.
    let seen: Vec<String> = js_sys::Array::from(&get(&js_sys::global().into(), "nexusStages"))
        .iter()
        .map(|s| s.as_string().unwrap())
        .collect();
    // each stage as first met (under 300 faces a budget's own pass may
    // follow the simplification)
    let mut stages: Vec<String> = Vec::new();
    for s in &seen {
        if !stages.contains(s) {
            stages.push(s.clone());
        }
    }
    assert_eq!(
        stages,
        [
            "condition",
            "vertices",
            "topology",
            "decode",
            "orient",
            "simplify"
        ]
    );
    let stage_seconds: js_sys::Object = get(&r, "stageSeconds").unchecked_into();
    let timed: Vec<String> = js_sys::Object::keys(&stage_seconds)
        .iter()
        .map(|s| s.as_string().unwrap())
        .collect();
    assert_eq!(timed, stages);
    // Near the input, in its frame (chamfer distance of surface samples,
    // without normalizing either). The quality bar of the models is the
    // engine tests' business; this catches a mesh left in the wrong frame
    // or garbage from the bindings, both far above 0.5 on the normalized
    // rock, whose bounding box spans [-1, 1].
    let on_generated = f32s(&sample_surface(&p, &f, 5000, 0.0).unwrap(), "points");
    let on_rock = f32s(
        &sample_surface(&positions, &indices, 5000, 1.0).unwrap(),
        "points",
    );
    let cd = get(
        &chamfer_distance(&on_generated, &on_rock).unwrap(),
        "chamfer",
    )
    .as_f64()
    .unwrap();
    assert!(cd < 0.5, "CD {cd}");
}

#[wasm_bindgen_test]
fn the_selection_option_reaches_the_vertex_stage() {
    let pipeline = generation_pipeline();
    let (points, normals, _, _) = rock_cloud();
    let last_level = |selection: &str| {
        let opts = options(&[
            ("faces", 102.into()),
            ("selection", selection.into()),
            ("vertices", "learned".into()),
        ]);
        let r = pipeline.generate(&points, &normals, opts, None).unwrap();
        let levels = js_sys::Array::from(&get(&r, "verticesPerLevel"));
        levels.get(levels.length() - 1).as_f64().unwrap()
    };
    // budget: at most faces / 2 nodes per level (more only if the parents
    // already were); the threshold reading of this model makes fewer
    let budget = last_level("budget");
    assert!((40.0..=51.0).contains(&budget), "{budget}");
    assert!(last_level("threshold") < budget);
}

#[wasm_bindgen_test]
fn faces_per_edge_caps_the_faces_on_every_edge() {
    let pipeline = generation_pipeline();
    let (points, normals, _, _) = rock_cloud();
    let opts = options(&[
        ("faces", 102.into()),
        ("decode", "threshold".into()),
        ("facesPerEdge", 2.into()),
    ]);
    let r = pipeline.generate(&points, &normals, opts, None).unwrap();
    let info = mesh_info(&f32s(&r, "positions"), &u32s(&r, "indices")).unwrap();
    assert!(get(&info, "faces").as_f64().unwrap() > 0.0);
    assert_eq!(get(&info, "nonManifoldEdges").as_f64(), Some(0.0));
    // faces by probability under the same cap: still edge-manifold
    let opts = options(&[
        ("faces", 102.into()),
        ("decode", "threshold".into()),
        ("facesPerEdge", 2.into()),
        ("minFaceProbability", 0.0625.into()),
    ]);
    let r = pipeline.generate(&points, &normals, opts, None).unwrap();
    let info = mesh_info(&f32s(&r, "positions"), &u32s(&r, "indices")).unwrap();
    assert!(get(&info, "faces").as_f64().unwrap() > 0.0);
    assert_eq!(get(&info, "nonManifoldEdges").as_f64(), Some(0.0));
}

#[wasm_bindgen_test]
fn generation_cancels_and_rejects_bad_input_with_errors() {
    let pipeline = generation_pipeline();
    let (points, normals, _, _) = rock_cloud();
    let quick = || {
        options(&[
            ("depth", 5.into()),
            ("vertexSteps", 1.into()),
            ("topologySteps", 1.into()),
        ])
    };
    let stop = js_sys::Function::new_with_args("p", "return p.stage !== 'vertices'");
    let e = pipeline
        .generate(&points, &normals, quick(), Some(stop))
        .unwrap_err();
    assert_eq!(
        error_message(e),
        ("AbortError".into(), "generation cancelled".into())
    );
    let throw = js_sys::Function::new_with_args("p", "throw new RangeError('stopped by the page')");
    let e = pipeline
        .generate(&points, &normals, quick(), Some(throw))
        .unwrap_err();
    assert_eq!(
        error_message(e),
        ("RangeError".into(), "stopped by the page".into())
    );
    for (opts, want) in [
        (options(&[("faces", 0.into())]), "face budget"),
        (
            options(&[("faces", 1.5.into())]),
            "option faces must be an integer",
        ),
        (options(&[("seed", (-1).into())]), "option seed"),
        (options(&[("sampler", "rk4".into())]), "unknown sampler"),
        (
            options(&[("selection", "median".into())]),
            "unknown child selection",
        ),
        (options(&[("depth", 30.into())]), "depth"),
        (
            options(&[("facesPerEdge", (-2).into())]),
            "option facesPerEdge",
        ),
        (
            options(&[("minFaceProbability", "high".into())]),
            "option minFaceProbability must be a number",
        ),
        (
            options(&[("minFaceProbability", 1.into())]),
            "not strictly between 0 and 1",
        ),
        (JsValue::from(7), "options must be an object"),
    ] {
        let e = pipeline
            .generate(&points, &normals, opts, None)
            .unwrap_err();
        let (_, m) = error_message(e);
        assert!(m.contains(want), "{m} (wanted {want})");
    }
    let e = pipeline
        .generate(&points[..30], &normals[..30], quick(), None)
        .unwrap_err();
    assert!(!error_message(e).1.is_empty());
    let mut nan = points.clone();
    nan[4] = f32::NAN;
    let e = pipeline
        .generate(&nan, &normals, quick(), None)
        .unwrap_err();
    assert!(!error_message(e).1.is_empty());
    let e = pipeline
        .generate(&points, &normals[..3], quick(), None)
        .unwrap_err();
    assert!(error_message(e).1.contains("normals"));
}

/// Every model of the shipped generation bundle, run by tract compiled to
/// wasm (+simd128), against the PyTorch outputs stored beside it.
#[wasm_bindgen_test]
fn every_shipped_model_matches_pytorch_in_wasm() {
    use nexus_engine::model::Tensor;
    let files: BTreeMap<String, Vec<u8>> = [
        tiny_file!("manifest.json"),
        tiny_file!("topology_encoder.onnx"),
        tiny_file!("condition_encoder.onnx"),
        tiny_file!("vertex_denoiser.onnx"),
        tiny_file!("topology_decoder.onnx"),
        tiny_file!("topology_denoiser.onnx"),
        tiny_file!("topology_predictor.onnx"),
    ]
    .into_iter()
    .map(|(n, b)| (n.to_string(), b.to_vec()))
    .collect();
    let bundle = nexus_engine::Bundle::from_files(files).unwrap();
    let references = [
        tiny_file!("topology_encoder.io.npz"),
        tiny_file!("condition_encoder.io.npz"),
        tiny_file!("vertex_denoiser.io.npz"),
        tiny_file!("topology_decoder.io.npz"),
        tiny_file!("topology_denoiser.io.npz"),
        tiny_file!("topology_predictor.io.npz"),
    ];
    for (file, bytes) in references {
        let name = file.trim_end_matches(".io.npz");
        let io = npz_arrays(bytes);
        let model = bundle.model(name).unwrap();
        let inputs = model
            .inputs()
            .iter()
            .map(|s| {
                let a = &io[&s.name];
                // Integer inputs (the vertex denoiser's depth, the
                // predictor's neighbours) stay integers, masks booleans.
                let tensor = if a.kind == "i8" {
                    Tensor::from_shape(&a.shape, &a.i64s()).unwrap()
                } else if a.kind == "b1" {
                    let mask: Vec<bool> = a.data.iter().map(|&b| b != 0).collect();
                    Tensor::from_shape(&a.shape, &mask).unwrap()
                } else {
                    Tensor::from_shape(&a.shape, &a.f32s()).unwrap()
                };
                (s.name.as_str(), tensor)
            })
            .collect();
        let out = model.run(inputs).unwrap();
        for (spec, t) in model.outputs().iter().zip(&out) {
            let want = &io[&spec.name];
            assert_eq!(t.shape(), want.shape.as_slice(), "{name} {}", spec.name);
            let got: Vec<f32> = t
                .to_plain_array_view::<f32>()
                .unwrap()
                .iter()
                .copied()
                .collect();
            assert_close(&got, &want.f32s(), &format!("{name} {}", spec.name));
        }
    }
}
