//! Mesh and point-cloud files for Nexus: readers for PLY, OBJ, STL, glTF and
//! GLB, writers for OBJ, PLY and GLB.
//!
//! Everything works from bytes ([`read_mesh`], [`write_mesh`]), so the same
//! code runs in WebAssembly without a file system; [`read_mesh_file`] and
//! [`write_mesh_file`] add paths (and external glTF buffers) on top.
//!
//! # Untrusted input
//!
//! The readers are safe for untrusted input: malformed data returns a
//! [`FormatError`], never a panic. No buffer is sized from a header count
//! before checking that the remaining bytes could hold that many elements,
//! and at most [`MAX_ELEMENTS`] vertices and faces are accepted. Every decoded
//! mesh is validated as [`nexus_core::Mesh::validate`] does (at least one
//! vertex, finite coordinates, face indices in range) plus finite normals.
//! The four readers are fuzzed (`fuzz/fuzz_targets/read_*.rs`), with a
//! write-then-read round trip as the oracle.
//!
//! # What each reader supports
//!
//! | format | supported | not supported (error) / dropped |
//! |---|---|---|
//! | PLY | `ascii`, `binary_little_endian`, `binary_big_endian`; `vertex` `x y z` of any numeric type, optional `nx ny nz`; faces as `vertex_indices` or `vertex_index` lists of any integer type, polygons fan-triangulated; unknown elements and properties (lists too) skipped | faces with fewer than 3 corners, negative or float indices (error); trailing bytes after a binary body (error) |
//! | OBJ | `v` (extra `w` or colour values ignored), `vn`, `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn`, negative (relative) indices, polygons fan-triangulated, all objects and groups merged, `#` comments, `\` line continuations | `vt`, `l`, `p`, materials and other statements are ignored |
//! | STL | ascii (several `solid`s merged; read as ascii when it starts with `solid`, unless its length is exactly a binary STL's and it has control bytes) and binary (a `solid` header is fine); exactly equal positions are welded into an indexed mesh | facet normals are dropped; degenerate and duplicate triangles are dropped by the weld; a binary triangle count that disagrees with the length, and a corner that is not finite (named by facet and vertex), are errors |
//! | glTF / GLB | every mesh and primitive of the scene (`scene`, else scene 0, else all root nodes, else all meshes), node transforms (matrix or TRS) through the hierarchy, meshes instanced per node; modes TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN (faces) and POINTS (points); indexed and non-indexed; all accessor component types, `normalized` and `KHR_mesh_quantization` positions, `byteStride`, sparse accessors and accessors without a bufferView (zeros, at most 2^20 elements); buffers in the GLB BIN chunk, `data:` URIs, and (from a path) external files inside the glTF's own folder (percent-decoded, then resolved; `../`, absolute paths, links out and files that are not regular are errors); exactly equal positions (after the node transforms) are welded, see below | LINES primitives, skins and morph targets are ignored (rest pose); `KHR_draco_mesh_compression`, `EXT_meshopt_compression`, `KHR_meshopt_compression` and `EXT_mesh_gpu_instancing` are errors; external URIs from bytes alone are errors |
//!
//! Normals: PLY keeps `nx ny nz`. OBJ keeps per-vertex normals only when every
//! vertex gets exactly one normal value from the faces that use it (or, with no
//! faces, when there are as many `vn` as `v` lines); otherwise they are dropped.
//! glTF keeps normals only when every contributing primitive has them; they
//! are transformed by the inverse transpose of the node matrix and
//! renormalized. STL normals are per facet and are dropped.
//!
//! Welding: STL and glTF merge the vertices whose positions are exactly
//! equal (the same `f32` bits, `-0.0` equal to `0.0`; for glTF after the
//! node transforms, across all primitives and instances), keeping each
//! position once, at its first occurrence, in order. A glTF file splits a
//! vertex wherever its normals (or UVs) differ, as the GLB writer does at
//! creases; welded, the mesh's topology is its own again: a cube written as
//! GLB reads back with its 8 vertices, closed, not as 6 loose sides of 24.
//! A mesh whose positions are distinct reads back unchanged. Faces the merge
//! collapses (distinct vertices that become one) are dropped, as STL drops
//! them; STL also drops duplicate triangles and glTF keeps the file's own
//! faces, degenerate or repeated ones too. glTF normals survive the weld
//! only when every merged vertex's normal agrees with the first one's
//! (within 1e-6 per component); otherwise the mesh is read without normals,
//! as the generator samples the surface and needs none. PLY and OBJ are
//! indexed formats and are read as they are.
//!
//! # Writers
//!
//! OBJ writes `v`, `vn` and `f` lines with shortest round-trip float
//! formatting, so reading gives back the same bits. PLY writes
//! `binary_little_endian` with `float` coordinates (and normals) and
//! `list uchar uint vertex_indices`. GLB writes one mesh with one primitive
//! (POSITION with min/max, NORMAL, `u32` indices; POINTS when there are no
//! faces) and one material, so that a viewer such as three.js shades it
//! without further work: a neutral grey, rough (0.8), non-metallic,
//! double-sided PBR material. Given normals are written made unit length,
//! one per vertex. Without them a mesh gets crease-aware normals: a vertex is
//! split into copies where its faces meet at more than
//! [`CREASE_ANGLE_DEGREES`], so hard edges render faceted and curved regions
//! smooth; a cube is written with 24 vertices, a smooth mesh with its own.
//! The copies sit beside their vertex, so reading such a GLB welds them back
//! into the mesh written, with the same vertex numbers and faces when its
//! positions are distinct (and its normals only when no vertex was split). A
//! point cloud without normals gets none. STL and glTF (JSON) writing is
//! not supported.
#![warn(missing_docs)]

mod contained;
mod error;
mod glb;
mod gltf;
mod normals;
mod obj;
mod ply;
mod stl;
mod weld;

use std::path::Path;

use nexus_core::mesh::MeshError;
use nexus_core::Mesh;

pub use contained::{contained_path, read_contained, ContainedError};
pub use error::{FormatError, Location};

/// The most vertices, and the most faces, any reader accepts.
/// 2^26 (67M): ten times the largest inputs the pipeline is sized for, and
/// small enough that the worst case (a glTF instancing one mesh many times)
/// stays under 2 GiB of output, inside a 32-bit wasm heap. For glTF it
/// bounds the sum over every mesh instance (each node that draws a mesh,
/// each primitive, shared accessors counted each time they are used), which
/// is checked from the accessors' counts before anything is decoded.
pub const MAX_ELEMENTS: usize = 1 << 26;

/// The crease angle of the normals the GLB writer computes, in degrees: where
/// two faces meet at a sharper angle the edge renders hard (the vertices are
/// split), elsewhere the shading is smooth. 40 degrees keeps the edges of
/// boxes, wedges and other low-poly shapes (60 to 90 degrees) faceted while
/// smoothing curved surfaces tessellated in steps of up to about 30 degrees.
pub const CREASE_ANGLE_DEGREES: f64 = 40.0;

/// A decoded mesh or point cloud (a point cloud has no faces).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshData {
    /// Vertex positions in the file's own frame (glTF: after the node
    /// transforms); not normalized.
    pub positions: Vec<[f32; 3]>,
    /// Per-vertex normals, one per position, when the file has them.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Triangles as indices into `positions`; empty for a point cloud.
    pub faces: Vec<[u32; 3]>,
}

impl MeshData {
    /// The core mesh (positions and faces), dropping the normals.
    pub fn into_mesh(self) -> Mesh {
        Mesh {
            positions: self.positions,
            faces: self.faces,
        }
    }

    /// A copy of the positions and faces as a core mesh.
    pub fn mesh(&self) -> Mesh {
        Mesh {
            positions: self.positions.clone(),
            faces: self.faces.clone(),
        }
    }

    /// Checks what [`Mesh::validate`] checks (vertices present, finite,
    /// indices in range), without copying, plus one finite normal per vertex.
    pub fn validate(&self) -> Result<(), FormatError> {
        if self.positions.is_empty() {
            return Err(MeshError::Empty.into());
        }
        if self.positions.len() > u32::MAX as usize {
            return Err(MeshError::TooManyVertices(self.positions.len()).into());
        }
        nexus_core::mesh::check_finite(&self.positions)?;
        nexus_core::mesh::check_faces(&self.faces, self.positions.len())?;
        if let Some(normals) = &self.normals {
            if normals.len() != self.positions.len() {
                return Err(FormatError::NormalCount {
                    normals: normals.len(),
                    vertices: self.positions.len(),
                });
            }
            if let Some(vertex) = normals
                .iter()
                .position(|n| !n.iter().all(|c| c.is_finite()))
            {
                return Err(FormatError::NonFiniteNormal { vertex });
            }
        }
        Ok(())
    }
}

impl From<Mesh> for MeshData {
    fn from(mesh: Mesh) -> Self {
        MeshData {
            positions: mesh.positions,
            normals: None,
            faces: mesh.faces,
        }
    }
}

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Stanford PLY (`.ply`), ascii or binary.
    Ply,
    /// Wavefront OBJ (`.obj`).
    Obj,
    /// STL (`.stl`), ascii or binary.
    Stl,
    /// glTF 2.0 JSON (`.gltf`).
    Gltf,
    /// Binary glTF 2.0 (`.glb`).
    Glb,
}

impl core::fmt::Display for Format {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Format::Ply => "PLY",
            Format::Obj => "OBJ",
            Format::Stl => "STL",
            Format::Gltf => "glTF",
            Format::Glb => "GLB",
        })
    }
}

impl Format {
    /// The format named by the file extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => Format::Ply,
            "obj" => Format::Obj,
            "stl" => Format::Stl,
            "gltf" => Format::Gltf,
            "glb" => Format::Glb,
            _ => return None,
        })
    }

    /// The format recognised from the content: the `ply` and `glTF` magics,
    /// a JSON object (glTF), a binary STL whose length matches its triangle
    /// count or a text file starting with `solid` (STL), and last a text file
    /// with a `v ` line (OBJ).
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
            return Some(Format::Ply);
        }
        if bytes.starts_with(b"glTF") {
            return Some(Format::Glb);
        }
        let text = bytes.trim_ascii_start();
        if text.starts_with(b"{") {
            return Some(Format::Gltf);
        }
        if stl::binary_size_matches(bytes) || text.starts_with(b"solid") {
            return Some(Format::Stl);
        }
        if obj::looks_like_obj(bytes) {
            return Some(Format::Obj);
        }
        None
    }
}

/// Reads a mesh from bytes. glTF buffers must be in the GLB BIN chunk or in
/// `data:` URIs; an external URI is an [`FormatError::Unsupported`] error
/// (use [`read_mesh_file`]).
pub fn read_mesh(bytes: &[u8], format: Format) -> Result<MeshData, FormatError> {
    read_with(bytes, format, None)
}

/// Reads a mesh file; the format comes from the extension, else from the
/// content. External glTF buffers are read relative to the file.
pub fn read_mesh_file(path: &Path) -> Result<MeshData, FormatError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, &e))?;
    let format = Format::from_path(path)
        .or_else(|| Format::sniff(&bytes))
        .ok_or_else(|| FormatError::UnknownFormat {
            name: path.display().to_string(),
        })?;
    read_with(&bytes, format, path.parent())
}

fn read_with(bytes: &[u8], format: Format, dir: Option<&Path>) -> Result<MeshData, FormatError> {
    let mesh = match format {
        Format::Ply => ply::read(bytes)?,
        Format::Obj => obj::read(bytes)?,
        Format::Stl => stl::read(bytes)?,
        Format::Gltf | Format::Glb => gltf::read(bytes, format, dir)?,
    };
    mesh.validate()?;
    Ok(mesh)
}

/// Encodes a mesh as OBJ, PLY or GLB (after [`MeshData::validate`]).
pub fn write_mesh(mesh: &MeshData, format: Format) -> Result<Vec<u8>, FormatError> {
    mesh.validate()?;
    match format {
        Format::Obj => Ok(obj::write(mesh)),
        Format::Ply => Ok(ply::write(mesh)),
        Format::Glb => glb::write(mesh),
        Format::Stl | Format::Gltf => Err(FormatError::unsupported(format, "writing")),
    }
}

/// The format [`write_mesh_file`] would write to `path`, or why it cannot:
/// checked before the work that makes the mesh, so a bad `-o` costs nothing.
pub fn writable_format(path: &Path) -> Result<Format, FormatError> {
    let format = Format::from_path(path).ok_or_else(|| FormatError::UnknownFormat {
        name: path.display().to_string(),
    })?;
    match format {
        Format::Obj | Format::Ply | Format::Glb => Ok(format),
        Format::Stl | Format::Gltf => Err(FormatError::unsupported(format, "writing")),
    }
}

/// Writes a mesh file in the format named by the extension.
pub fn write_mesh_file(path: &Path, mesh: &MeshData) -> Result<(), FormatError> {
    let format = writable_format(path)?;
    let bytes = write_mesh(mesh, format)?;
    std::fs::write(path, bytes).map_err(|e| io_error(path, &e))
}

fn io_error(path: &Path, e: &std::io::Error) -> FormatError {
    FormatError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// `Err(TooLarge)` when `count` exceeds [`MAX_ELEMENTS`].
fn check_count(format: Format, what: &'static str, count: u64) -> Result<usize, FormatError> {
    if count > MAX_ELEMENTS as u64 {
        return Err(FormatError::TooLarge {
            format,
            what,
            count,
            limit: MAX_ELEMENTS as u64,
        });
    }
    Ok(count as usize)
}

/// Appends the fan triangulation `(c0, ci, ci+1)` of a polygon.
fn fan(corners: &[u32], faces: &mut Vec<[u32; 3]>) {
    for i in 1..corners.len().saturating_sub(1) {
        faces.push([corners[0], corners[i], corners[i + 1]]);
    }
}
