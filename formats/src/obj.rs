//! Wavefront OBJ: `v`, `vn` and `f`; everything else is ignored.
//!
//! Untrusted input: every stored element comes from its own line, so memory
//! stays proportional to the input; counts are capped at [`crate::MAX_ELEMENTS`].

use core::fmt::Write as _;

use crate::{check_count, fan, Format, FormatError, Location, MeshData};

const F: Format = Format::Obj;

/// A text file with a `v ` line.
pub(crate) fn looks_like_obj(bytes: &[u8]) -> bool {
    bytes.split(|&b| b == b'\n').any(|line| {
        line.trim_ascii_start().starts_with(b"v ") || line.trim_ascii_start().starts_with(b"v\t")
    })
}

/// Per-vertex normal bookkeeping: `Unset`, one value, or a conflict.
#[derive(Clone, Copy, PartialEq)]
enum VertexNormal {
    Unset,
    Value(u32),
    Conflict,
}

pub(crate) fn read(bytes: &[u8]) -> Result<MeshData, FormatError> {
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut normal_values: Vec<[f32; 3]> = Vec::new();
    // (vertex, normal) per face corner that names a normal.
    let mut corner_normals: Vec<(u32, u32)> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut corners: Vec<u32> = Vec::new();
    let mut any_corner_without_normal = false;
    // The largest vertex index of a face and its line: indices may point
    // forward, so this is checked at the end, naming the OBJ's own index.
    let mut furthest: Option<(u32, usize)> = None;
    let mut joined: Vec<u8> = Vec::new();
    let mut lines = bytes.split(|&b| b == b'\n').enumerate().peekable();
    while let Some((i, raw)) = lines.next() {
        let line_no = i + 1;
        let at = || Some(Location::Line(line_no));
        // Join `\` continuations.
        let mut line = strip_cr(raw);
        if line.ends_with(b"\\") {
            joined.clear();
            joined.extend_from_slice(&line[..line.len() - 1]);
            for (_, next) in lines.by_ref() {
                let next = strip_cr(next);
                joined.push(b' ');
                if let Some(rest) = next.strip_suffix(b"\\") {
                    joined.extend_from_slice(rest);
                } else {
                    joined.extend_from_slice(next);
                    break;
                }
            }
            line = &joined;
        }
        let line = match line.iter().position(|&b| b == b'#') {
            Some(hash) => &line[..hash],
            None => line,
        };
        let mut words = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword {
            b"v" => {
                check_count(F, "vertices", positions.len() as u64 + 1)?;
                positions.push(parse_vec3(&mut words, at(), "v")?);
            }
            b"vn" => {
                check_count(F, "normals", normal_values.len() as u64 + 1)?;
                normal_values.push(parse_vec3(&mut words, at(), "vn")?);
            }
            b"f" => {
                corners.clear();
                for word in words {
                    let mut parts = word.split(|&b| b == b'/');
                    let v = parts.next().unwrap_or_default();
                    let _vt = parts.next();
                    let vn = parts.next().filter(|p| !p.is_empty());
                    if parts.next().is_some() {
                        return Err(FormatError::malformed(
                            F,
                            at(),
                            format!("bad face corner {:?}", String::from_utf8_lossy(word)),
                        ));
                    }
                    let vi = resolve(v, positions.len(), at(), "vertex")?;
                    match vn {
                        Some(vn) => {
                            let ni = resolve(vn, normal_values.len(), at(), "normal")?;
                            check_count(F, "face corners", corner_normals.len() as u64 + 1)?;
                            corner_normals.push((vi, ni));
                        }
                        None => any_corner_without_normal = true,
                    }
                    if furthest.is_none_or(|(f, _)| vi > f) {
                        furthest = Some((vi, line_no));
                    }
                    corners.push(vi);
                }
                if corners.len() < 3 {
                    return Err(FormatError::malformed(
                        F,
                        at(),
                        format!("a face with {} vertices", corners.len()),
                    ));
                }
                check_count(
                    F,
                    "triangles",
                    faces.len() as u64 + corners.len() as u64 - 2,
                )?;
                fan(&corners, &mut faces);
            }
            _ => {}
        }
    }
    if let Some((index, line)) = furthest.filter(|&(f, _)| f as usize >= positions.len()) {
        return Err(FormatError::malformed(
            F,
            Some(Location::Line(line)),
            format!(
                "vertex index {} is past the {} vertices of the file",
                u64::from(index) + 1,
                positions.len()
            ),
        ));
    }
    let normals = if faces.is_empty() {
        (!normal_values.is_empty() && normal_values.len() == positions.len())
            .then_some(normal_values)
    } else if any_corner_without_normal {
        None
    } else {
        if let Some(&(_, n)) = corner_normals
            .iter()
            .find(|c| c.1 as usize >= normal_values.len())
        {
            return Err(FormatError::malformed(
                F,
                None,
                format!(
                    "a face refers to normal {}, but there are {}",
                    u64::from(n) + 1,
                    normal_values.len()
                ),
            ));
        }
        per_vertex_normals(positions.len(), &normal_values, &corner_normals)
    };
    Ok(MeshData {
        positions,
        normals,
        faces,
    })
}

/// One normal per vertex if every vertex gets exactly one normal value.
fn per_vertex_normals(
    vertex_count: usize,
    values: &[[f32; 3]],
    corners: &[(u32, u32)],
) -> Option<Vec<[f32; 3]>> {
    let mut chosen = vec![VertexNormal::Unset; vertex_count];
    for &(v, n) in corners {
        // Out-of-range vertices are reported by validation; normals were resolved in range.
        let slot = chosen.get_mut(v as usize)?;
        *slot = match *slot {
            VertexNormal::Unset => VertexNormal::Value(n),
            VertexNormal::Value(m) if m == n || values[m as usize] == values[n as usize] => {
                VertexNormal::Value(m)
            }
            _ => VertexNormal::Conflict,
        };
    }
    chosen
        .iter()
        .map(|c| match c {
            VertexNormal::Value(n) => Some(values[*n as usize]),
            _ => None,
        })
        .collect()
}

fn strip_cr(line: &[u8]) -> &[u8] {
    line.strip_suffix(b"\r").unwrap_or(line)
}

fn parse_vec3<'a>(
    words: &mut impl Iterator<Item = &'a [u8]>,
    at: Option<Location>,
    what: &str,
) -> Result<[f32; 3], FormatError> {
    let mut p = [0f32; 3];
    for (a, slot) in p.iter_mut().enumerate() {
        let word = words.next().ok_or_else(|| {
            FormatError::malformed(
                F,
                at.clone(),
                format!("{what}: expected 3 coordinates, found {a}"),
            )
        })?;
        *slot = core::str::from_utf8(word)
            .ok()
            .and_then(|s| s.parse::<f32>().ok())
            .ok_or_else(|| {
                FormatError::malformed(
                    F,
                    at.clone(),
                    format!(
                        "{what}: {:?} is not a number",
                        String::from_utf8_lossy(word)
                    ),
                )
            })?;
    }
    Ok(p)
}

/// A 1-based (or negative, relative) OBJ index to a 0-based one. Positive
/// indices past the end are checked at the end of the file (they may refer
/// forward); negative ones must resolve here.
fn resolve(
    word: &[u8],
    defined: usize,
    at: Option<Location>,
    what: &str,
) -> Result<u32, FormatError> {
    let text = String::from_utf8_lossy(word);
    let i: i64 = text
        .parse()
        .map_err(|_| FormatError::malformed(F, at.clone(), format!("bad {what} index {text:?}")))?;
    let resolved = if i > 0 {
        i - 1
    } else if i < 0 {
        defined as i64 + i
    } else {
        -1
    };
    if !(0..=i64::from(u32::MAX)).contains(&resolved) {
        return Err(FormatError::malformed(
            F,
            at,
            format!("{what} index {i} does not refer to one of the {defined} defined so far"),
        ));
    }
    Ok(resolved as u32)
}

/// `v`, `vn` and `f` lines with shortest round-trip float formatting.
pub(crate) fn write(mesh: &MeshData) -> Vec<u8> {
    let mut s = String::from("# written by nexus-formats\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    if let Some(normals) = &mesh.normals {
        for n in normals {
            let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
        }
    }
    let with_normals = mesh.normals.is_some();
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| u64::from(i) + 1);
        let _ = if with_normals {
            writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}")
        } else {
            writeln!(s, "f {a} {b} {c}")
        };
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_resolve_absolute_and_relative() {
        assert_eq!(resolve(b"1", 3, None, "vertex"), Ok(0));
        assert_eq!(resolve(b"-1", 3, None, "vertex"), Ok(2));
        assert_eq!(resolve(b"-3", 3, None, "vertex"), Ok(0));
        assert!(resolve(b"-4", 3, None, "vertex").is_err());
        assert!(resolve(b"0", 3, None, "vertex").is_err());
        // Forward references are left to validation.
        assert_eq!(resolve(b"9", 3, None, "vertex"), Ok(8));
        assert!(resolve(b"4294967297", 3, None, "vertex").is_err());
    }

    #[test]
    fn sniffing_needs_a_vertex_line() {
        assert!(looks_like_obj(b"# x\n  v 1 2 3\n"));
        assert!(looks_like_obj(b"v\t1 2 3"));
        assert!(!looks_like_obj(b"vn 1 2 3\nvt 0 0\n"));
    }
}
