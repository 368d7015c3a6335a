//! glTF 2.0 and GLB reader: every mesh instance of the scene, with node
//! transforms applied, its vertices welded by position (`weld.rs`).
//!
//! Untrusted input: every index into the JSON arrays is checked, every
//! accessor's last element must lie inside its bufferView and the view inside
//! its buffer before anything is decoded (so decoded data is bounded by the
//! input size), and so must a sparse accessor's indices and values, the
//! indices strictly increasing below the accessor's count. An accessor
//! without a bufferView is zeros (glTF 2.0, 3.6.2.3): no bytes back its
//! count, which only the caps below bound. The node hierarchy is walked with
//! an explicit stack and each node may be reached once (cycles and shared
//! children are errors), every accessor is capped at [`crate::MAX_ELEMENTS`]
//! elements and the output at as many vertices and faces. The output's cap is
//! checked before anything is decoded, on the sum over all mesh instances
//! (nodes that share a mesh, primitives that share accessors), so a small
//! file that instances a mesh thousands of times, or whose accessors are
//! zeros of a huge count, is refused at once, and memory stays proportional
//! to what the output holds.

use std::borrow::Cow;
use std::path::Path;

use glam::{DMat3, DMat4, DQuat, DVec3};
use serde_json::Value;

use crate::contained::{read_contained, ContainedError};
use crate::{check_count, Format, FormatError, Location, MeshData};

/// The most elements of an accessor without a bufferView (zeros, but for its
/// sparse values): no input bytes back them, so a file of a few hundred
/// bytes could otherwise ask for [`crate::MAX_ELEMENTS`] of them, about 1 GB.
/// 2^20 is far above any real use (a morph target's base, or a few sparse
/// replacements over zeros).
const MAX_ZERO_ELEMENTS: usize = 1 << 20;

/// The largest external buffer read (2 GiB, the most a 32-bit wasm heap could hold).
const MAX_BUFFER_BYTES: u64 = 1 << 31;

const GLB_MAGIC: &[u8; 4] = b"glTF";
pub(crate) const CHUNK_JSON: u32 = 0x4E4F_534A;
pub(crate) const CHUNK_BIN: u32 = 0x004E_4942;

/// Extensions that change the geometry and that this reader cannot decode.
const UNSUPPORTED_EXTENSIONS: [&str; 4] = [
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_meshopt_compression",
    "EXT_mesh_gpu_instancing",
];

const MODE_POINTS: u64 = 0;
const MODE_TRIANGLES: u64 = 4;
const MODE_TRIANGLE_STRIP: u64 = 5;
const MODE_TRIANGLE_FAN: u64 = 6;

/// The scene's meshes, welded: vertices with exactly equal positions merged
/// (see `weld.rs`), so that the vertices a writer split for its normals (the
/// GLB writer's at creases, every exporter's at UV and normal seams) are one
/// vertex again. The mesh is validated before the weld, so errors name the
/// file's own vertex numbers.
pub(crate) fn read(
    bytes: &[u8],
    format: Format,
    dir: Option<&Path>,
) -> Result<MeshData, FormatError> {
    let mesh = read_unwelded(bytes, format, dir)?;
    mesh.validate()?;
    Ok(crate::weld::weld_indexed(mesh))
}

/// The scene's meshes with their vertices as the file has them.
pub(crate) fn read_unwelded(
    bytes: &[u8],
    format: Format,
    dir: Option<&Path>,
) -> Result<MeshData, FormatError> {
    let (json, bin) = if bytes.starts_with(GLB_MAGIC) {
        split_glb(bytes)?
    } else if format == Format::Glb {
        return Err(FormatError::malformed(
            format,
            Some(Location::Byte(0)),
            "missing the magic \"glTF\"",
        ));
    } else {
        (bytes, None)
    };
    // Name the container actually found in errors, whatever the caller said.
    let format = if bytes.starts_with(GLB_MAGIC) {
        Format::Glb
    } else {
        Format::Gltf
    };
    // Some writers pad the JSON chunk with NULs instead of spaces.
    let end = json.iter().rposition(|&b| b != 0).map_or(0, |e| e + 1);
    let json = &json[..end];
    let json: Value = serde_json::from_slice(json).map_err(|e| {
        FormatError::malformed(
            format,
            Some(Location::Line(e.line())),
            format!("invalid JSON: {e}"),
        )
    })?;
    let mut doc = Document::new(format, &json, bin, dir)?;
    doc.read_scene()
}

/// The JSON and BIN chunks of a GLB container.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), FormatError> {
    const F: Format = Format::Glb;
    let word = |o: usize| -> Option<u32> {
        let b = bytes.get(o..o + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (Some(version), Some(length)) = (word(4), word(8)) else {
        return Err(FormatError::truncated(
            F,
            Some(Location::Byte(bytes.len())),
            "the 12-byte header is incomplete",
        ));
    };
    if version != 2 {
        return Err(FormatError::unsupported(
            F,
            format!("GLB version {version}"),
        ));
    }
    let length = length as usize;
    if length > bytes.len() {
        return Err(FormatError::truncated(
            F,
            Some(Location::Byte(8)),
            format!(
                "the header announces {length} bytes, the input has {}",
                bytes.len()
            ),
        ));
    }
    if length < bytes.len() {
        return Err(FormatError::malformed(
            F,
            Some(Location::Byte(length)),
            format!(
                "{} trailing bytes after the announced length",
                bytes.len() - length
            ),
        ));
    }
    let mut pos = 12;
    let mut json = None;
    let mut bin = None;
    while pos < length {
        let (Some(len), Some(kind)) = (word(pos), word(pos + 4)) else {
            return Err(FormatError::truncated(
                F,
                Some(Location::Byte(pos)),
                "an incomplete chunk header",
            ));
        };
        let start = pos + 8;
        let Some(data) = start
            .checked_add(len as usize)
            .and_then(|end| bytes.get(start..end))
        else {
            return Err(FormatError::truncated(
                F,
                Some(Location::Byte(pos)),
                format!("a chunk of {len} bytes runs past the end"),
            ));
        };
        match kind {
            CHUNK_JSON if json.is_none() && pos == 12 => json = Some(data),
            CHUNK_BIN if bin.is_none() && json.is_some() => bin = Some(data),
            CHUNK_JSON | CHUNK_BIN => {
                return Err(FormatError::malformed(
                    F,
                    Some(Location::Byte(pos)),
                    "a JSON or BIN chunk out of place",
                ))
            }
            _ => {}
        }
        pos = start + data.len();
    }
    let json = json.ok_or_else(|| {
        FormatError::malformed(F, Some(Location::Byte(12)), "the first chunk is not JSON")
    })?;
    Ok((json, bin))
}

/// A primitive's mode and accessors.
struct Layout {
    mode: u64,
    position: usize,
    normal: Option<usize>,
    indices: Option<usize>,
}

/// What mesh instances add to the output.
#[derive(Debug, Clone, Copy)]
struct Size {
    vertices: u64,
    faces: u64,
    /// Every primitive counted has normals.
    normals: bool,
}

impl Size {
    const EMPTY: Size = Size {
        vertices: 0,
        faces: 0,
        normals: true,
    };

    /// The sum, saturating: a count past `u64::MAX` is over the limit all the same.
    fn plus(self, other: Size) -> Size {
        Size {
            vertices: self.vertices.saturating_add(other.vertices),
            faces: self.faces.saturating_add(other.faces),
            normals: self.normals && other.normals,
        }
    }
}

/// Where an accessor's elements, or a sparse accessor's indices or values,
/// lie in a buffer.
struct Span {
    buffer: usize,
    view: usize,
    /// Where the bufferView ends in the buffer.
    view_end: u64,
    /// Absolute offset of element 0 in the buffer.
    start: usize,
    stride: usize,
}

/// A decoded accessor's layout, its spans checked to end inside their views.
struct Accessor {
    /// `None` without a bufferView: every element starts as zeros, and no
    /// bytes back the count (only the element caps bound it).
    data: Option<Span>,
    count: usize,
    components: usize,
    component_type: u64,
    normalized: bool,
    sparse: Option<Sparse>,
}

/// The elements a sparse accessor replaces: `count` indices, which must
/// strictly increase below the accessor's count, and as many values of the
/// accessor's own type, both tightly packed.
struct Sparse {
    count: usize,
    index_type: u64,
    indices: Span,
    values: Span,
}

struct Document<'a> {
    f: Format,
    json: &'a Value,
    bin: Option<&'a [u8]>,
    dir: Option<&'a Path>,
    buffers: Vec<Option<Cow<'a, [u8]>>>,
    out: MeshData,
    normals: Vec<[f32; 3]>,
    all_normals: bool,
}

/// Adds the object's name to an error location.
fn item(kind: &str, i: usize) -> Option<Location> {
    Some(Location::Item(format!("{kind} {i}")))
}

impl<'a> Document<'a> {
    fn new(
        f: Format,
        json: &'a Value,
        bin: Option<&'a [u8]>,
        dir: Option<&'a Path>,
    ) -> Result<Self, FormatError> {
        if !json.is_object() {
            return Err(FormatError::malformed(f, None, "the JSON is not an object"));
        }
        let version = json
            .get("asset")
            .and_then(|a| a.get("version"))
            .and_then(Value::as_str);
        match version {
            Some(v) if v.starts_with("2.") => {}
            Some(v) => return Err(FormatError::unsupported(f, format!("glTF version {v}"))),
            None => return Err(FormatError::malformed(f, None, "missing asset.version")),
        }
        for name in strings(json.get("extensionsRequired")) {
            if UNSUPPORTED_EXTENSIONS.contains(&name) {
                return Err(FormatError::unsupported(f, name));
            }
        }
        let doc = Document {
            f,
            json,
            bin,
            dir,
            buffers: Vec::new(),
            out: MeshData::default(),
            normals: Vec::new(),
            all_normals: true,
        };
        let buffers = doc.array("buffers")?.len();
        Ok(Document {
            buffers: vec![None; buffers],
            ..doc
        })
    }

    fn malformed(&self, at: Option<Location>, message: impl Into<String>) -> FormatError {
        FormatError::malformed(self.f, at, message)
    }

    /// A top-level array (missing is empty).
    fn array(&self, key: &str) -> Result<&'a [Value], FormatError> {
        match self.json.get(key) {
            None => Ok(&[]),
            Some(Value::Array(a)) => Ok(a),
            Some(_) => Err(self.malformed(None, format!("{key} is not an array"))),
        }
    }

    /// Element `i` of the top-level array `key` (`kind` names it in errors).
    fn object(&self, key: &str, kind: &str, i: usize) -> Result<&'a Value, FormatError> {
        let list = self.array(key)?;
        list.get(i).filter(|v| v.is_object()).ok_or_else(|| {
            self.malformed(
                item(kind, i),
                format!("does not exist ({} {key})", list.len()),
            )
        })
    }

    /// An optional non-negative integer property.
    fn uint(
        &self,
        v: &Value,
        key: &str,
        at: impl Fn() -> Option<Location>,
    ) -> Result<Option<u64>, FormatError> {
        match v.get(key) {
            None => Ok(None),
            Some(x) => x.as_u64().map(Some).ok_or_else(|| {
                self.malformed(at(), format!("{key} is not a non-negative integer"))
            }),
        }
    }

    fn index(
        &self,
        v: &Value,
        key: &str,
        at: impl Fn() -> Option<Location>,
    ) -> Result<Option<usize>, FormatError> {
        Ok(self
            .uint(v, key, at)?
            .map(|i| usize::try_from(i).unwrap_or(usize::MAX)))
    }

    /// `count` numbers of the property `key`, or `None` when absent.
    fn numbers(
        &self,
        v: &Value,
        key: &str,
        count: usize,
        at: &Option<Location>,
    ) -> Result<Option<Vec<f64>>, FormatError> {
        let Some(x) = v.get(key) else { return Ok(None) };
        let values: Option<Vec<f64>> = x
            .as_array()
            .filter(|a| a.len() == count)
            .and_then(|a| a.iter().map(Value::as_f64).collect());
        values.map(Some).ok_or_else(|| {
            self.malformed(
                at.clone(),
                format!("{key} is not an array of {count} numbers"),
            )
        })
    }

    fn read_scene(&mut self) -> Result<MeshData, FormatError> {
        let instances = self.instances()?;
        self.budget(&instances)?;
        for &(m, world) in &instances {
            self.read_mesh(m, world)?;
        }
        self.finish()
    }

    /// Every mesh the scene draws, with its world matrix, in drawing order:
    /// the JSON's structure only, nothing decoded.
    fn instances(&self) -> Result<Vec<(usize, DMat4)>, FormatError> {
        let nodes = self.array("nodes")?;
        let scenes = self.array("scenes")?;
        let roots: Vec<usize> = if !scenes.is_empty() {
            let s = self.index(self.json, "scene", || None)?.unwrap_or(0);
            let scene = self.object("scenes", "scene", s)?;
            self.index_list(scene, "nodes", item("scene", s))?
        } else if !nodes.is_empty() {
            let mut child = vec![false; nodes.len()];
            for (i, node) in nodes.iter().enumerate() {
                for c in self.index_list(node, "children", item("node", i))? {
                    if let Some(slot) = child.get_mut(c) {
                        *slot = true;
                    }
                }
            }
            (0..nodes.len()).filter(|&i| !child[i]).collect()
        } else {
            return Ok((0..self.array("meshes")?.len())
                .map(|m| (m, DMat4::IDENTITY))
                .collect());
        };
        let mut instances = Vec::new();
        let mut visited = vec![false; nodes.len()];
        let mut stack: Vec<(usize, DMat4)> = roots
            .into_iter()
            .rev()
            .map(|r| (r, DMat4::IDENTITY))
            .collect();
        while let Some((n, parent)) = stack.pop() {
            let node = self.object("nodes", "node", n)?;
            if core::mem::replace(&mut visited[n], true) {
                return Err(self.malformed(
                    item("node", n),
                    "is reached twice (a cycle, or more than one parent)",
                ));
            }
            if let Some(ext) = node.get("extensions").and_then(Value::as_object) {
                if let Some(name) = UNSUPPORTED_EXTENSIONS
                    .iter()
                    .find(|e| ext.contains_key(**e))
                {
                    return Err(FormatError::unsupported(self.f, *name));
                }
            }
            let world = parent * self.local_matrix(node, n)?;
            if let Some(m) = self.index(node, "mesh", || item("node", n))? {
                instances.push((m, world));
            }
            for c in self
                .index_list(node, "children", item("node", n))?
                .into_iter()
                .rev()
            {
                stack.push((c, world));
            }
        }
        Ok(instances)
    }

    /// Checks what the instances will expand to before decoding any of it:
    /// the sum over the instances of their meshes' vertex and face counts
    /// (from the accessors' `count`s alone) against [`crate::MAX_ELEMENTS`].
    /// A small file can instance a mesh thousands of times; this way it is
    /// refused at once, and an accepted one gets its output reserved exactly.
    fn budget(&mut self, instances: &[(usize, DMat4)]) -> Result<(), FormatError> {
        let mut sizes: Vec<Option<Size>> = vec![None; self.array("meshes")?.len()];
        let mut total = Size::EMPTY;
        for &(m, _) in instances {
            let size = match sizes.get(m).copied().flatten() {
                Some(size) => size,
                None => {
                    let size = self.mesh_size(m)?;
                    if let Some(slot) = sizes.get_mut(m) {
                        *slot = Some(size);
                    }
                    size
                }
            };
            total = total.plus(size);
        }
        let vertices = check_count(self.f, "vertices after instancing", total.vertices)?;
        let faces = check_count(self.f, "triangles after instancing", total.faces)?;
        self.out.positions.reserve_exact(vertices);
        self.out.faces.reserve_exact(faces);
        if total.normals {
            self.normals.reserve_exact(vertices);
        }
        Ok(())
    }

    /// The vertices and faces one instance of mesh `m` adds. The accessors'
    /// bytes are checked to exist (their buffers loaded, as decoding needs
    /// them anyway), so a count is taken on trust only for the zeros of an
    /// accessor without a bufferView: what is reserved is at most the input
    /// times the number of instances, or the element cap for such zeros.
    fn mesh_size(&mut self, m: usize) -> Result<Size, FormatError> {
        let mut size = Size::EMPTY;
        for (p, prim) in self.primitives(m)?.iter().enumerate() {
            let Some(layout) = self.layout(prim, m, p)? else {
                continue;
            };
            let positions = self.checked_accessor(layout.position)?.count as u64;
            let indices = match layout.indices {
                Some(i) => Some(self.checked_accessor(i)?.count as u64),
                None => None,
            };
            let corners = indices.unwrap_or(positions);
            size = size.plus(match layout.mode {
                MODE_POINTS => Size {
                    vertices: corners,
                    faces: 0,
                    normals: layout.normal.is_some(),
                },
                mode => Size {
                    vertices: positions,
                    // At most: strips and fans drop triangles with a repeated index.
                    faces: if mode == MODE_TRIANGLES {
                        corners / 3
                    } else {
                        corners.saturating_sub(2)
                    },
                    normals: layout.normal.is_some(),
                },
            });
        }
        Ok(size)
    }

    fn finish(&mut self) -> Result<MeshData, FormatError> {
        let mut out = core::mem::take(&mut self.out);
        if self.all_normals && !out.positions.is_empty() {
            out.normals = Some(core::mem::take(&mut self.normals));
        }
        Ok(out)
    }

    fn index_list(
        &self,
        v: &Value,
        key: &str,
        at: Option<Location>,
    ) -> Result<Vec<usize>, FormatError> {
        let Some(x) = v.get(key) else {
            return Ok(Vec::new());
        };
        x.as_array()
            .and_then(|a| {
                a.iter()
                    .map(|i| i.as_u64().and_then(|i| usize::try_from(i).ok()))
                    .collect()
            })
            .ok_or_else(|| self.malformed(at, format!("{key} is not an array of indices")))
    }

    fn local_matrix(&self, node: &Value, n: usize) -> Result<DMat4, FormatError> {
        let at = item("node", n);
        if let Some(m) = self.numbers(node, "matrix", 16, &at)? {
            return Ok(DMat4::from_cols_slice(&m));
        }
        let t = self
            .numbers(node, "translation", 3, &at)?
            .map_or(DVec3::ZERO, |v| DVec3::from_slice(&v));
        let s = self
            .numbers(node, "scale", 3, &at)?
            .map_or(DVec3::ONE, |v| DVec3::from_slice(&v));
        let r = match self.numbers(node, "rotation", 4, &at)? {
            Some(q) => {
                let q = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
                let len = q.length();
                if len > 0.0 && len.is_finite() {
                    q / len
                } else {
                    return Err(self.malformed(at, "rotation is not a unit quaternion"));
                }
            }
            None => DQuat::IDENTITY,
        };
        Ok(DMat4::from_scale_rotation_translation(s, r, t))
    }

    /// The primitives array of mesh `m`.
    fn primitives(&self, m: usize) -> Result<&'a [Value], FormatError> {
        let mesh = self.object("meshes", "mesh", m)?;
        match mesh.get("primitives") {
            Some(Value::Array(p)) => Ok(p),
            _ => Err(self.malformed(item("mesh", m), "has no primitives array")),
        }
    }

    fn read_mesh(&mut self, m: usize, world: DMat4) -> Result<(), FormatError> {
        for (p, prim) in self.primitives(m)?.iter().enumerate() {
            if let Some(layout) = self.layout(prim, m, p)? {
                self.read_primitive(&layout, m, p, world)?;
            }
        }
        Ok(())
    }

    /// What a primitive draws and from which accessors; `None` for the
    /// primitives that are skipped (lines, no POSITION).
    fn layout(&self, prim: &Value, m: usize, p: usize) -> Result<Option<Layout>, FormatError> {
        let at = || Some(Location::Item(format!("mesh {m} primitive {p}")));
        if let Some(ext) = prim.get("extensions").and_then(Value::as_object) {
            if let Some(name) = UNSUPPORTED_EXTENSIONS
                .iter()
                .find(|e| ext.contains_key(**e))
            {
                return Err(FormatError::unsupported(self.f, *name));
            }
        }
        let mode = self.uint(prim, "mode", at)?.unwrap_or(MODE_TRIANGLES);
        if !matches!(
            mode,
            MODE_POINTS | MODE_TRIANGLES | MODE_TRIANGLE_STRIP | MODE_TRIANGLE_FAN
        ) {
            if mode <= 3 {
                return Ok(None); // LINES, LINE_LOOP, LINE_STRIP
            }
            return Err(self.malformed(at(), format!("unknown mode {mode}")));
        }
        let attributes = prim.get("attributes").filter(|a| a.is_object());
        let Some(attributes) = attributes else {
            return Err(self.malformed(at(), "has no attributes object"));
        };
        let Some(position) = self.index(attributes, "POSITION", at)? else {
            return Ok(None); // The spec says to skip primitives without positions.
        };
        Ok(Some(Layout {
            mode,
            position,
            normal: self.index(attributes, "NORMAL", at)?,
            indices: self.index(prim, "indices", at)?,
        }))
    }

    fn read_primitive(
        &mut self,
        layout: &Layout,
        m: usize,
        p: usize,
        world: DMat4,
    ) -> Result<(), FormatError> {
        let at = || Some(Location::Item(format!("mesh {m} primitive {p}")));
        let mode = layout.mode;
        let positions = self.read_vec3(layout.position)?;
        let normals = match layout.normal {
            Some(n) => {
                let normals = self.read_vec3(n)?;
                if normals.len() != positions.len() {
                    return Err(self.malformed(
                        at(),
                        format!(
                            "{} normals for {} positions",
                            normals.len(),
                            positions.len()
                        ),
                    ));
                }
                Some(normals)
            }
            None => None,
        };
        let indices = match layout.indices {
            Some(i) => {
                let indices = self.read_indices(i)?;
                if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                    return Err(self.malformed(
                        at(),
                        format!(
                            "index {bad} is out of range for {} vertices",
                            positions.len()
                        ),
                    ));
                }
                Some(indices)
            }
            None => None,
        };
        let base = self.out.positions.len();
        // Points with indices keep only the indexed vertices.
        let (positions, normals, corners) = match (mode, indices) {
            (MODE_POINTS, Some(idx)) => (
                idx.iter().map(|&i| positions[i as usize]).collect(),
                normals.map(|n| idx.iter().map(|&i| n[i as usize]).collect()),
                Vec::new(),
            ),
            (MODE_POINTS, None) => (positions, normals, Vec::new()),
            (_, Some(idx)) => (positions, normals, idx),
            (_, None) => {
                let n = positions.len() as u32;
                (positions, normals, (0..n).collect())
            }
        };
        check_count(self.f, "vertices", (base + positions.len()) as u64)?;
        let faces = triangulate(mode, &corners).map_err(|e| self.malformed(at(), e))?;
        check_count(
            self.f,
            "triangles",
            (self.out.faces.len() + faces.len()) as u64,
        )?;
        let identity = world == DMat4::IDENTITY;
        self.out.positions.extend(positions.iter().map(|&q| {
            if identity {
                q
            } else {
                world
                    .transform_point3(DVec3::from(q.map(f64::from)))
                    .as_vec3()
                    .to_array()
            }
        }));
        match normals {
            Some(normals) if self.all_normals => {
                let cof = cofactor(DMat3::from_mat4(world));
                self.normals.extend(normals.iter().map(|&n| {
                    if identity {
                        n
                    } else {
                        let t = cof * DVec3::from(n.map(f64::from));
                        let len = t.length();
                        let t = if len > 0.0 && len.is_finite() {
                            t / len
                        } else {
                            t
                        };
                        t.as_vec3().to_array()
                    }
                }));
            }
            Some(_) => {}
            None => {
                self.all_normals = false;
                self.normals = Vec::new();
            }
        }
        // `base + i` fits u32: the vertex count is capped far below u32::MAX.
        self.out
            .faces
            .extend(faces.into_iter().map(|f| f.map(|i| (base as u32) + i)));
        Ok(())
    }

    fn accessor(&self, i: usize) -> Result<Accessor, FormatError> {
        let a = self.object("accessors", "accessor", i)?;
        let at = || item("accessor", i);
        let component_type = self
            .uint(a, "componentType", at)?
            .ok_or_else(|| self.malformed(at(), "no componentType"))?;
        let size = component_size(component_type).ok_or_else(|| {
            self.malformed(at(), format!("unknown componentType {component_type}"))
        })?;
        let components = match a.get("type").and_then(Value::as_str) {
            Some("SCALAR") => 1,
            Some("VEC2") => 2,
            Some("VEC3") => 3,
            Some("VEC4") => 4,
            Some("MAT2") => 4,
            Some("MAT3") => 9,
            Some("MAT4") => 16,
            _ => return Err(self.malformed(at(), "missing or unknown type")),
        };
        let count = self
            .uint(a, "count", at)?
            .ok_or_else(|| self.malformed(at(), "no count"))?;
        let count = check_count(self.f, "accessor elements", count)?;
        let normalized = a
            .get("normalized")
            .and_then(Value::as_bool)
            .unwrap_or(false);
        let element = (components * size) as u64;
        let data = match self.index(a, "bufferView", at)? {
            Some(view) => {
                let offset = self.uint(a, "byteOffset", at)?.unwrap_or(0);
                Some(self.span(view, offset, count, element, false, at)?)
            }
            None if count > MAX_ZERO_ELEMENTS => {
                return Err(FormatError::TooLarge {
                    format: self.f,
                    what: "accessor elements without a bufferView",
                    count: count as u64,
                    limit: MAX_ZERO_ELEMENTS as u64,
                })
            }
            None => None,
        };
        let sparse = match a.get("sparse") {
            Some(sparse) => Some(self.sparse(sparse, i, count, element)?),
            None => None,
        };
        Ok(Accessor {
            data,
            count,
            components,
            component_type,
            normalized,
            sparse,
        })
    }

    /// The `sparse` object of accessor `i`, whose `count` elements are `element` bytes each.
    fn sparse(
        &self,
        sparse: &Value,
        i: usize,
        count: usize,
        element: u64,
    ) -> Result<Sparse, FormatError> {
        let at = || Some(Location::Item(format!("accessor {i} sparse")));
        if !sparse.is_object() {
            return Err(self.malformed(at(), "is not an object"));
        }
        let replaced = self
            .uint(sparse, "count", at)?
            .ok_or_else(|| self.malformed(at(), "no count"))?;
        if replaced > count as u64 {
            return Err(self.malformed(
                at(),
                format!("count {replaced} is more than the accessor's {count} elements"),
            ));
        }
        // At most `count`, a usize.
        let replaced = replaced as usize;
        // "indices" or "values": the object, its view and offset, and its name in errors.
        let part = |key: &'static str| {
            let at = move || Some(Location::Item(format!("accessor {i} sparse {key}")));
            let part = sparse
                .get(key)
                .filter(|p| p.is_object())
                .ok_or_else(|| self.malformed(at(), "is missing or not an object"))?;
            let view = self
                .index(part, "bufferView", at)?
                .ok_or_else(|| self.malformed(at(), "no bufferView"))?;
            let offset = self.uint(part, "byteOffset", at)?.unwrap_or(0);
            Ok::<_, FormatError>((part, view, offset, at))
        };
        let (indices, view, offset, iat) = part("indices")?;
        let index_type = self
            .uint(indices, "componentType", iat)?
            .ok_or_else(|| self.malformed(iat(), "no componentType"))?;
        if !matches!(index_type, 5121 | 5123 | 5125) {
            return Err(self.malformed(
                iat(),
                format!("componentType {index_type} is not unsigned byte, short or int"),
            ));
        }
        let index_size = component_size(index_type).unwrap_or(4) as u64;
        let indices = self.span(view, offset, replaced, index_size, true, iat)?;
        let (_, view, offset, vat) = part("values")?;
        let values = self.span(view, offset, replaced, element, true, vat)?;
        Ok(Sparse {
            count: replaced,
            index_type,
            indices,
            values,
        })
    }

    /// Where `count` elements of `element` bytes lie from `offset` in
    /// bufferView `v`, checked to end inside the view (`at` names what they
    /// are in errors). `packed` elements are those of sparse indices and
    /// values, whose views the spec forbids a byteStride.
    fn span(
        &self,
        v: usize,
        offset: u64,
        count: usize,
        element: u64,
        packed: bool,
        at: impl Fn() -> Option<Location>,
    ) -> Result<Span, FormatError> {
        let view = self.object("bufferViews", "bufferView", v)?;
        let vat = || item("bufferView", v);
        if let Some(ext) = view.get("extensions").and_then(Value::as_object) {
            if let Some(name) = UNSUPPORTED_EXTENSIONS
                .iter()
                .find(|e| ext.contains_key(**e))
            {
                return Err(FormatError::unsupported(self.f, *name));
            }
        }
        let buffer = self
            .index(view, "buffer", vat)?
            .ok_or_else(|| self.malformed(vat(), "no buffer"))?;
        let view_offset = self.uint(view, "byteOffset", vat)?.unwrap_or(0);
        let view_length = self
            .uint(view, "byteLength", vat)?
            .ok_or_else(|| self.malformed(vat(), "no byteLength"))?;
        let stride = self.uint(view, "byteStride", vat)?;
        if packed && stride.is_some() {
            return Err(self.malformed(
                vat(),
                "has a byteStride, which views of sparse indices or values must not have",
            ));
        }
        let stride = stride.unwrap_or(element);
        if stride < element {
            return Err(self.malformed(
                vat(),
                format!("byteStride {stride} is less than the element size {element}"),
            ));
        }
        // The last element must end inside the view.
        let end = match count {
            0 => Some(offset),
            n => stride
                .checked_mul(n as u64 - 1)
                .and_then(|x| x.checked_add(offset))
                .and_then(|x| x.checked_add(element)),
        };
        if end.is_none_or(|e| e > view_length) {
            return Err(FormatError::truncated(
                self.f,
                at(),
                format!("{count} elements of stride {stride} from offset {offset} overrun bufferView {v} ({view_length} bytes)"),
            ));
        }
        let (Some(start), Some(stride)) = (
            view_offset
                .checked_add(offset)
                .and_then(|s| usize::try_from(s).ok()),
            usize::try_from(stride).ok(),
        ) else {
            return Err(self.malformed(at(), "offsets out of range"));
        };
        let view_end = view_offset
            .checked_add(view_length)
            .ok_or_else(|| self.malformed(vat(), "byteOffset + byteLength overflows"))?;
        Ok(Span {
            buffer,
            view: v,
            view_end,
            start,
            stride,
        })
    }

    /// Accessor `i`'s layout, with the buffers of all its spans loaded and
    /// each span's view checked to end inside its buffer.
    fn checked_accessor(&mut self, i: usize) -> Result<Accessor, FormatError> {
        let acc = self.accessor(i)?;
        let sparse = acc.sparse.iter().flat_map(|s| [&s.indices, &s.values]);
        for span in acc.data.iter().chain(sparse) {
            let f = self.f;
            let data = self.buffer(span.buffer)?;
            if span.view_end > data.len() as u64 {
                return Err(FormatError::truncated(
                    f,
                    item("bufferView", span.view),
                    format!(
                        "ends at byte {}, but buffer {} has {} bytes",
                        span.view_end,
                        span.buffer,
                        data.len()
                    ),
                ));
            }
        }
        Ok(acc)
    }

    /// The bytes of element `e` of `span`, in a buffer [`Self::checked_accessor`] loaded.
    fn element(&self, span: &Span, e: usize, size: usize) -> &[u8] {
        let data = self.buffers[span.buffer].as_deref().unwrap_or(&[]);
        let base = span.start + e * span.stride;
        &data[base..base + size]
    }

    /// The elements of a checked accessor, each decoded by `value` from its
    /// bytes: zeros without a bufferView, then the sparse values at their
    /// indices. The indices are checked before the elements are allocated.
    fn elements<T: Clone>(
        &self,
        i: usize,
        acc: &Accessor,
        zero: T,
        value: impl Fn(&[u8]) -> T,
    ) -> Result<Vec<T>, FormatError> {
        let size = acc.components * component_size(acc.component_type).unwrap_or(4);
        let replaced = match &acc.sparse {
            Some(sparse) => self.sparse_indices(i, acc.count, sparse)?,
            None => Vec::new(),
        };
        let mut out = match &acc.data {
            Some(span) => (0..acc.count)
                .map(|e| value(self.element(span, e, size)))
                .collect(),
            None => vec![zero; acc.count],
        };
        if let Some(sparse) = &acc.sparse {
            for (k, &e) in replaced.iter().enumerate() {
                out[e] = value(self.element(&sparse.values, k, size));
            }
        }
        Ok(out)
    }

    /// The indices of the elements a sparse accessor replaces, each checked
    /// to be below the accessor's `count` and above the one before.
    fn sparse_indices(
        &self,
        i: usize,
        count: usize,
        sparse: &Sparse,
    ) -> Result<Vec<usize>, FormatError> {
        let at = || Some(Location::Item(format!("accessor {i} sparse indices")));
        let size = component_size(sparse.index_type).unwrap_or(4);
        let mut indices: Vec<usize> = Vec::with_capacity(sparse.count);
        for k in 0..sparse.count {
            let b = self.element(&sparse.indices, k, size);
            // An unsigned integer of at most 32 bits.
            let index = component(b, sparse.index_type, false) as usize;
            if index >= count {
                return Err(self.malformed(
                    at(),
                    format!("index {index} is out of range for {count} elements"),
                ));
            }
            if let Some(&last) = indices.last().filter(|&&last| index <= last) {
                return Err(self.malformed(
                    at(),
                    format!("index {index} after {last}: the indices must strictly increase"),
                ));
            }
            indices.push(index);
        }
        Ok(indices)
    }

    fn read_vec3(&mut self, i: usize) -> Result<Vec<[f32; 3]>, FormatError> {
        let acc = self.checked_accessor(i)?;
        if acc.components != 3 {
            return Err(FormatError::malformed(
                self.f,
                item("accessor", i),
                "expected type VEC3",
            ));
        }
        let size = component_size(acc.component_type).unwrap_or(4);
        self.elements(i, &acc, [0.0; 3], |b| {
            core::array::from_fn(|c| {
                component(&b[c * size..], acc.component_type, acc.normalized) as f32
            })
        })
    }

    fn read_indices(&mut self, i: usize) -> Result<Vec<u32>, FormatError> {
        let acc = self.checked_accessor(i)?;
        if acc.components != 1 || !matches!(acc.component_type, 5121 | 5123 | 5125) {
            return Err(FormatError::malformed(
                self.f,
                item("accessor", i),
                "indices must be SCALAR of unsigned byte, short or int",
            ));
        }
        self.elements(i, &acc, 0, |b| {
            component(b, acc.component_type, false) as u32
        })
    }

    /// Buffer `i`, loaded on first use.
    fn buffer(&mut self, i: usize) -> Result<&[u8], FormatError> {
        if self.buffers.get(i).is_none() {
            return Err(self.malformed(item("buffer", i), "does not exist"));
        }
        if self.buffers[i].is_none() {
            let data = self.load_buffer(i)?;
            self.buffers[i] = Some(data);
        }
        Ok(self.buffers[i].as_deref().unwrap_or(&[]))
    }

    fn load_buffer(&self, i: usize) -> Result<Cow<'a, [u8]>, FormatError> {
        let buffer = self.object("buffers", "buffer", i)?;
        let Some(uri) = buffer.get("uri") else {
            return match (i, self.bin) {
                (0, Some(bin)) => Ok(Cow::Borrowed(bin)),
                _ => Err(self.malformed(
                    item("buffer", i),
                    "has no uri and there is no GLB BIN chunk for it",
                )),
            };
        };
        let uri = uri
            .as_str()
            .ok_or_else(|| self.malformed(item("buffer", i), "uri is not a string"))?;
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((_, payload)) = rest.split_once(";base64,") else {
                return Err(FormatError::unsupported(
                    self.f,
                    format!("data URIs that are not base64 (buffer {i})"),
                ));
            };
            return decode_base64(payload).map(Cow::Owned).ok_or_else(|| {
                self.malformed(item("buffer", i), "invalid base64 in the data URI")
            });
        }
        let Some(dir) = self.dir else {
            return Err(FormatError::unsupported(
                self.f,
                format!("external buffer URI {uri:?} when reading from bytes (read the file from its path, or embed the buffer)"),
            ));
        };
        if uri.split('/').next().is_some_and(|s| s.contains(':')) {
            return Err(FormatError::unsupported(
                self.f,
                format!("buffer URI {uri:?} (only relative paths and data: URIs)"),
            ));
        }
        // Decode first, then check: `%2e%2e/` is `../`.
        let name = percent_decode(uri);
        read_contained(dir, &name, MAX_BUFFER_BYTES)
            .map(Cow::Owned)
            .map_err(|e| match e {
                ContainedError::Io { path, message } => FormatError::Io { path, message },
                ContainedError::NotFound { path } => FormatError::Io {
                    path,
                    message: "no such file".into(),
                },
                other => FormatError::unsupported(self.f, format!("buffer {i}: {other}")),
            })
    }
}

/// The faces of a primitive; strips and fans drop triangles with a repeated index.
fn triangulate(mode: u64, c: &[u32]) -> Result<Vec<[u32; 3]>, String> {
    let n = c.len();
    Ok(match mode {
        MODE_TRIANGLES => {
            if n % 3 != 0 {
                return Err(format!("{n} triangle indices are not a multiple of 3"));
            }
            c.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
        }
        MODE_TRIANGLE_STRIP => (0..n.saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [c[i], c[i + 1], c[i + 2]]
                } else {
                    [c[i], c[i + 2], c[i + 1]]
                }
            })
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect(),
        MODE_TRIANGLE_FAN => (0..n.saturating_sub(2))
            .map(|i| [c[i + 1], c[i + 2], c[0]])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect(),
        _ => Vec::new(),
    })
}

/// The inverse transpose of `m` up to a positive factor: `det * m^-T` with
/// the sign of `det` divided out, so normals keep their side even for
/// mirroring or singular matrices.
fn cofactor(m: DMat3) -> DMat3 {
    let (a, b, c) = (m.x_axis, m.y_axis, m.z_axis);
    let cof = DMat3::from_cols(b.cross(c), c.cross(a), a.cross(b));
    if m.determinant() < 0.0 {
        -cof
    } else {
        cof
    }
}

fn component_size(component_type: u64) -> Option<usize> {
    match component_type {
        5120 | 5121 => Some(1),
        5122 | 5123 => Some(2),
        5125 | 5126 => Some(4),
        _ => None,
    }
}

/// One component, dequantized per the glTF spec when `normalized`.
fn component(b: &[u8], component_type: u64, normalized: bool) -> f64 {
    let word = |n: usize| -> [u8; 4] {
        let mut a = [0u8; 4];
        a[..n].copy_from_slice(&b[..n]);
        a
    };
    match (component_type, normalized) {
        (5120, false) => f64::from(b[0] as i8),
        (5120, true) => (f64::from(b[0] as i8) / 127.0).max(-1.0),
        (5121, false) => f64::from(b[0]),
        (5121, true) => f64::from(b[0]) / 255.0,
        (5122, false) => f64::from(i16::from_le_bytes([b[0], b[1]])),
        (5122, true) => (f64::from(i16::from_le_bytes([b[0], b[1]])) / 32767.0).max(-1.0),
        (5123, false) => f64::from(u16::from_le_bytes([b[0], b[1]])),
        (5123, true) => f64::from(u16::from_le_bytes([b[0], b[1]])) / 65535.0,
        (5125, false) => f64::from(u32::from_le_bytes(word(4))),
        (5125, true) => f64::from(u32::from_le_bytes(word(4))) / f64::from(u32::MAX),
        _ => f64::from(f32::from_le_bytes(word(4))),
    }
}

fn strings(v: Option<&Value>) -> impl Iterator<Item = &str> {
    v.and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(Value::as_str)
}

/// Standard base64 with optional `=` padding; `None` on any other byte.
fn decode_base64(text: &str) -> Option<Vec<u8>> {
    let text = text.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(text.len() / 4 * 3 + 3);
    let mut acc = 0u32;
    let mut bits = 0;
    for &c in text {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// Decodes `%XX` escapes in a relative URI (invalid escapes are kept as they are).
fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes_with_and_without_padding() {
        assert_eq!(decode_base64("TWFu").as_deref(), Some(&b"Man"[..]));
        assert_eq!(decode_base64("TWE=").as_deref(), Some(&b"Ma"[..]));
        assert_eq!(decode_base64("TQ==").as_deref(), Some(&b"M"[..]));
        assert_eq!(decode_base64("TQ").as_deref(), Some(&b"M"[..]));
        assert_eq!(
            decode_base64("+/+/").as_deref(),
            Some(&[0xfb, 0xff, 0xbf][..])
        );
        assert_eq!(decode_base64("TW-u"), None);
    }

    #[test]
    fn percent_decoding_keeps_invalid_escapes() {
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz%4"), "%zz%4");
    }

    #[test]
    fn strips_alternate_winding_and_fans_share_the_first_vertex() {
        // Spec: strip p_i = (v_i, v_{i+1+i%2}, v_{i+2-i%2}); fan p_i = (v_{i+1}, v_{i+2}, v_0).
        let c = [10, 11, 12, 13, 14];
        assert_eq!(
            triangulate(MODE_TRIANGLE_STRIP, &c),
            Ok(vec![[10, 11, 12], [11, 13, 12], [12, 13, 14]])
        );
        assert_eq!(
            triangulate(MODE_TRIANGLE_FAN, &c),
            Ok(vec![[11, 12, 10], [12, 13, 10], [13, 14, 10]])
        );
        // A repeated index (a strip restart) gives no face.
        assert_eq!(triangulate(MODE_TRIANGLE_STRIP, &[1, 2, 2, 3]), Ok(vec![]));
        assert!(triangulate(MODE_TRIANGLES, &[1, 2]).is_err());
    }

    #[test]
    fn cofactor_is_a_positive_multiple_of_the_inverse_transpose() {
        let m = DMat3::from_cols_array(&[2.0, 0.5, 0.0, -1.0, 3.0, 0.0, 0.25, 0.0, -4.0]);
        let expected = m.inverse().transpose();
        let c = cofactor(m);
        let ratio = c.x_axis.x / expected.x_axis.x;
        assert!(ratio > 0.0);
        for (a, b) in c.to_cols_array().iter().zip(expected.to_cols_array()) {
            assert!((a - ratio * b).abs() < 1e-12);
        }
    }

    #[test]
    fn normalized_components_follow_the_spec() {
        assert_eq!(component(&[127], 5120, true), 1.0);
        assert_eq!(component(&[0x80], 5120, true), -1.0);
        assert_eq!(component(&[0x81], 5120, true), -1.0);
        assert_eq!(component(&[255], 5121, true), 1.0);
        assert_eq!(component(&[0xff, 0x7f], 5122, true), 1.0);
        assert_eq!(component(&[0xff, 0xff], 5123, true), 1.0);
        assert_eq!(component(&[0xff, 0xff], 5123, false), 65535.0);
        assert_eq!(component(&1.5f32.to_le_bytes(), 5126, false), 1.5);
    }
}
