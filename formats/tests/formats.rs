//! Integration tests of every reader and writer: hand-made fixtures with
//! hand-computed expectations, round trips, and reject paths.

use std::path::{Path, PathBuf};

use nexus_core::mesh::MeshError;
use nexus_formats::{
    read_mesh, read_mesh_file, write_mesh, write_mesh_file, Format, FormatError, Location,
    MeshData, MAX_ELEMENTS,
};
use serde_json::json;

// ---------------------------------------------------------------- helpers

fn mesh(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> MeshData {
    MeshData {
        positions: positions.to_vec(),
        normals: None,
        faces: faces.to_vec(),
    }
}

fn unit_quad() -> MeshData {
    mesh(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        &[[0, 1, 2], [0, 2, 3]],
    )
}

fn assert_close(a: [f32; 3], b: [f32; 3], what: &str) {
    for k in 0..3 {
        assert!((a[k] - b[k]).abs() < 1e-5, "{what}: {a:?} != {b:?}");
    }
}

/// A GLB container built here, independently of the writer.
fn glb(doc: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut j = serde_json::to_vec(doc).unwrap();
    while j.len() % 4 != 0 {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while b.len() % 4 != 0 {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + if b.is_empty() { 0 } else { 8 + b.len() };
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    if !b.is_empty() {
        out.extend((b.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(&b);
    }
    out
}

fn f32s(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// One triangle (0,0,0) (1,0,0) (0,1,0), normals +z, u16 indices, in one buffer.
fn triangle_buffer() -> Vec<u8> {
    let mut b = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]);
    b.extend(f32s(&[0., 0., 1., 0., 0., 1., 0., 0., 1.]));
    for i in [0u16, 1, 2] {
        b.extend(i.to_le_bytes());
    }
    b
}

fn triangle_doc(nodes: serde_json::Value, buffer: serde_json::Value) -> serde_json::Value {
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 36},
            {"buffer": 0, "byteOffset": 72, "byteLength": 6}
        ],
        "buffers": [buffer]
    })
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nexus-formats-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ply_header(format: &str, body: &str) -> Vec<u8> {
    format!("ply\nformat {format} 1.0\n{body}end_header\n").into_bytes()
}

fn is_malformed(e: &FormatError) -> bool {
    matches!(e, FormatError::Malformed { .. })
}

fn is_truncated(e: &FormatError) -> bool {
    matches!(e, FormatError::Truncated { .. })
}

// ---------------------------------------------------------------- Format

#[test]
fn format_from_path_is_case_insensitive() {
    assert_eq!(Format::from_path(Path::new("a/b.PLY")), Some(Format::Ply));
    assert_eq!(Format::from_path(Path::new("x.Obj")), Some(Format::Obj));
    assert_eq!(Format::from_path(Path::new("x.stl")), Some(Format::Stl));
    assert_eq!(Format::from_path(Path::new("x.gltf")), Some(Format::Gltf));
    assert_eq!(Format::from_path(Path::new("x.GLB")), Some(Format::Glb));
    assert_eq!(Format::from_path(Path::new("x.fbx")), None);
    assert_eq!(Format::from_path(Path::new("noext")), None);
}

#[test]
fn format_sniff_recognises_each_magic() {
    assert_eq!(Format::sniff(b"ply\nformat ascii 1.0\n"), Some(Format::Ply));
    assert_eq!(
        Format::sniff(b"ply\r\nformat ascii 1.0\n"),
        Some(Format::Ply)
    );
    assert_eq!(Format::sniff(b"glTF\x02\0\0\0"), Some(Format::Glb));
    assert_eq!(Format::sniff(b"  {\"asset\":{}}"), Some(Format::Gltf));
    assert_eq!(
        Format::sniff(b"solid cube\nfacet normal"),
        Some(Format::Stl)
    );
    assert_eq!(Format::sniff(b"# comment\nv 1 2 3\n"), Some(Format::Obj));
    assert_eq!(Format::sniff(b"hello world"), None);
    assert_eq!(Format::sniff(b""), None);
    // A binary STL (header not starting with "solid") is found by its size.
    let mut stl = vec![7u8; 80];
    stl.extend(1u32.to_le_bytes());
    stl.extend([0u8; 50]);
    assert_eq!(Format::sniff(&stl), Some(Format::Stl));
    // One byte off, and it is nothing.
    stl.push(0);
    assert_eq!(Format::sniff(&stl), None);
}

// ---------------------------------------------------------------- MeshData

#[test]
fn mesh_data_converts_and_validates() {
    let m = unit_quad();
    assert_eq!(m.mesh().positions, m.positions);
    assert_eq!(m.clone().into_mesh().faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.validate(), Ok(()));
    let mut bad = m.clone();
    bad.normals = Some(vec![[0.0, 0.0, 1.0]]);
    assert_eq!(
        bad.validate(),
        Err(FormatError::NormalCount {
            normals: 1,
            vertices: 4
        })
    );
    bad.normals = Some(vec![
        [0.0, 0.0, 1.0],
        [f32::NAN, 0.0, 0.0],
        [0.0; 3],
        [0.0; 3],
    ]);
    assert_eq!(
        bad.validate(),
        Err(FormatError::NonFiniteNormal { vertex: 1 })
    );
    assert_eq!(
        MeshData::default().validate(),
        Err(FormatError::InvalidMesh(MeshError::Empty))
    );
}

// ---------------------------------------------------------------- PLY

#[test]
fn ply_ascii_quad_is_fan_triangulated_with_normals() {
    let mut f = ply_header(
        "ascii",
        "comment a quad\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face 1\nproperty list uchar int vertex_indices\n",
    );
    f.extend(b"0 0 0 0 0 1\n1 0 0 0 0 1\n1 1 0 0 0 1\n0 1 0 0 0 1\n4 0 1 2 3\n");
    let m = read_mesh(&f, Format::Ply).unwrap();
    assert_eq!(m.positions, unit_quad().positions);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.normals, Some(vec![[0.0, 0.0, 1.0]; 4]));
}

/// Binary PLY with doubles, ushort indices, an unknown scalar, an unknown
/// list on the face element and an unknown element, in either byte order.
fn binary_ply(big: bool) -> Vec<u8> {
    let fmt = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut f = ply_header(
        fmt,
        "element vertex 4\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\n\
         element face 1\nproperty list uchar float texcoord\nproperty list uint ushort vertex_index\n\
         element extra 2\nproperty list int int stuff\nproperty short s\n",
    );
    let e8 = |v: f64| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let e4 = |v: u32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let e2 = |v: u16| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    for p in [
        [0.5, -1.0, 2.0],
        [1.5, 0.0, 0.0],
        [1.5, 1.0, 0.0],
        [0.5, 1.0, 3.25],
    ] {
        for c in p {
            f.extend(e8(c));
        }
        f.push(200);
    }
    f.push(2);
    f.extend(e4(0.25f32.to_bits()));
    f.extend(e4(0.75f32.to_bits()));
    f.extend(e4(4));
    for i in [3u16, 2, 1, 0] {
        f.extend(e2(i));
    }
    // extra: a list of 1 int and a short, twice
    for _ in 0..2 {
        f.extend(e4(1));
        f.extend(e4(9));
        f.extend(e2(5));
    }
    f
}

#[test]
fn ply_binary_both_byte_orders_skip_unknown_properties() {
    for big in [false, true] {
        let m = read_mesh(&binary_ply(big), Format::Ply).unwrap();
        assert_eq!(
            m.positions,
            vec![
                [0.5, -1.0, 2.0],
                [1.5, 0.0, 0.0],
                [1.5, 1.0, 0.0],
                [0.5, 1.0, 3.25]
            ],
            "big endian: {big}"
        );
        assert_eq!(m.faces, vec![[3, 2, 1], [3, 1, 0]]);
        assert_eq!(m.normals, None);
    }
}

#[test]
fn ply_rejects() {
    let head = "element vertex 2\nproperty float x\nproperty float y\nproperty float z\n";
    let e = read_mesh(b"", Format::Ply).unwrap_err();
    assert!(is_malformed(&e), "{e}");
    let e = read_mesh(b"plx\nformat ascii 1.0\nend_header\n", Format::Ply).unwrap_err();
    assert_eq!(e.to_string(), "PLY: line 1: missing the magic line \"ply\"");
    // no end_header
    let e = read_mesh(b"ply\nformat ascii 1.0\n", Format::Ply).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    // truncated binary body
    let mut f = ply_header("binary_little_endian", head);
    f.extend(f32s(&[0.0, 0.0, 0.0, 1.0, 1.0]));
    let e = read_mesh(&f, Format::Ply).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    // trailing bytes after a binary body
    let mut f = ply_header("binary_little_endian", head);
    f.extend(f32s(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]));
    f.push(0);
    let e = read_mesh(&f, Format::Ply).unwrap_err();
    assert!(e.to_string().contains("1 trailing bytes"), "{e}");
    // an element count larger than the file, without allocating it
    let f = ply_header(
        "binary_little_endian",
        "element vertex 10000000\nproperty float x\nproperty float y\nproperty float z\n",
    );
    let e = read_mesh(&f, Format::Ply).unwrap_err();
    assert!(
        is_truncated(&e) && e.to_string().contains("10000000 rows"),
        "{e}"
    );
    // a list length larger than the file
    let mut f = ply_header(
        "binary_little_endian",
        &format!("{head}element face 1\nproperty list uint int vertex_indices\n"),
    );
    f.extend(f32s(&[0.0; 6]));
    f.extend(u32::MAX.to_le_bytes());
    let e = read_mesh(&f, Format::Ply).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    // too many elements
    let f = ply_header(
        "ascii",
        &format!("element vertex {}\nproperty float x\n", MAX_ELEMENTS + 1),
    );
    let e = read_mesh(&f, Format::Ply).unwrap_err();
    assert!(
        matches!(e, FormatError::TooLarge { count, .. } if count == MAX_ELEMENTS as u64 + 1),
        "{e}"
    );
    // ascii: a missing row, a short row, an extra row, a bad number
    let ascii = |body: &str| {
        let mut f = ply_header("ascii", head);
        f.extend(body.as_bytes());
        read_mesh(&f, Format::Ply)
    };
    assert!(is_truncated(&ascii("0 0 0\n").unwrap_err()));
    assert_eq!(
        ascii("0 0 0\n1 1\n").unwrap_err().to_string(),
        "PLY: line 9: too few values in the row"
    );
    assert!(ascii("0 0 0\n1 1 1\n2 2 2\n")
        .unwrap_err()
        .to_string()
        .contains("after the last element"));
    assert!(ascii("0 0 0\n1 1 1 1\n")
        .unwrap_err()
        .to_string()
        .contains("too many values"));
    assert!(ascii("0 0 0\n1 x 1\n")
        .unwrap_err()
        .to_string()
        .contains("\"x\""));
    // NaN coordinates
    assert_eq!(
        ascii("0 0 0\nnan 1 1\n").unwrap_err(),
        FormatError::InvalidMesh(MeshError::NonFinite { vertex: 1 })
    );
    // out-of-range and negative indices, faces with 2 corners
    let faces = |body: &str| {
        let mut f = ply_header(
            "ascii",
            &format!("{head}element face 1\nproperty list uchar int vertex_indices\n"),
        );
        f.extend(format!("0 0 0\n1 0 0\n{body}\n").as_bytes());
        read_mesh(&f, Format::Ply)
    };
    assert_eq!(
        faces("3 0 1 2").unwrap_err(),
        FormatError::InvalidMesh(MeshError::IndexOutOfRange {
            face: 0,
            index: 2,
            vertex_count: 2
        })
    );
    assert!(faces("3 0 1 -1")
        .unwrap_err()
        .to_string()
        .contains("out of range"));
    assert!(faces("2 0 1")
        .unwrap_err()
        .to_string()
        .contains("a face with 2 vertices"));
    // missing coordinates, unknown types, a property before an element
    let e = read_mesh(
        &ply_header("ascii", "element vertex 1\nproperty float x\n"),
        Format::Ply,
    )
    .unwrap_err();
    assert!(e.to_string().contains("x, y, z"), "{e}");
    let e = read_mesh(
        &ply_header("ascii", "element vertex 1\nproperty float128 x\n"),
        Format::Ply,
    )
    .unwrap_err();
    assert!(e.to_string().contains("float128"), "{e}");
    let e = read_mesh(&ply_header("ascii", "property float x\n"), Format::Ply).unwrap_err();
    assert!(e.to_string().contains("before any element"), "{e}");
    let e = read_mesh(b"ply\nelement vertex 0\nend_header\n", Format::Ply).unwrap_err();
    assert!(e.to_string().contains("no format line"), "{e}");
    let e = read_mesh(&ply_header("binary_middle_endian", ""), Format::Ply).unwrap_err();
    assert!(e.to_string().contains("binary_middle_endian"), "{e}");
}

// ---------------------------------------------------------------- OBJ

#[test]
fn obj_negative_indices_quads_and_groups() {
    let text = b"# a cube corner\nmtllib x.mtl\no first\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
        vt 0 0\nvn 0 0 1\ng side\nusemtl m\ns 1\nf -4/1/1 -3/1/1 -2/1/1 -1/1/1\n\
        o second\nv 0 0 1 1.0\nf 1//1 2//1 \\\n  -1//1 # a comment\n";
    let m = read_mesh(text, Format::Obj).unwrap();
    assert_eq!(
        m.positions,
        vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.]
        ]
    );
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
    // Every vertex is given the single normal 1, so normals are kept.
    assert_eq!(m.normals, Some(vec![[0.0, 0.0, 1.0]; 5]));
}

#[test]
fn obj_inconsistent_or_missing_normals_are_dropped() {
    // vertex 1 gets two different normals
    let t = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 0 0 1\nvn 1 0 0\nf 1//1 2//1 3//1\nf 2//2 4//2 3//2\n";
    assert_eq!(read_mesh(t, Format::Obj).unwrap().normals, None);
    // the same value under two indices is consistent
    let t = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 1\nf 1//1 2//2 3//1\nf 1//2 3//2 2//1\n";
    assert_eq!(
        read_mesh(t, Format::Obj).unwrap().normals,
        Some(vec![[0.0, 0.0, 1.0]; 3])
    );
    // a corner without a normal
    let t = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3\n";
    assert_eq!(read_mesh(t, Format::Obj).unwrap().normals, None);
    // a vertex not used by any face
    let t = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nvn 0 0 1\nf 1//1 2//1 3//1\n";
    assert_eq!(read_mesh(t, Format::Obj).unwrap().normals, None);
    // points with one vn per v keep them in order
    let t = b"v 0 0 0\nvn 1 0 0\nv 1 2 3\nvn 0 1 0\n";
    let m = read_mesh(t, Format::Obj).unwrap();
    assert_eq!(m.normals, Some(vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]));
    assert!(m.faces.is_empty());
}

#[test]
fn obj_rejects() {
    let e = read_mesh(b"", Format::Obj).unwrap_err();
    assert_eq!(e, FormatError::InvalidMesh(MeshError::Empty));
    assert_eq!(
        read_mesh(b"v 0 0 0\nv 1 2\n", Format::Obj)
            .unwrap_err()
            .to_string(),
        "OBJ: line 2: v: expected 3 coordinates, found 2"
    );
    assert!(read_mesh(b"v 0 0 zero\n", Format::Obj)
        .unwrap_err()
        .to_string()
        .contains("\"zero\""));
    assert_eq!(
        read_mesh(b"v 0 0 0\nv 1 0 0\nv NaN 1 0\nf 1 2 3\n", Format::Obj).unwrap_err(),
        FormatError::InvalidMesh(MeshError::NonFinite { vertex: 2 })
    );
    // The OBJ's own (1-based) index and its line, not core's 0-based one.
    assert_eq!(
        read_mesh(
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\nf 1 2 3\n",
            Format::Obj
        )
        .unwrap_err()
        .to_string(),
        "OBJ: line 4: vertex index 4 is past the 3 vertices of the file"
    );
    // Forward references are fine when the vertex comes later.
    assert!(read_mesh(b"f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", Format::Obj).is_ok());
    let e = read_mesh(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", Format::Obj).unwrap_err();
    assert_eq!(
        e.to_string(),
        "OBJ: line 4: vertex index -4 does not refer to one of the 3 defined so far"
    );
    assert!(read_mesh(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", Format::Obj).is_err());
    assert!(read_mesh(b"v 0 0 0\nv 1 0 0\nf 1 2\n", Format::Obj)
        .unwrap_err()
        .to_string()
        .contains("2 vertices"));
    assert!(read_mesh(
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//2 2//1 3//1\nvn 0 0 1\n",
        Format::Obj
    )
    .unwrap_err()
    .to_string()
    .contains("normal 2"));
    assert!(read_mesh(b"v 0 0 0\nf 1/1/1/1 1 1\n", Format::Obj)
        .unwrap_err()
        .to_string()
        .contains("bad face corner"));
    assert!(read_mesh(b"v 0 0 0\nf x 1 1\n", Format::Obj)
        .unwrap_err()
        .to_string()
        .contains("bad vertex index"));
}

// ---------------------------------------------------------------- STL

const ASCII_STL: &[u8] = b"solid square\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n  endloop\n endfacet\n\
    facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 1 0\n vertex 0 1 0\n endloop\n endfacet\nendsolid square\n";

fn binary_stl(header: &[u8], triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut f = header.to_vec();
    f.resize(80, 0);
    f.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        f.extend(f32s(&[0.0, 0.0, 1.0]));
        for v in t {
            f.extend(f32s(v));
        }
        f.extend([0, 0]);
    }
    f
}

#[test]
fn stl_ascii_and_binary_are_welded() {
    let expected = unit_quad();
    let m = read_mesh(ASCII_STL, Format::Stl).unwrap();
    assert_eq!(m.positions, expected.positions);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    let tris = [
        [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.]],
        [[0., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
    ];
    // A binary file whose header starts with "solid" is still binary.
    for header in [&b"binary"[..], &b"solid but binary"[..]] {
        let m = read_mesh(&binary_stl(header, &tris), Format::Stl).unwrap();
        assert_eq!(m, read_mesh(ASCII_STL, Format::Stl).unwrap());
    }
    // A name in Latin-1 is still ascii STL.
    let latin = String::from_utf8_lossy(ASCII_STL).replace("square", "W\u{fc}rfel");
    let latin: Vec<u8> = latin.chars().map(|c| c as u32 as u8).collect();
    assert_eq!(
        read_mesh(&latin, Format::Stl).unwrap(),
        read_mesh(ASCII_STL, Format::Stl).unwrap()
    );
    // Two solids in one file are merged; a repeated triangle is welded away.
    let second = b"solid b\nfacet normal 0 0 1\nouter loop\nvertex 0 0 5\nvertex 1 0 5\nvertex 1 0 0\nendloop\nendfacet\n\
        facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\nendfacet\nendsolid b\n";
    let m = read_mesh(&[ASCII_STL, second].concat(), Format::Stl).unwrap();
    assert_eq!(m.positions.len(), 6);
    assert_eq!(m.positions[4..], [[0., 0., 5.], [1., 0., 5.]]);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [4, 5, 1]]);
}

#[test]
fn stl_rejects() {
    let e = read_mesh(b"", Format::Stl).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    let tri = [[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]]];
    let good = binary_stl(b"x", &tri);
    let e = read_mesh(&good[..good.len() - 1], Format::Stl).unwrap_err();
    assert!(
        is_truncated(&e) && e.to_string().contains("says 1 triangles"),
        "{e}"
    );
    let mut long = good.clone();
    long.extend([0; 3]);
    assert!(is_malformed(&read_mesh(&long, Format::Stl).unwrap_err()));
    // a count far beyond the file
    let mut huge = good.clone();
    huge[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(is_truncated(&read_mesh(&huge, Format::Stl).unwrap_err()));
    let mut nan = good.clone();
    nan[84 + 12..84 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = read_mesh(&nan, Format::Stl).unwrap_err();
    assert!(
        matches!(
            &e,
            FormatError::Malformed {
                at: Some(Location::Byte(96)),
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        read_mesh(&binary_stl(b"x", &[]), Format::Stl).unwrap_err(),
        FormatError::InvalidMesh(MeshError::Empty)
    );
    // ascii: truncated, a bad keyword, trailing text
    let e = read_mesh(&ASCII_STL[..60], Format::Stl).unwrap_err();
    assert!(is_truncated(&e) || is_malformed(&e), "{e}");
    let bad = String::from_utf8_lossy(ASCII_STL)
        .replace("outer loop\n   vertex 0 0 0", "outer lop\n vertex 0 0 0");
    assert!(read_mesh(bad.as_bytes(), Format::Stl)
        .unwrap_err()
        .to_string()
        .contains("\"lop\""));
    let trailing = [ASCII_STL, b"garbage\n"].concat();
    assert!(read_mesh(&trailing, Format::Stl)
        .unwrap_err()
        .to_string()
        .contains("\"garbage\""));
    let e = read_mesh(
        b"solid x\nfacet normal 0 0 1 outer loop vertex 0 0 nope",
        Format::Stl,
    )
    .unwrap_err();
    assert!(e.to_string().contains("\"nope\""), "{e}");
}

/// Issue 28 item 10: an ascii STL with a stray control byte was read as a
/// binary of 1,869,573,220 triangles ("soli" + "d sq" as a count). A file
/// that starts with "solid" and whose length is not a binary STL's is ascii.
#[test]
fn stl_ascii_with_a_control_byte_is_parsed_as_ascii() {
    let text = String::from_utf8_lossy(ASCII_STL);
    // In a facet line: an ascii error at that line, not a binary count.
    let bad = text.replace("   vertex 1 0 0\n", "   vertex 1 0\x01 0\n");
    let e = read_mesh(bad.as_bytes(), Format::Stl).unwrap_err();
    let shown = e.to_string();
    assert!(
        matches!(
            &e,
            FormatError::Malformed {
                at: Some(Location::Line(5)),
                ..
            }
        ),
        "{e}"
    );
    assert!(shown.contains("\"0\\u{1}\" is not a number"), "{shown}");
    assert!(shown.ends_with("byte 75 is a control byte)"), "{shown}");
    assert!(!shown.contains("triangles"), "{shown}");
    // In the solid's name, which is skipped: read correctly.
    let named = text.replace("solid square", "solid sq\x01uare");
    assert_eq!(
        read_mesh(named.as_bytes(), Format::Stl).unwrap(),
        read_mesh(ASCII_STL, Format::Stl).unwrap()
    );
    // A truncated binary whose header starts with "solid" says both readings.
    let tris = [[[0., 0., 0.], [1., 0., 0.], [1., 1., 0.]]];
    let binary = binary_stl(b"solid but binary", &tris);
    let e = read_mesh(&binary[..binary.len() - 1], Format::Stl).unwrap_err();
    assert!(
        e.to_string()
            .contains("its 133 bytes are not the 84 + 50 * 1 of a binary STL"),
        "{e}"
    );
}

/// A binary count beyond the file is refused from the length alone.
#[test]
fn stl_binary_count_beyond_the_file_names_both_sizes() {
    let tris = [[[0., 0., 0.], [1., 0., 0.], [1., 1., 0.]]];
    let mut huge = binary_stl(b"binary", &tris);
    huge[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = read_mesh(&huge, Format::Stl).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    assert_eq!(
        e.to_string(),
        "STL: byte 80: truncated: the file holds 134 bytes, but the header says 4294967295 \
         triangles (84 + 50 * 4294967295 = 214748364834 bytes)"
    );
}

/// `1e39` overflows f32 to infinity: the error names the facet, the vertex
/// and its line (or byte), not a vertex number of the welded mesh.
#[test]
fn stl_non_finite_corners_name_the_facet_and_vertex() {
    let text = String::from_utf8_lossy(ASCII_STL)
        .replace("vertex 1 1 0\n  endloop", "vertex 1e39 1 0\n  endloop");
    let e = read_mesh(text.as_bytes(), Format::Stl).unwrap_err();
    assert_eq!(
        e.to_string(),
        "STL: line 6: facet 0, vertex 2: (inf, 1, 0) is not finite (NaN, infinite, or beyond \
         the f32 range of about 3.4e38)"
    );
    let tris = [
        [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.]],
        [[0., 0., 0.], [f32::NAN, 1., 0.], [0., 1., 0.]],
    ];
    let e = read_mesh(&binary_stl(b"binary", &tris), Format::Stl).unwrap_err();
    assert!(
        matches!(&e, FormatError::Malformed { at: Some(Location::Byte(b)), .. } if *b == 84 + 50 + 24),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("facet 1, vertex 1: (NaN, 1, 0) is not finite"),
        "{e}"
    );
}

// ---------------------------------------------------------------- glTF

/// Two nodes instance the same mesh: node 0 translates by (10, 0, 0); node 1
/// rotates 90 degrees about +z, then scales by 2 and translates by (0, 0, 5)
/// (TRS order: T * R * S).
#[test]
fn glb_two_nodes_instance_one_mesh_with_transforms() {
    let s = core::f64::consts::FRAC_1_SQRT_2;
    let nodes = json!([
        {"mesh": 0, "translation": [10, 0, 0]},
        {"mesh": 0, "translation": [0, 0, 5], "rotation": [0, 0, s, s], "scale": [2, 2, 2]}
    ]);
    let bytes = glb(
        &triangle_doc(nodes, json!({"byteLength": 78})),
        &triangle_buffer(),
    );
    let m = read_mesh(&bytes, Format::Glb).unwrap();
    assert_eq!(
        read_mesh(&bytes, Format::Gltf).unwrap(),
        m,
        "GLB bytes are recognised as such"
    );
    // Node 0: p + (10,0,0). Node 1: R_z(90) maps (x,y,z) -> (-y,x,z); then *2, + (0,0,5).
    let expected = [
        [10., 0., 0.],
        [11., 0., 0.],
        [10., 1., 0.],
        [0., 0., 5.],
        [0., 2., 5.],
        [-2., 0., 5.],
    ];
    assert_eq!(m.positions.len(), 6);
    for (p, e) in m.positions.iter().zip(expected) {
        assert_close(*p, e, "position");
    }
    assert_eq!(m.faces, vec![[0, 1, 2], [3, 4, 5]]);
    let normals = m.normals.unwrap();
    for n in normals {
        assert_close(n, [0., 0., 1.], "normal");
    }
}

#[test]
fn gltf_hierarchy_matrix_and_nonuniform_normals() {
    // Node 0 (root) has matrix = translate (1,2,3); its child node 1 scales x by 2.
    // The normal (1,1,0)/sqrt2 under diag(2,1,1) becomes diag(1/2,1,1) n, normalized: (1,2,0)/sqrt5.
    let r = core::f32::consts::FRAC_1_SQRT_2;
    let mut buf = f32s(&[1., 0., 0., 0., 1., 0., 0., 0., 1.]);
    buf.extend(f32s(&[r, r, 0., r, r, 0., r, r, 0.]));
    buf.extend([0, 0, 1, 0, 2, 0]);
    let nodes = json!([
        {"children": [1], "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 1,2,3,1]},
        {"mesh": 0, "scale": [2, 1, 1]}
    ]);
    let mut doc = triangle_doc(nodes, json!({"byteLength": 78}));
    doc["scenes"] = json!([{"nodes": [0]}]);
    let m = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap();
    for (p, e) in m
        .positions
        .iter()
        .zip([[3., 2., 3.], [1., 3., 3.], [1., 2., 4.]])
    {
        assert_close(*p, e, "position");
    }
    let s5 = 5f32.sqrt();
    for n in m.normals.unwrap() {
        assert_close(n, [1. / s5, 2. / s5, 0.], "normal");
    }
    // A mirroring scale keeps normals on the outside: diag(-1,1,1) maps (1,1,0)/sqrt2 to (-1,1,0)/sqrt2.
    let mut doc2 = doc.clone();
    doc2["nodes"][1]["scale"] = json!([-1, 1, 1]);
    let m = read_mesh(&glb(&doc2, &buf), Format::Glb).unwrap();
    for n in m.normals.unwrap() {
        assert_close(n, [-r, r, 0.], "mirrored normal");
    }
}

#[test]
fn gltf_without_scene_uses_root_nodes_then_meshes() {
    let buf = triangle_buffer();
    let mut doc = triangle_doc(
        json!([{"mesh": 0, "translation": [0, 0, 1]}, {"children": [0]}]),
        json!({"byteLength": 78}),
    );
    doc.as_object_mut().unwrap().remove("scenes");
    doc.as_object_mut().unwrap().remove("scene");
    // Only node 1 is a root; node 0 is reached once, through it.
    let m = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap();
    assert_eq!(m.positions.len(), 3);
    assert_close(m.positions[1], [1., 0., 1.], "via root");
    doc.as_object_mut().unwrap().remove("nodes");
    let m = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap();
    assert_eq!(m.positions[1], [1., 0., 0.]);
}

#[test]
fn gltf_data_uri_strip_fan_points_and_lines() {
    // Four positions of a unit quad, no indices.
    let buf = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0., 1., 1., 0.]);
    let prim = |mode: u32| json!({"attributes": {"POSITION": 0}, "mode": mode});
    let doc = json!({
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [prim(5), prim(6), prim(0), prim(1)]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteLength": 48}],
        "buffers": [{"byteLength": 48, "uri": format!("data:application/gltf-buffer;base64,{}", base64(&buf))}]
    });
    let m = read_mesh(&serde_json::to_vec(&doc).unwrap(), Format::Gltf).unwrap();
    // strip: (0,1,2), (1,3,2); fan: (1,2,0), (2,3,0). The fan's and the
    // points' copies of the four positions weld into the strip's; lines add nothing.
    assert_eq!(
        m.positions,
        vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [1., 1., 0.]]
    );
    assert_eq!(m.faces, vec![[0, 1, 2], [1, 3, 2], [1, 2, 0], [2, 3, 0]]);
    assert_eq!(m.normals, None);
    // The points alone: the four vertices, none welded.
    let mut points = doc.clone();
    points["meshes"][0]["primitives"] = json!([prim(0)]);
    let m = read_mesh(&serde_json::to_vec(&points).unwrap(), Format::Gltf).unwrap();
    assert_eq!((m.positions.len(), m.faces.len()), (4, 0));
}

#[test]
fn gltf_quantized_positions_and_byte_stride() {
    // Interleaved: u16 normalized position (3 x 2 bytes) + 2 bytes padding, stride 8;
    // plus an i8 normalized VEC3 accessor for normals (stride 4).
    let mut buf = Vec::new();
    for p in [[0u16, 0, 0], [65535, 0, 0], [0, 65535, 32768]] {
        for c in p {
            buf.extend(c.to_le_bytes());
        }
        buf.extend([0xAA, 0xAA]);
    }
    for n in [[0i8, 0, 127], [0, 0, 127], [-128, 0, 0]] {
        buf.extend(n.map(|c| c as u8));
        buf.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsRequired": ["KHR_mesh_quantization"],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5123, "normalized": true, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5120, "normalized": true, "count": 3, "type": "VEC3"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteLength": 24, "byteStride": 8},
            {"buffer": 0, "byteOffset": 24, "byteLength": 12, "byteStride": 4}
        ],
        "buffers": [{"byteLength": 36}]
    });
    let m = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap();
    assert_eq!(
        m.positions,
        vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [0., 1., (32768.0f64 / 65535.0) as f32]
        ]
    );
    assert_eq!(m.faces, vec![[0, 1, 2]]);
    // i8 normalized: 127 -> 1, -128 -> max(-128/127, -1) = -1.
    assert_eq!(
        m.normals,
        Some(vec![[0., 0., 1.], [0., 0., 1.], [-1., 0., 0.]])
    );
}

#[test]
fn gltf_compression_extensions_are_named() {
    let buf = triangle_buffer();
    let mut doc = triangle_doc(json!([{"mesh": 0}, {"mesh": 0}]), json!({"byteLength": 78}));
    doc["meshes"][0]["primitives"][0]["extensions"] =
        json!({"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}});
    let e = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap_err();
    assert_eq!(
        e.to_string(),
        "GLB: unsupported: KHR_draco_mesh_compression"
    );
    let mut doc = triangle_doc(json!([{"mesh": 0}, {"mesh": 0}]), json!({"byteLength": 78}));
    doc["extensionsRequired"] = json!(["KHR_materials_unlit", "EXT_meshopt_compression"]);
    let e = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap_err();
    assert_eq!(
        e,
        FormatError::Unsupported {
            format: Format::Glb,
            what: "EXT_meshopt_compression".into()
        }
    );
    let mut doc = triangle_doc(json!([{"mesh": 0}, {"mesh": 0}]), json!({"byteLength": 78}));
    doc["bufferViews"][0]["extensions"] = json!({"KHR_meshopt_compression": {}});
    let e = read_mesh(&glb(&doc, &buf), Format::Glb).unwrap_err();
    assert!(e.to_string().contains("KHR_meshopt_compression"), "{e}");
    // An unrelated required extension is fine.
    let mut doc = triangle_doc(json!([{"mesh": 0}, {"mesh": 0}]), json!({"byteLength": 78}));
    doc["extensionsRequired"] = json!(["KHR_texture_transform"]);
    assert!(read_mesh(&glb(&doc, &buf), Format::Glb).is_ok());
}

#[test]
fn gltf_external_buffers_need_a_path() {
    let buf = triangle_buffer();
    let doc = triangle_doc(
        json!([{"mesh": 0}, {"mesh": 0}]),
        json!({"byteLength": 78, "uri": "tri%20angle.bin"}),
    );
    let text = serde_json::to_vec(&doc).unwrap();
    let e = read_mesh(&text, Format::Gltf).unwrap_err();
    assert!(
        matches!(&e, FormatError::Unsupported { what, .. } if what.contains("\"tri%20angle.bin\"")),
        "{e}"
    );
    let dir = temp_dir("external");
    std::fs::write(dir.join("tri angle.bin"), &buf).unwrap();
    std::fs::write(dir.join("scene.gltf"), &text).unwrap();
    let m = read_mesh_file(&dir.join("scene.gltf")).unwrap();
    // Two nodes draw the triangle in the same place: its vertices weld.
    assert_eq!(m.positions.len(), 3);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 1, 2]]);
    // A missing buffer file is an Io error naming it.
    std::fs::remove_file(dir.join("tri angle.bin")).unwrap();
    let e = read_mesh_file(&dir.join("scene.gltf")).unwrap_err();
    assert!(
        matches!(&e, FormatError::Io { path, .. } if path.ends_with("tri angle.bin")),
        "{e}"
    );
    // Absolute paths, other schemes, climbing out (also percent-encoded), a
    // link out of the folder and a device are refused.
    std::fs::create_dir_all(dir.join("model")).unwrap();
    std::fs::write(dir.join("secret.bin"), &buf).unwrap();
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(dir.join("secret.bin"), dir.join("model/link.bin")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", dir.join("model/zero.bin")).unwrap();
    }
    for uri in [
        "../secret.bin",
        "%2e%2e/secret.bin",
        "..%2Fsecret.bin",
        "%2Fetc%2Fpasswd",
        "../../../../../../../../etc/passwd",
        "link.bin",
        "zero.bin",
    ] {
        let doc = triangle_doc(
            json!([{"mesh": 0}, {"mesh": 0}]),
            json!({"byteLength": 78, "uri": uri}),
        );
        std::fs::write(
            dir.join("model/scene.gltf"),
            serde_json::to_vec(&doc).unwrap(),
        )
        .unwrap();
        let e = read_mesh_file(&dir.join("model/scene.gltf")).unwrap_err();
        assert!(
            matches!(e, FormatError::Unsupported { .. } | FormatError::Io { .. }),
            "{uri}: {e}"
        );
    }
    for uri in ["/etc/passwd", "https://example.com/a.bin"] {
        let doc = triangle_doc(
            json!([{"mesh": 0}, {"mesh": 0}]),
            json!({"byteLength": 78, "uri": uri}),
        );
        std::fs::write(dir.join("scene.gltf"), serde_json::to_vec(&doc).unwrap()).unwrap();
        assert!(matches!(
            read_mesh_file(&dir.join("scene.gltf")),
            Err(FormatError::Unsupported { .. })
        ));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A GLB whose mesh 0 has `copies` primitives, each drawing `points` points
/// (a u8 index accessor, all zeros, over one vertex), and `nodes` nodes
/// instancing it, node `i` translated by `(i, 0, 0)`: `nodes * copies *
/// points` vertices from `points + 12` bytes of buffer, before the weld
/// (after it, one per node).
fn instanced_points(nodes: usize, copies: usize, points: usize) -> Vec<u8> {
    let mut bin = f32s(&[1.0, 2.0, 3.0]);
    bin.resize(12 + points, 0);
    let primitive = json!({"attributes": {"POSITION": 0}, "indices": 1, "mode": 0});
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes).collect::<Vec<_>>()}],
        "nodes": (0..nodes).map(|i| json!({"mesh": 0, "translation": [i, 0, 0]})).collect::<Vec<_>>(),
        "meshes": [{"primitives": vec![primitive; copies]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5121, "count": points, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 12},
            {"buffer": 0, "byteOffset": 12, "byteLength": points}
        ],
        "buffers": [{"byteLength": bin.len()}]
    });
    glb(&doc, &bin)
}

fn too_large(what: &'static str, count: u64) -> FormatError {
    FormatError::TooLarge {
        format: Format::Glb,
        what,
        count,
        limit: MAX_ELEMENTS as u64,
    }
}

/// Issue 28 item 2: thousands of nodes instancing one mesh expand past the
/// limit. The sum over the instances is checked before any is decoded, so
/// the error comes at once with the whole expanded count (decoding first
/// would fill 2^26 vertices, about 800 MB, before failing part way).
#[test]
fn gltf_node_instances_are_budgeted_before_expanding() {
    let bytes = instanced_points(4095, 1, 32_768);
    assert!(bytes.len() < 200_000);
    assert_eq!(
        read_mesh(&bytes, Format::Glb).unwrap_err(),
        too_large("vertices after instancing", 4095 * 32_768)
    );
    // Under the limit the same file reads: its 15 points, 5 at each node's
    // position, weld into one vertex per node.
    let m = read_mesh(&instanced_points(3, 1, 5), Format::Glb).unwrap();
    assert_eq!(
        m.positions,
        vec![[1.0, 2.0, 3.0], [2.0, 2.0, 3.0], [3.0, 2.0, 3.0]]
    );
}

/// The same with one mesh holding 4,095 copies of a primitive.
#[test]
fn gltf_primitive_copies_are_budgeted_before_expanding() {
    let bytes = instanced_points(1, 4095, 32_768);
    assert!(bytes.len() < 400_000);
    assert_eq!(
        read_mesh(&bytes, Format::Glb).unwrap_err(),
        too_large("vertices after instancing", 4095 * 32_768)
    );
    // Nodes and copies multiply.
    assert_eq!(
        read_mesh(&instanced_points(4095, 4095, 32_768), Format::Glb).unwrap_err(),
        too_large("vertices after instancing", 4095 * 4095 * 32_768)
    );
}

/// The shape, a triangle strip instanced by 4,095 nodes, and faces
/// over the limit from a few vertices (a long index list over 3 of them).
#[test]
fn gltf_instanced_strips_and_index_lists_are_budgeted() {
    let strip = 32_768;
    let bin: Vec<u8> = (0..strip)
        .flat_map(|i| f32s(&[(i / 2) as f32, (i % 2) as f32, 0.0]))
        .collect();
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": (0..4095).collect::<Vec<_>>()}],
        "nodes": (0..4095).map(|i| json!({"mesh": 0, "translation": [0.0, 0.0, i]})).collect::<Vec<_>>(),
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 5}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": strip, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteLength": bin.len()}],
        "buffers": [{"byteLength": bin.len()}]
    });
    assert_eq!(
        read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err(),
        too_large("vertices after instancing", 4095 * strip)
    );
    // 16,389 triangles from 3 vertices, 4,095 times.
    let corners = 3 * 16_389;
    let mut bin = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]);
    bin.extend((0..corners).map(|i| (i % 3) as u8));
    let doc = json!({
        "asset": {"version": "2.0"},
        "nodes": vec![json!({"mesh": 0}); 4095],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5121, "count": corners, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": corners}
        ],
        "buffers": [{"byteLength": bin.len()}]
    });
    let e = read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err();
    assert_eq!(e, too_large("triangles after instancing", 4095 * 16_389));
    assert_eq!(
        e.to_string(),
        "GLB: 67112955 triangles after instancing exceed the limit of 67108864"
    );
}

/// Issue 30 item 11: a unit quad (indexed, u16) whose positions accessor is
/// sparse, vertices 1 and 3 replaced by (2, -1, 0.5) and (0, 3, 0.25). The
/// sparse indices (u16) lie 2 bytes into their view and the values 12 bytes
/// into theirs, after filler that would show if an offset were ignored (an
/// index 0xFFFF, NaNs).
fn sparse_quad() -> (serde_json::Value, Vec<u8>) {
    let mut bin = f32s(&[0., 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.]);
    for i in [0u16, 1, 2, 0, 2, 3, 0xffff, 1, 3, 0] {
        bin.extend(i.to_le_bytes());
    }
    bin.extend(f32s(&[f32::NAN; 3]));
    bin.extend(f32s(&[2., -1., 0.5, 0., 3., 0.25]));
    let doc = json!({
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "sparse": {
                "count": 2,
                "indices": {"bufferView": 2, "byteOffset": 2, "componentType": 5123},
                "values": {"bufferView": 3, "byteOffset": 12}
            }},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 12},
            {"buffer": 0, "byteOffset": 60, "byteLength": 6},
            {"buffer": 0, "byteOffset": 68, "byteLength": 36}
        ],
        "buffers": [{"byteLength": 104}]
    });
    (doc, bin)
}

#[test]
fn gltf_sparse_values_replace_the_elements_at_their_indices() {
    let (doc, bin) = sparse_quad();
    let m = read_mesh(&glb(&doc, &bin), Format::Glb).unwrap();
    assert_eq!(
        m,
        mesh(
            &[[0., 0., 0.], [2., -1., 0.5], [1., 1., 0.], [0., 3., 0.25]],
            &[[0, 1, 2], [0, 2, 3]]
        )
    );
}

/// The shape of Khronos' SimpleSparseAccessor sample, as a .gltf with a
/// `data:` buffer, and with no bufferView at all for either accessor: the
/// positions are zeros but for vertices 1, 2 and 3 (u8 sparse indices), the
/// triangle indices zeros but for entries 1 to 5 (u32 sparse indices).
#[test]
fn gltf_sparse_accessors_without_a_buffer_view_replace_zeros() {
    let mut bin = vec![1u8, 2, 3, 0];
    bin.extend(f32s(&[1., 0., 0., 1., 1., 0., 0., 1., 0.]));
    for i in 1u32..=5 {
        bin.extend(i.to_le_bytes());
    }
    bin.extend([1u8, 2, 0, 2, 3]);
    let sparse = |count: usize, index_type: u32, indices: usize, values: usize| {
        json!({
            "count": count,
            "indices": {"bufferView": indices, "componentType": index_type},
            "values": {"bufferView": values}
        })
    };
    let doc = json!({
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"componentType": 5126, "count": 4, "type": "VEC3", "sparse": sparse(3, 5121, 0, 1)},
            {"componentType": 5121, "count": 6, "type": "SCALAR", "sparse": sparse(5, 5125, 2, 3)}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 3},
            {"buffer": 0, "byteOffset": 4, "byteLength": 36},
            {"buffer": 0, "byteOffset": 40, "byteLength": 20},
            {"buffer": 0, "byteOffset": 60, "byteLength": 5}
        ],
        "buffers": [{
            "byteLength": bin.len(),
            "uri": format!("data:application/gltf-buffer;base64,{}", base64(&bin))
        }]
    });
    let m = read_mesh(&serde_json::to_vec(&doc).unwrap(), Format::Gltf).unwrap();
    assert_eq!(m, unit_quad());
}

/// Without a bufferView or sparse values an accessor is all zeros: a
/// triangle with its three corners at the origin, which the weld makes one
/// vertex and no face (the face it collapses is dropped), a valid point.
#[test]
fn gltf_accessor_without_a_buffer_view_is_zeros() {
    let doc = json!({
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"componentType": 5126, "count": 3, "type": "VEC3"}]
    });
    let m = read_mesh(&serde_json::to_vec(&doc).unwrap(), Format::Gltf).unwrap();
    assert_eq!(m, mesh(&[[0., 0., 0.]], &[]));
}

#[test]
fn gltf_sparse_rejects() {
    let (good, bin) = sparse_quad();
    let read = |doc: &serde_json::Value, bin: &[u8]| {
        read_mesh(&glb(doc, bin), Format::Glb)
            .unwrap_err()
            .to_string()
    };
    // The sparse indices are the u16 at bytes 62 and 64.
    let with_indices = |first: u16, second: u16| {
        let mut b = bin.clone();
        b[62..64].copy_from_slice(&first.to_le_bytes());
        b[64..66].copy_from_slice(&second.to_le_bytes());
        b
    };
    assert_eq!(
        read(&good, &with_indices(1, 4)),
        "GLB: accessor 0 sparse indices: index 4 is out of range for 4 elements"
    );
    assert_eq!(
        read(&good, &with_indices(3, 1)),
        "GLB: accessor 0 sparse indices: index 1 after 3: the indices must strictly increase"
    );
    assert!(read(&good, &with_indices(3, 3)).contains("index 3 after 3"));
    let mut doc = good.clone();
    doc["accessors"][0]["sparse"]["count"] = json!(5);
    assert_eq!(
        read(&doc, &bin),
        "GLB: accessor 0 sparse: count 5 is more than the accessor's 4 elements"
    );
    for t in [5126, 5122, 5120] {
        let mut doc = good.clone();
        doc["accessors"][0]["sparse"]["indices"]["componentType"] = json!(t);
        assert_eq!(
            read(&doc, &bin),
            format!("GLB: accessor 0 sparse indices: componentType {t} is not unsigned byte, short or int")
        );
    }
    // Three indices (or values) do not fit where two do.
    let mut doc = good.clone();
    doc["accessors"][0]["sparse"]["count"] = json!(3);
    let e = read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    assert_eq!(
        e.to_string(),
        "GLB: accessor 0 sparse indices: truncated: 3 elements of stride 2 from offset 2 overrun bufferView 2 (6 bytes)"
    );
    let mut doc = good.clone();
    doc["bufferViews"][3]["byteLength"] = json!(35);
    let e = read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err();
    assert!(is_truncated(&e), "{e}");
    assert_eq!(
        e.to_string(),
        "GLB: accessor 0 sparse values: truncated: 2 elements of stride 12 from offset 12 overrun bufferView 3 (35 bytes)"
    );
    // A view past the end of the buffer.
    let e = read_mesh(&glb(&good, &bin[..100]), Format::Glb).unwrap_err();
    assert_eq!(
        e.to_string(),
        "GLB: bufferView 3: truncated: ends at byte 104, but buffer 0 has 100 bytes"
    );
    let mut doc = good.clone();
    doc["bufferViews"][2]["byteStride"] = json!(2);
    assert_eq!(
        read(&doc, &bin),
        "GLB: bufferView 2: has a byteStride, which views of sparse indices or values must not have"
    );
    let mut doc = good.clone();
    doc["accessors"][0]["sparse"]["values"]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    assert_eq!(
        read(&doc, &bin),
        "GLB: accessor 0 sparse values: no bufferView"
    );
    // A huge count without a bufferView is refused before anything is
    // allocated, by itself or once instanced.
    let mut zeros = good.clone();
    zeros["accessors"][0]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    let mut doc = zeros.clone();
    doc["accessors"][0]["count"] = json!(1_000_000_000u64);
    assert_eq!(
        read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err(),
        too_large("accessor elements", 1_000_000_000)
    );
    // zeros that no input bytes back: at most 2^20, though under the 2^26 of
    // every accessor
    let mut doc = zeros.clone();
    doc["accessors"][0]["count"] = json!((1 << 20) + 1);
    assert_eq!(
        read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err(),
        FormatError::TooLarge {
            format: Format::Glb,
            what: "accessor elements without a bufferView",
            count: (1 << 20) + 1,
            limit: 1 << 20,
        }
    );
    let mut doc = zeros.clone();
    doc["accessors"][0]["count"] = json!(1 << 20);
    doc["nodes"] = json!(vec![json!({"mesh": 0}); 65]);
    assert_eq!(
        read_mesh(&glb(&doc, &bin), Format::Glb).unwrap_err(),
        too_large("vertices after instancing", 65 << 20)
    );
    // The same zeros once: the two replaced vertices, and the origin.
    let m = read_mesh(&glb(&zeros, &bin), Format::Glb).unwrap();
    assert_eq!(
        m.positions,
        vec![[0., 0., 0.], [2., -1., 0.5], [0., 3., 0.25]]
    );
}

#[test]
fn gltf_rejects() {
    let buf = triangle_buffer();
    let good = triangle_doc(json!([{"mesh": 0}, {"mesh": 0}]), json!({"byteLength": 78}));
    let read = |doc: &serde_json::Value| read_mesh(&glb(doc, &buf), Format::Glb);
    assert!(read(&good).is_ok());
    // empty input and wrong magic
    assert!(is_malformed(&read_mesh(b"", Format::Glb).unwrap_err()));
    assert!(is_malformed(&read_mesh(b"", Format::Gltf).unwrap_err()));
    let mut bytes = glb(&good, &buf);
    bytes[0] = b'x';
    assert_eq!(
        read_mesh(&bytes, Format::Glb).unwrap_err().to_string(),
        "GLB: byte 0: missing the magic \"glTF\""
    );
    // truncated container, trailing garbage, bad version
    let bytes = glb(&good, &buf);
    assert!(is_truncated(
        &read_mesh(&bytes[..bytes.len() - 4], Format::Glb).unwrap_err()
    ));
    assert!(is_truncated(
        &read_mesh(&bytes[..10], Format::Glb).unwrap_err()
    ));
    let mut longer = bytes.clone();
    longer.extend([0; 4]);
    assert!(read_mesh(&longer, Format::Glb)
        .unwrap_err()
        .to_string()
        .contains("trailing"));
    let mut v1 = bytes.clone();
    v1[4] = 1;
    assert!(matches!(
        read_mesh(&v1, Format::Glb),
        Err(FormatError::Unsupported { .. })
    ));
    // BIN shorter than a bufferView
    let short = glb(&good, &buf[..40]);
    assert!(is_truncated(&read_mesh(&short, Format::Glb).unwrap_err()));
    // an accessor count larger than its view
    let mut doc = good.clone();
    doc["accessors"][0]["count"] = json!(1_000_000_000u64);
    let e = read(&doc).unwrap_err();
    assert!(matches!(e, FormatError::TooLarge { .. }), "{e}");
    doc["accessors"][0]["count"] = json!(4);
    assert!(is_truncated(&read(&doc).unwrap_err()));
    // out-of-range index (u16 value 7 for 3 vertices)
    let mut bad_index = buf.clone();
    bad_index[76..78].copy_from_slice(&7u16.to_le_bytes());
    let e = read_mesh(&glb(&good, &bad_index), Format::Glb).unwrap_err();
    assert!(e.to_string().contains("index 7 is out of range"), "{e}");
    // NaN coordinate
    let mut nan = buf.clone();
    nan[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(
        read_mesh(&glb(&good, &nan), Format::Glb).unwrap_err(),
        FormatError::InvalidMesh(MeshError::NonFinite { vertex: 0 })
    );
    // structural errors
    let mut doc = good.clone();
    doc["nodes"] = json!([{"mesh": 0, "children": [1]}, {"children": [0]}]);
    doc["scenes"] = json!([{"nodes": [0]}]);
    assert!(read(&doc)
        .unwrap_err()
        .to_string()
        .contains("reached twice"));
    let mut doc = good.clone();
    doc["accessors"][0]["sparse"] = json!({});
    assert_eq!(
        read(&doc).unwrap_err().to_string(),
        "GLB: accessor 0 sparse: no count"
    );
    let mut doc = good.clone();
    doc["meshes"][0]["primitives"][0]["indices"] = json!(9);
    assert_eq!(
        read(&doc).unwrap_err().to_string(),
        "GLB: accessor 9: does not exist (3 accessors)"
    );
    let mut doc = good.clone();
    doc["bufferViews"][0]["byteStride"] = json!(4);
    assert!(read(&doc).unwrap_err().to_string().contains("byteStride 4"));
    let mut doc = good.clone();
    doc["asset"]["version"] = json!("1.0");
    assert!(matches!(read(&doc), Err(FormatError::Unsupported { .. })));
    let mut doc = good.clone();
    doc["nodes"][0]["rotation"] = json!([0, 0, 0, 0]);
    assert!(read(&doc)
        .unwrap_err()
        .to_string()
        .contains("unit quaternion"));
    let mut doc = good.clone();
    doc["meshes"][0]["primitives"][0]["mode"] = json!(9);
    assert!(read(&doc)
        .unwrap_err()
        .to_string()
        .contains("unknown mode 9"));
    let e = read_mesh(b"{\"asset\": ", Format::Gltf).unwrap_err();
    assert!(
        e.to_string().starts_with("glTF: line 1: invalid JSON"),
        "{e}"
    );
    let e = read_mesh(
        b"{\"buffers\":[{\"uri\":\"data:;base64,!!\"}],\"asset\":{\"version\":\"2.0\"}}",
        Format::Gltf,
    );
    assert!(e.is_err());
}

// ---------------------------------------------------------------- writers

fn awkward() -> MeshData {
    MeshData {
        positions: vec![
            [0.1, -0.0, 1e-30],
            [f32::MAX, f32::MIN_POSITIVE, 1.0e-45],
            [123456.79, -7.0, 3.4028e38],
        ],
        normals: Some(vec![[0.0, 0.0, 1.0], [0.6, 0.8, 0.0], [-1.0, 0.0, 0.0]]),
        faces: vec![[0, 1, 2]],
    }
}

/// The unit cube, two outward triangles per side: 8 vertices, 12 faces.
fn cube() -> MeshData {
    let positions: Vec<[f32; 3]> = (0..8)
        .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
        .collect();
    let faces: Vec<[u32; 3]> = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ]
    .iter()
    .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
    .collect();
    mesh(&positions, &faces)
}

/// The JSON chunk of a GLB.
fn glb_json(bytes: &[u8]) -> serde_json::Value {
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

/// The GLB writer splits the cube's vertices at its edges (24 in the file,
/// for faceted normals); the reader welds them back, so `nexus info` sees
/// the closed cube, not six loose sides with 24 boundary edges.
#[test]
fn a_glb_cube_we_wrote_reads_back_closed() {
    let cube = cube();
    let bytes = write_mesh(&cube, Format::Glb).unwrap();
    let doc = glb_json(&bytes);
    let position = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(doc["accessors"][position]["count"], 24);
    let back = read_mesh(&bytes, Format::Glb).unwrap();
    assert_eq!(back.positions.len(), 8);
    assert_eq!(back.faces.len(), 12);
    assert_eq!(back, cube);
    let info = nexus_core::mesh::mesh_info(&back.into_mesh());
    assert_eq!(info.boundary_edges, 0);
    assert_eq!((info.vertices, info.faces, info.edges), (8, 12, 18));
    assert_eq!(info.components, 1);
    assert!(info.watertight && info.manifold && info.consistently_oriented);
    // The same from a file, as `nexus info cube.glb` reads it.
    let dir = temp_dir("glb-cube");
    write_mesh_file(&dir.join("cube.glb"), &cube).unwrap();
    assert_eq!(read_mesh_file(&dir.join("cube.glb")).unwrap(), cube);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn round_trips_are_exact() {
    let points = MeshData {
        positions: vec![[1.0, 2.0, 3.0], [-4.5, 0.25, 1e-7]],
        normals: Some(vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
        faces: Vec::new(),
    };
    for format in [Format::Obj, Format::Ply, Format::Glb] {
        for m in [
            unit_quad(),
            cube(),
            awkward(),
            points.clone(),
            MeshData {
                normals: None,
                ..points.clone()
            },
        ] {
            let bytes = write_mesh(&m, format).unwrap();
            assert_eq!(Format::sniff(&bytes), Some(format));
            let back = read_mesh(&bytes, format).unwrap();
            assert_eq!(back.faces, m.faces, "{format}");
            if format == Format::Glb && m.normals.is_none() && !m.faces.is_empty() {
                // GLB adds normals to a mesh. A flat quad needs no split, so
                // they stay; the cube's vertices are split at its edges and
                // weld back on reading, their normals disagreeing: none.
                let expected = (m.positions.len() == 4).then(|| vec![[0.0, 0.0, 1.0]; 4]);
                assert_eq!(back.normals, expected);
            } else {
                assert_eq!(back.normals, m.normals, "{format}");
            }
            let bits = |m: &MeshData| {
                m.positions
                    .iter()
                    .map(|p| p.map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(
                bits(&back),
                bits(&m),
                "{format}: positions must be bit-exact"
            );
        }
    }
}

#[test]
fn writers_reject_invalid_meshes_and_unwritable_formats() {
    let mut m = unit_quad();
    m.faces.push([0, 1, 9]);
    assert!(matches!(
        write_mesh(&m, Format::Ply),
        Err(FormatError::InvalidMesh(_))
    ));
    assert!(matches!(
        write_mesh(&MeshData::default(), Format::Glb),
        Err(FormatError::InvalidMesh(MeshError::Empty))
    ));
    for format in [Format::Stl, Format::Gltf] {
        assert_eq!(
            write_mesh(&unit_quad(), format).unwrap_err(),
            FormatError::Unsupported {
                format,
                what: "writing".into()
            }
        );
    }
}

#[test]
fn ply_writer_header_is_as_documented() {
    let bytes = write_mesh(&unit_quad(), Format::Ply).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(header.contains("element vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar uint vertex_indices\n"));
    assert_eq!(bytes.len() - end, 4 * 12 + 2 * 13);
    let points = write_mesh(
        &MeshData {
            faces: Vec::new(),
            ..unit_quad()
        },
        Format::Ply,
    )
    .unwrap();
    assert!(!String::from_utf8_lossy(&points).contains("element face"));
}

/// The GLB container and JSON follow the spec, checked here field by field.
#[test]
fn glb_writer_output_follows_the_spec() {
    let m = MeshData {
        normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
        ..unit_quad()
    };
    let mut m = m;
    m.positions[2] = [1.0, 1.0, -2.5];
    let bytes = write_mesh(&m, Format::Glb).unwrap();
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    assert_eq!(&bytes[0..4], b"glTF");
    assert_eq!(u32_at(4), 2);
    assert_eq!(u32_at(8), bytes.len());
    let json_len = u32_at(12);
    assert_eq!(&bytes[16..20], b"JSON");
    assert_eq!(json_len % 4, 0);
    let bin_at = 20 + json_len;
    assert_eq!(bin_at % 4, 0);
    let bin_len = u32_at(bin_at);
    assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
    assert_eq!(bin_len % 4, 0);
    assert_eq!(bin_at + 8 + bin_len, bytes.len());
    // 4 positions + 4 normals (12 bytes each) + 6 u32 indices.
    assert_eq!(bin_len, 4 * 12 + 4 * 12 + 6 * 4);
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..bin_at]).unwrap();
    assert_eq!(doc["asset"]["version"], "2.0");
    assert_eq!(doc["buffers"][0]["byteLength"], bin_len);
    let prim = &doc["meshes"][0]["primitives"][0];
    assert_eq!(prim["mode"], 4);
    let pos = &doc["accessors"][prim["attributes"]["POSITION"].as_u64().unwrap() as usize];
    assert_eq!(pos["min"], json!([0.0, 0.0, -2.5]));
    assert_eq!(pos["max"], json!([1.0, 1.0, 0.0]));
    assert_eq!(pos["componentType"], 5126);
    let idx = &doc["accessors"][prim["indices"].as_u64().unwrap() as usize];
    assert_eq!(idx["componentType"], 5125);
    assert_eq!(idx["count"], 6);
    assert!(prim["attributes"]["NORMAL"].is_u64());
    for view in doc["bufferViews"].as_array().unwrap() {
        assert_eq!(view["byteOffset"].as_u64().unwrap() % 4, 0);
    }
    // Points: a POINTS primitive without indices.
    let points = write_mesh(
        &MeshData {
            faces: Vec::new(),
            ..unit_quad()
        },
        Format::Glb,
    )
    .unwrap();
    let json_len = u32::from_le_bytes(points[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&points[20..20 + json_len]).unwrap();
    assert_eq!(doc["meshes"][0]["primitives"][0]["mode"], 0);
    assert!(doc["meshes"][0]["primitives"][0].get("indices").is_none());
}

#[test]
fn obj_writer_uses_shortest_floats() {
    let text = String::from_utf8(write_mesh(&mesh(&[[0.1, 2.0, -0.5]], &[]), Format::Obj).unwrap())
        .unwrap();
    assert!(text.contains("\nv 0.1 2 -0.5\n"), "{text}");
}

// ---------------------------------------------------------------- files

#[test]
fn files_by_extension_and_by_content() {
    let dir = temp_dir("files");
    for name in ["a.ply", "a.OBJ", "a.glb"] {
        let path = dir.join(name);
        write_mesh_file(&path, &unit_quad()).unwrap();
        // GLB adds the normals.
        assert_eq!(
            read_mesh_file(&path).unwrap().mesh(),
            unit_quad().mesh(),
            "{name}"
        );
    }
    // Without a known extension the content decides.
    std::fs::copy(dir.join("a.ply"), dir.join("a.mesh")).unwrap();
    assert_eq!(read_mesh_file(&dir.join("a.mesh")).unwrap(), unit_quad());
    std::fs::write(dir.join("b.mesh"), b"nothing here").unwrap();
    assert!(matches!(
        read_mesh_file(&dir.join("b.mesh")),
        Err(FormatError::UnknownFormat { .. })
    ));
    assert!(matches!(
        write_mesh_file(&dir.join("a.xyz"), &unit_quad()),
        Err(FormatError::UnknownFormat { .. })
    ));
    let e = read_mesh_file(&dir.join("missing.ply")).unwrap_err();
    assert!(
        matches!(&e, FormatError::Io { path, .. } if path.ends_with("missing.ply")),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn error_messages_are_one_line() {
    let errors = [
        FormatError::Malformed {
            format: Format::Ply,
            at: Some(Location::Line(12)),
            message: "expected 3 coordinates, found 2".into(),
        },
        FormatError::Truncated {
            format: Format::Stl,
            at: Some(Location::Byte(80)),
            message: "x".into(),
        },
        FormatError::TooLarge {
            format: Format::Obj,
            what: "vertices",
            count: 9,
            limit: 8,
        },
        FormatError::UnknownFormat {
            name: "a.xyz".into(),
        },
    ];
    let shown: Vec<String> = errors.iter().map(ToString::to_string).collect();
    assert_eq!(shown[0], "PLY: line 12: expected 3 coordinates, found 2");
    assert_eq!(shown[1], "STL: byte 80: truncated: x");
    assert_eq!(shown[2], "OBJ: 9 vertices exceed the limit of 8");
    assert!(shown.iter().all(|s| !s.contains('\n')));
}

// ---------------------------------------------------------------- real data

/// Reads a few validation meshes from `<workspace>/../shared/data` and checks
/// their counts against the manifest. The data sits beside the clone on every
/// machine that runs this suite, so its absence is a failure.
#[test]
fn real_validation_meshes_match_the_manifest() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let manifest = std::fs::read_to_string(data.join("manifest.jsonl")).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (the shared data must sit beside the clone)",
            data.display()
        )
    });
    let rows: Vec<serde_json::Value> = manifest
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|r: &serde_json::Value| r["split"] == "val")
        .take(4)
        .collect();
    assert_eq!(rows.len(), 4);
    for row in rows {
        let path = data.join("meshes").join(row["file"].as_str().unwrap());
        let m = read_mesh_file(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            m.positions.len() as u64,
            row["verts"].as_u64().unwrap(),
            "{}",
            path.display()
        );
        assert_eq!(
            m.faces.len() as u64,
            row["faces"].as_u64().unwrap(),
            "{}",
            path.display()
        );
        assert_eq!(m.normals, None);
    }
}

// ---------------------------------------------------------------- properties

mod properties {
    use super::*;
    use proptest::prelude::*;

    fn meshes() -> impl Strategy<Value = MeshData> {
        (1usize..20).prop_flat_map(|n| {
            // Signed zeros and ones: some positions repeat.
            let coord = prop_oneof![
                any::<f32>().prop_filter("finite", |c| c.is_finite()),
                -2.0f32..2.0,
                prop_oneof![Just(0.0f32), Just(-0.0), Just(1.0)],
            ];
            (
                proptest::collection::vec([coord.clone(), coord.clone(), coord], n),
                proptest::collection::vec([0..n as u32, 0..n as u32, 0..n as u32], 0..30),
                proptest::option::of(proptest::collection::vec(
                    [-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0],
                    n,
                )),
            )
                .prop_map(|(positions, faces, normals)| MeshData {
                    positions,
                    normals,
                    faces,
                })
        })
    }

    fn bits(positions: &[[f32; 3]]) -> Vec<[u32; 3]> {
        positions.iter().map(|p| p.map(f32::to_bits)).collect()
    }

    /// What the glTF reader's weld should make of `m`, found the slow way:
    /// the first vertex at each position (`-0.0` equal to `0.0`), in order,
    /// and the faces renumbered, less the ones the merge collapses.
    fn welded(m: &MeshData) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut positions: Vec<[f32; 3]> = Vec::new();
        let remap: Vec<u32> = m
            .positions
            .iter()
            .map(|p| match positions.iter().position(|q| q == p) {
                Some(i) => i as u32,
                None => {
                    positions.push(*p);
                    positions.len() as u32 - 1
                }
            })
            .collect();
        let distinct = |f: &[u32; 3]| f[0] != f[1] && f[1] != f[2] && f[0] != f[2];
        let faces = m
            .faces
            .iter()
            .map(|f| (f, f.map(|i| remap[i as usize])))
            .filter(|(f, w)| distinct(w) || !distinct(f))
            .map(|(_, w)| w)
            .collect();
        (positions, faces)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn write_then_read_gives_back_the_mesh(m in meshes()) {
            let back = read_mesh(&write_mesh(&m, Format::Ply).unwrap(), Format::Ply).unwrap();
            prop_assert_eq!(&back, &m);
            // GLB: written with unit normals, a vertex split into copies at
            // creases when they are computed; read back welded, which gives
            // the mesh again when its positions are distinct, and its weld
            // otherwise.
            let back = read_mesh(&write_mesh(&m, Format::Glb).unwrap(), Format::Glb).unwrap();
            let (positions, faces) = welded(&m);
            let distinct = positions.len() == m.positions.len();
            prop_assert_eq!(bits(&back.positions), bits(&positions));
            prop_assert_eq!(&back.faces, &faces);
            if distinct {
                prop_assert_eq!(bits(&back.positions), bits(&m.positions));
                prop_assert_eq!(&back.faces, &m.faces);
            }
            match (&m.normals, m.faces.is_empty()) {
                // A point cloud without normals gets none.
                (None, true) => prop_assert_eq!(&back.normals, &None),
                // Computed normals: kept when no vertex was split (nor merged).
                (None, false) => {}
                // Given normals, made unit length: the vertices are not
                // split, so with distinct positions nothing merges.
                (Some(given), _) => {
                    if distinct {
                        prop_assert!(back.normals.is_some());
                    }
                    for (b, n) in back.normals.iter().flatten().zip(given) {
                        let len = n.iter().map(|c| c * c).sum::<f32>().sqrt();
                        if distinct && len > 1e-3 {
                            let dot: f32 = (0..3).map(|a| b[a] * n[a] / len).sum();
                            prop_assert!(dot > 0.9999, "{:?} for {:?}", b, n);
                        }
                    }
                }
            }
            for n in back.normals.iter().flatten() {
                let len = n.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
                prop_assert!((len - 1.0).abs() < 1e-6, "{:?}", n);
            }
            // OBJ keeps normals only when every vertex is used by a face (or there are no faces).
            let back = read_mesh(&write_mesh(&m, Format::Obj).unwrap(), Format::Obj).unwrap();
            prop_assert_eq!(&back.positions, &m.positions);
            prop_assert_eq!(&back.faces, &m.faces);
            let all_used = m.faces.is_empty()
                || (0..m.positions.len() as u32).all(|v| m.faces.iter().any(|f| f.contains(&v)));
            if all_used {
                prop_assert_eq!(&back.normals, &m.normals);
            } else {
                prop_assert_eq!(&back.normals, &None);
            }
        }

        #[test]
        fn readers_never_panic_on_mutated_files(m in meshes(), cut in any::<prop::sample::Index>(), flip in any::<(prop::sample::Index, u8)>()) {
            for format in [Format::Ply, Format::Obj, Format::Glb] {
                let mut bytes = write_mesh(&m, format).unwrap();
                let i = flip.0.index(bytes.len());
                bytes[i] ^= flip.1;
                let _ = read_mesh(&bytes, format);
                let _ = read_mesh(&bytes[..cut.index(bytes.len())], format);
            }
        }
    }
}
