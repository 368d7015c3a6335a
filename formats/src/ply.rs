//! PLY: ascii, binary little-endian and binary big-endian.
//!
//! Untrusted input: before a binary element is read, its row count is checked
//! against the bytes left (each row needs at least its fixed-size properties
//! and list counts), and before a list is read its length is checked the same
//! way, so no allocation exceeds the input's size.

use crate::{check_count, fan, Format, FormatError, Location, MeshData};

const F: Format = Format::Ply;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

impl Element {
    /// The fewest bytes a binary row can take (lists may be empty).
    fn min_row_size(&self) -> usize {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => s.size(),
                Kind::List { count, .. } => count.size(),
            })
            .sum()
    }
}

/// What the reader keeps of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Skip,
    Coord(usize),
    Normal(usize),
    Indices,
}

pub(crate) fn read(bytes: &[u8]) -> Result<MeshData, FormatError> {
    let (encoding, elements, body_start, header_lines) = parse_header(bytes)?;
    let mut out = Builder::default();
    let mut seen_vertex = false;
    let mut seen_face = false;
    // Every element is one row per line in ascii.
    let mut ascii = AsciiBody::new(&bytes[body_start..], header_lines);
    let mut binary = Binary {
        bytes,
        pos: body_start,
        big: encoding == Encoding::Big,
    };
    for element in &elements {
        let roles = roles(element, &mut seen_vertex, &mut seen_face)?;
        let mut has = [false; 6];
        for r in &roles {
            match r {
                Role::Coord(a) => has[*a] = true,
                Role::Normal(a) => has[3 + *a] = true,
                _ => {}
            }
        }
        let is_vertex = element.name == "vertex";
        if is_vertex && !has[..3].iter().all(|&h| h) {
            return Err(FormatError::malformed(
                F,
                None,
                "element vertex lacks one of the properties x, y, z",
            ));
        }
        let keep_normals = is_vertex && has[3..].iter().all(|&h| h);
        if is_vertex {
            // A vertex row takes at least 3 bytes, so this stays below 4x the input.
            let capacity = element.count.min(bytes.len() / 3);
            out.positions.reserve(capacity);
            if keep_normals {
                out.normals = Some(Vec::with_capacity(capacity));
            }
        }
        let row = Row {
            roles: &roles,
            is_vertex,
            keep_normals,
        };
        match encoding {
            Encoding::Ascii => ascii.read_element(element, &row, &mut out)?,
            Encoding::Little | Encoding::Big => binary.read_element(element, &row, &mut out)?,
        }
    }
    match encoding {
        Encoding::Ascii => ascii.finish()?,
        Encoding::Little | Encoding::Big => {
            if binary.pos < bytes.len() {
                return Err(FormatError::malformed(
                    F,
                    Some(Location::Byte(binary.pos)),
                    format!(
                        "{} trailing bytes after the last element",
                        bytes.len() - binary.pos
                    ),
                ));
            }
        }
    }
    Ok(MeshData {
        positions: out.positions,
        normals: out.normals,
        faces: out.faces,
    })
}

/// Decides, per property, what to keep; the first `vertex` and `face`
/// elements are used, later ones are an error.
fn roles(
    element: &Element,
    seen_vertex: &mut bool,
    seen_face: &mut bool,
) -> Result<Vec<Role>, FormatError> {
    let kind = match element.name.as_str() {
        "vertex" => 'v',
        "face" => 'f',
        _ => return Ok(element.properties.iter().map(|_| Role::Skip).collect()),
    };
    let seen = if kind == 'v' { seen_vertex } else { seen_face };
    if *seen {
        return Err(FormatError::malformed(
            F,
            None,
            format!("a second element {}", element.name),
        ));
    }
    *seen = true;
    let mut indices = false;
    element
        .properties
        .iter()
        .map(|p| {
            let role = match (kind, p.name.as_str(), &p.kind) {
                ('v', "x", Kind::Scalar(_)) => Role::Coord(0),
                ('v', "y", Kind::Scalar(_)) => Role::Coord(1),
                ('v', "z", Kind::Scalar(_)) => Role::Coord(2),
                ('v', "nx", Kind::Scalar(_)) => Role::Normal(0),
                ('v', "ny", Kind::Scalar(_)) => Role::Normal(1),
                ('v', "nz", Kind::Scalar(_)) => Role::Normal(2),
                ('f', "vertex_indices" | "vertex_index", Kind::List { item, .. }) if !indices => {
                    if item.is_float() {
                        return Err(FormatError::malformed(
                            F,
                            None,
                            format!("face property {} has a float type", p.name),
                        ));
                    }
                    indices = true;
                    Role::Indices
                }
                _ => Role::Skip,
            };
            Ok(role)
        })
        .collect()
}

type Header = (Encoding, Vec<Element>, usize, usize);

fn parse_header(bytes: &[u8]) -> Result<Header, FormatError> {
    if !(bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) {
        return Err(FormatError::malformed(
            F,
            Some(Location::Line(1)),
            "missing the magic line \"ply\"",
        ));
    }
    let mut pos = 0;
    let mut line_no = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(len) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(FormatError::truncated(
                F,
                Some(Location::Line(line_no + 1)),
                "the header has no end_header line",
            ));
        };
        let raw = &bytes[pos..pos + len];
        pos += len + 1;
        line_no += 1;
        let at = Some(Location::Line(line_no));
        let line = core::str::from_utf8(raw)
            .map_err(|_| FormatError::malformed(F, at.clone(), "the header is not text"))?
            .trim();
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        match words.as_slice() {
            ["ply"] if line_no == 1 => {}
            ["end_header"] => break,
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", name, version] => {
                if encoding.is_some() {
                    return Err(FormatError::malformed(F, at, "a second format line"));
                }
                if *version != "1.0" {
                    return Err(FormatError::unsupported(
                        F,
                        format!("format version {version}"),
                    ));
                }
                encoding = Some(match *name {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    _ => {
                        return Err(FormatError::malformed(
                            F,
                            at,
                            format!("unknown format {name}"),
                        ))
                    }
                });
            }
            ["element", name, count] => {
                let count: u64 = count.parse().map_err(|_| {
                    FormatError::malformed(F, at.clone(), format!("bad element count {count:?}"))
                })?;
                let count = check_count(F, "elements", count)?;
                elements.push(Element {
                    name: (*name).to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item)) else {
                    return Err(FormatError::malformed(
                        F,
                        at,
                        format!("unknown type in {line:?}"),
                    ));
                };
                if count.is_float() {
                    return Err(FormatError::malformed(
                        F,
                        at,
                        "a list count must have an integer type",
                    ));
                }
                push_property(&mut elements, at, name, Kind::List { count, item })?;
            }
            ["property", ty, name] => {
                let Some(ty) = Scalar::parse(ty) else {
                    return Err(FormatError::malformed(
                        F,
                        at,
                        format!("unknown type {ty:?}"),
                    ));
                };
                push_property(&mut elements, at, name, Kind::Scalar(ty))?;
            }
            _ => {
                return Err(FormatError::malformed(
                    F,
                    at,
                    format!("unexpected header line {line:?}"),
                ))
            }
        }
    }
    let encoding = encoding.ok_or_else(|| FormatError::malformed(F, None, "no format line"))?;
    Ok((encoding, elements, pos, line_no))
}

fn push_property(
    elements: &mut [Element],
    at: Option<Location>,
    name: &str,
    kind: Kind,
) -> Result<(), FormatError> {
    let element = elements
        .last_mut()
        .ok_or_else(|| FormatError::malformed(F, at, "a property before any element"))?;
    element.properties.push(Property {
        name: name.to_string(),
        kind,
    });
    Ok(())
}

#[derive(Default)]
struct Builder {
    positions: Vec<[f32; 3]>,
    normals: Option<Vec<[f32; 3]>>,
    faces: Vec<[u32; 3]>,
    corners: Vec<u32>,
}

impl Builder {
    /// Fan-triangulates the polygon in `corners`.
    fn push_polygon(&mut self, at: Option<Location>) -> Result<(), FormatError> {
        if self.corners.len() < 3 {
            return Err(FormatError::malformed(
                F,
                at,
                format!("a face with {} vertices", self.corners.len()),
            ));
        }
        let total = self.faces.len() as u64 + self.corners.len() as u64 - 2;
        check_count(F, "triangles", total)?;
        fan(&self.corners, &mut self.faces);
        Ok(())
    }
}

/// An integer index value: non-negative and within `u32`.
fn to_index(v: f64, at: Option<Location>) -> Result<u32, FormatError> {
    if !(0.0..=u32::MAX as f64).contains(&v) {
        return Err(FormatError::malformed(
            F,
            at,
            format!("vertex index {v} is out of range"),
        ));
    }
    Ok(v as u32)
}

struct Binary<'a> {
    bytes: &'a [u8],
    pos: usize,
    big: bool,
}

impl Binary<'_> {
    fn value(&mut self, s: Scalar) -> Result<f64, FormatError> {
        let n = s.size();
        let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
            return Err(FormatError::truncated(
                F,
                Some(Location::Byte(self.pos)),
                format!("expected {n} more bytes"),
            ));
        };
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.big {
            a[..n].reverse();
        }
        Ok(match s {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn read_element(
        &mut self,
        element: &Element,
        row: &Row<'_>,
        out: &mut Builder,
    ) -> Result<(), FormatError> {
        let min = element.min_row_size();
        if (element.count as u64) * (min as u64) > self.remaining() as u64 {
            return Err(FormatError::truncated(
                F,
                Some(Location::Byte(self.pos)),
                format!(
                    "element {} claims {} rows of at least {min} bytes, but {} bytes remain",
                    element.name,
                    element.count,
                    self.remaining()
                ),
            ));
        }
        if element.properties.is_empty() {
            return Ok(());
        }
        for _ in 0..element.count {
            let mut p = [0f32; 3];
            let mut n = [0f32; 3];
            for (prop, role) in element.properties.iter().zip(row.roles) {
                let start = self.pos;
                match prop.kind {
                    Kind::Scalar(s) => {
                        let v = self.value(s)? as f32;
                        match role {
                            Role::Coord(a) => p[*a] = v,
                            Role::Normal(a) => n[*a] = v,
                            _ => {}
                        }
                    }
                    Kind::List { count, item } => {
                        let len = self.value(count)?;
                        if len < 0.0 {
                            return Err(FormatError::malformed(
                                F,
                                Some(Location::Byte(start)),
                                format!("negative list length {len}"),
                            ));
                        }
                        let len = len as usize;
                        let need = len as u64 * item.size() as u64;
                        if need > self.remaining() as u64 {
                            return Err(FormatError::truncated(
                                F,
                                Some(Location::Byte(self.pos)),
                                format!(
                                    "a list of {len} items needs {need} bytes, {} remain",
                                    self.remaining()
                                ),
                            ));
                        }
                        if *role == Role::Indices {
                            out.corners.clear();
                            for _ in 0..len {
                                let at = Some(Location::Byte(self.pos));
                                let v = self.value(item)?;
                                out.corners.push(to_index(v, at)?);
                            }
                            out.push_polygon(Some(Location::Byte(start)))?;
                        } else {
                            self.pos += need as usize;
                        }
                    }
                }
            }
            row.push_vertex(p, n, out);
        }
        Ok(())
    }
}

/// How the rows of one element are read.
struct Row<'r> {
    roles: &'r [Role],
    is_vertex: bool,
    keep_normals: bool,
}

impl Row<'_> {
    fn push_vertex(&self, p: [f32; 3], n: [f32; 3], out: &mut Builder) {
        if self.is_vertex {
            out.positions.push(p);
            if self.keep_normals {
                if let Some(normals) = &mut out.normals {
                    normals.push(n);
                }
            }
        }
    }
}

type Lines<'a> = core::iter::Enumerate<core::slice::Split<'a, u8, fn(&u8) -> bool>>;

struct AsciiBody<'a> {
    lines: Lines<'a>,
    first_line: usize,
}

fn is_newline(b: &u8) -> bool {
    *b == b'\n'
}

impl<'a> AsciiBody<'a> {
    fn new(body: &'a [u8], header_lines: usize) -> Self {
        let split: fn(&u8) -> bool = is_newline;
        AsciiBody {
            lines: body.split(split).enumerate(),
            first_line: header_lines + 1,
        }
    }

    /// The next non-blank line, as its words, with its line number.
    fn next_row(&mut self) -> Option<(usize, Vec<&'a [u8]>)> {
        for (i, line) in self.lines.by_ref() {
            let words: Vec<&[u8]> = line
                .split(|b| b.is_ascii_whitespace())
                .filter(|w| !w.is_empty())
                .collect();
            if !words.is_empty() {
                return Some((self.first_line + i, words));
            }
        }
        None
    }

    fn read_element(
        &mut self,
        element: &Element,
        row: &Row<'_>,
        out: &mut Builder,
    ) -> Result<(), FormatError> {
        if element.properties.is_empty() {
            return Ok(());
        }
        for done in 0..element.count {
            let Some((line, words)) = self.next_row() else {
                return Err(FormatError::truncated(
                    F,
                    None,
                    format!(
                        "element {} claims {} rows, the file ends after {done}",
                        element.name, element.count
                    ),
                ));
            };
            let at = || Some(Location::Line(line));
            let mut words = words.into_iter();
            let mut next = |s: Scalar| -> Result<f64, FormatError> {
                let w = words
                    .next()
                    .ok_or_else(|| FormatError::malformed(F, at(), "too few values in the row"))?;
                parse_number(w, s).ok_or_else(|| {
                    FormatError::malformed(
                        F,
                        at(),
                        format!(
                            "{:?} is not a valid {s:?} value",
                            String::from_utf8_lossy(w)
                        ),
                    )
                })
            };
            let mut p = [0f32; 3];
            let mut n = [0f32; 3];
            for (prop, role) in element.properties.iter().zip(row.roles) {
                match prop.kind {
                    Kind::Scalar(s) => {
                        let v = next(s)? as f32;
                        match role {
                            Role::Coord(a) => p[*a] = v,
                            Role::Normal(a) => n[*a] = v,
                            _ => {}
                        }
                    }
                    Kind::List { count, item } => {
                        let len = next(count)?;
                        if len < 0.0 {
                            return Err(FormatError::malformed(F, at(), "negative list length"));
                        }
                        let keep = *role == Role::Indices;
                        if keep {
                            out.corners.clear();
                        }
                        // Each item is a word of the line, so `len` is bounded by the input.
                        for _ in 0..len as usize {
                            let v = next(item)?;
                            if keep {
                                out.corners.push(to_index(v, at())?);
                            }
                        }
                        if keep {
                            out.push_polygon(at())?;
                        }
                    }
                }
            }
            if words.next().is_some() {
                return Err(FormatError::malformed(
                    F,
                    at(),
                    "too many values in the row",
                ));
            }
            row.push_vertex(p, n, out);
        }
        Ok(())
    }

    fn finish(mut self) -> Result<(), FormatError> {
        match self.next_row() {
            Some((line, _)) => Err(FormatError::malformed(
                F,
                Some(Location::Line(line)),
                "data after the last element",
            )),
            None => Ok(()),
        }
    }
}

/// Parses an ascii value of type `s`; floats are read at their own precision.
fn parse_number(word: &[u8], s: Scalar) -> Option<f64> {
    let text = core::str::from_utf8(word).ok()?;
    match s {
        Scalar::F32 => text.parse::<f32>().ok().map(f64::from),
        Scalar::F64 => text.parse::<f64>().ok(),
        _ => text.parse::<i64>().ok().map(|v| v as f64),
    }
}

/// Binary little-endian PLY: `float x y z [nx ny nz]`, and faces as
/// `list uchar uint vertex_indices` when there are any.
pub(crate) fn write(mesh: &MeshData) -> Vec<u8> {
    let normals = mesh.normals.as_deref();
    let mut header =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by nexus-formats\n");
    header += &format!(
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        mesh.positions.len()
    );
    if normals.is_some() {
        header += "property float nx\nproperty float ny\nproperty float nz\n";
    }
    if !mesh.faces.is_empty() {
        header += &format!(
            "element face {}\nproperty list uchar uint vertex_indices\n",
            mesh.faces.len()
        );
    }
    header += "end_header\n";
    let per_vertex = if normals.is_some() { 24 } else { 12 };
    let mut out = Vec::with_capacity(
        header.len() + per_vertex * mesh.positions.len() + 13 * mesh.faces.len(),
    );
    out.extend_from_slice(header.as_bytes());
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(n) = normals.and_then(|n| n.get(i)) {
            for c in n {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    for f in &mesh.faces {
        out.push(3);
        for i in f {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_names_and_sizes() {
        let sizes: Vec<usize> = [
            "char", "uchar", "short", "ushort", "int", "uint", "float", "double",
        ]
        .iter()
        .map(|n| Scalar::parse(n).map_or(0, Scalar::size))
        .collect();
        assert_eq!(sizes, [1, 1, 2, 2, 4, 4, 4, 8]);
        assert_eq!(Scalar::parse("int8"), Some(Scalar::I8));
        assert_eq!(Scalar::parse("float64"), Some(Scalar::F64));
        assert_eq!(Scalar::parse("long"), None);
    }

    #[test]
    fn ascii_floats_are_read_at_their_declared_precision() {
        // A `float` property is parsed as f32 itself, with no f64 double rounding.
        assert_eq!(parse_number(b"0.1", Scalar::F32), Some(f64::from(0.1f32)));
        assert_eq!(parse_number(b"0.1", Scalar::F64), Some(0.1));
        assert_eq!(parse_number(b"-7", Scalar::I16), Some(-7.0));
        assert_eq!(parse_number(b"1.5", Scalar::I32), None);
    }

    #[test]
    fn min_row_size_counts_list_lengths_only() {
        let e = Element {
            name: "face".into(),
            count: 1,
            properties: vec![
                Property {
                    name: "a".into(),
                    kind: Kind::Scalar(Scalar::F64),
                },
                Property {
                    name: "b".into(),
                    kind: Kind::List {
                        count: Scalar::U16,
                        item: Scalar::F64,
                    },
                },
            ],
        };
        assert_eq!(e.min_row_size(), 10);
    }
}
