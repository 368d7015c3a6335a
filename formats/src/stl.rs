//! STL, ascii and binary, welded into an indexed mesh.
//!
//! A file that does not start with `solid` is binary, and its length must be
//! exactly `84 + 50 * count` for the count in its header. A file that starts
//! with `solid` is ascii, unless its length is exactly that of a binary STL
//! and it has control bytes other than tab, CR and LF: binary files whose
//! 80-byte header starts with `solid` are read correctly (their zero
//! attribute bytes and float data contain control bytes), and an ascii file
//! with a stray control byte is still parsed as ascii, failing at the line of
//! that byte rather than as a binary of billions of triangles. (An ascii
//! file cannot match a binary length by chance below 27 GB: its bytes 80..84
//! are text, a count of at least 0x20202020.) Names in UTF-8 or Latin-1 are
//! fine.
//!
//! Untrusted input: the binary triangle count is checked against the length
//! before anything is allocated; ascii triangles come from their own words.
//! Every corner must be finite (an ascii `1e39` overflows `f32`): the error
//! names the facet and vertex, with its line or byte, as the weld renumbers
//! the vertices afterwards.

use nexus_core::Mesh;

use crate::{check_count, Format, FormatError, Location, MeshData};

const F: Format = Format::Stl;
const HEADER: usize = 80;
const TRIANGLE: usize = 50;

/// `true` when the length is exactly what the binary header's count implies.
pub(crate) fn binary_size_matches(bytes: &[u8]) -> bool {
    binary_count(bytes).is_some_and(|n| bytes.len() as u64 == 84 + TRIANGLE as u64 * u64::from(n))
}

fn binary_count(bytes: &[u8]) -> Option<u32> {
    let b = bytes.get(HEADER..HEADER + 4)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn is_text(bytes: &[u8]) -> bool {
    bytes
        .iter()
        .all(|&b| b == b'\n' || b == b'\r' || b == b'\t' || (b >= 0x20 && b != 0x7f))
}

pub(crate) fn read(bytes: &[u8]) -> Result<MeshData, FormatError> {
    let solid = bytes.trim_ascii_start().starts_with(b"solid");
    let soup = if !solid || (binary_size_matches(bytes) && !is_text(bytes)) {
        read_binary(bytes)?
    } else if is_text(bytes) {
        read_ascii(bytes)?
    } else {
        read_ascii(bytes).map_err(|e| with_note(e, &not_binary(bytes)))?
    };
    Ok(crate::weld::weld_soup(soup))
}

/// Why a file with control bytes was read as ascii.
fn not_binary(bytes: &[u8]) -> String {
    let control = bytes.iter().position(|&b| !is_text(&[b])).unwrap_or(0);
    let len = bytes.len();
    let size = match binary_count(bytes) {
        Some(n) => format!("its {len} bytes are not the 84 + 50 * {n} of a binary STL"),
        None => format!("its {len} bytes are too few for a binary STL"),
    };
    format!("read as ascii: it starts with \"solid\" and {size}; byte {control} is a control byte")
}

fn with_note(e: FormatError, note: &str) -> FormatError {
    match e {
        FormatError::Malformed {
            format,
            at,
            message,
        } => FormatError::Malformed {
            format,
            at,
            message: format!("{message} ({note})"),
        },
        FormatError::Truncated {
            format,
            at,
            message,
        } => FormatError::Truncated {
            format,
            at,
            message: format!("{message} ({note})"),
        },
        other => other,
    }
}

/// `Err` naming the corner when a coordinate is NaN or infinite.
fn check_corner(
    corner: [f32; 3],
    facet: usize,
    vertex: usize,
    at: Option<Location>,
) -> Result<(), FormatError> {
    if corner.iter().all(|c| c.is_finite()) {
        return Ok(());
    }
    Err(FormatError::malformed(
        F,
        at,
        format!(
            "facet {facet}, vertex {vertex}: ({}, {}, {}) is not finite (NaN, infinite, or beyond the f32 range of about 3.4e38)",
            corner[0], corner[1], corner[2]
        ),
    ))
}

/// An unwelded triangle soup: 3 vertices per face.
fn soup(triangles: Vec<[[f32; 3]; 3]>) -> Mesh {
    let faces = (0..triangles.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    Mesh {
        positions: triangles.into_iter().flatten().collect(),
        faces,
    }
}

fn read_binary(bytes: &[u8]) -> Result<Mesh, FormatError> {
    let Some(count) = binary_count(bytes) else {
        return Err(FormatError::truncated(
            F,
            Some(Location::Byte(bytes.len())),
            format!(
                "a binary STL needs at least 84 bytes, the input has {}",
                bytes.len()
            ),
        ));
    };
    let expected = 84 + TRIANGLE as u64 * u64::from(count);
    if bytes.len() as u64 != expected {
        let message = format!(
            "the file holds {} bytes, but the header says {count} triangles (84 + 50 * {count} = {expected} bytes)",
            bytes.len()
        );
        return Err(if (bytes.len() as u64) < expected {
            FormatError::truncated(F, Some(Location::Byte(HEADER)), message)
        } else {
            FormatError::malformed(F, Some(Location::Byte(HEADER)), message)
        });
    }
    check_count(F, "triangles", u64::from(count))?;
    let mut triangles = Vec::with_capacity(count as usize);
    for (i, t) in bytes[84..].chunks_exact(TRIANGLE).enumerate() {
        // Skip the 12-byte facet normal; 2 attribute bytes follow the corners.
        let f = |o: usize| f32::from_le_bytes([t[o], t[o + 1], t[o + 2], t[o + 3]]);
        let corners: [[f32; 3]; 3] =
            core::array::from_fn(|c| core::array::from_fn(|a| f(12 + 12 * c + 4 * a)));
        for (c, &corner) in corners.iter().enumerate() {
            let at = Location::Byte(84 + TRIANGLE * i + 12 + 12 * c);
            check_corner(corner, i, c, Some(at))?;
        }
        triangles.push(corners);
    }
    Ok(soup(triangles))
}

/// Words of the text with their line numbers.
struct Words<'a> {
    words: Vec<(usize, &'a str)>,
    next: usize,
}

impl<'a> Words<'a> {
    fn new(text: &'a str) -> Self {
        let words = text
            .lines()
            .enumerate()
            .flat_map(|(i, line)| line.split_ascii_whitespace().map(move |w| (i + 1, w)))
            .collect();
        Words { words, next: 0 }
    }

    fn line(&self) -> Option<Location> {
        self.words
            .get(self.next.min(self.words.len().saturating_sub(1)))
            .map(|w| Location::Line(w.0))
    }

    fn take(&mut self) -> Option<&'a str> {
        let w = self.words.get(self.next)?.1;
        self.next += 1;
        Some(w)
    }

    fn expect(&mut self, keyword: &str) -> Result<(), FormatError> {
        let at = self.line();
        match self.take() {
            Some(w) if w == keyword => Ok(()),
            Some(w) => Err(FormatError::malformed(
                F,
                at,
                format!("expected {keyword:?}, found {w:?}"),
            )),
            None => Err(FormatError::truncated(
                F,
                at,
                format!("expected {keyword:?}, found the end"),
            )),
        }
    }

    fn number(&mut self) -> Result<f32, FormatError> {
        let at = self.line();
        let w = self.take().ok_or_else(|| {
            FormatError::truncated(F, at.clone(), "expected a number, found the end")
        })?;
        w.parse::<f32>()
            .map_err(|_| FormatError::malformed(F, at, format!("{w:?} is not a number")))
    }

    /// Skips the rest of the current word's line (a solid name).
    fn skip_line(&mut self, line: usize) {
        while self.words.get(self.next).is_some_and(|w| w.0 == line) {
            self.next += 1;
        }
    }
}

fn read_ascii(bytes: &[u8]) -> Result<Mesh, FormatError> {
    // Names may be in any 8-bit encoding; keywords and numbers are ASCII.
    let text = String::from_utf8_lossy(bytes);
    let mut words = Words::new(&text);
    let mut triangles = Vec::new();
    while let Some(Location::Line(line)) = words.line() {
        if words.next >= words.words.len() {
            break;
        }
        words.expect("solid")?;
        words.skip_line(line);
        loop {
            let at = words.line();
            match words.take() {
                Some("facet") => {}
                Some("endsolid") => {
                    if let Some(Location::Line(end)) = at {
                        words.skip_line(end);
                    }
                    break;
                }
                Some(w) => {
                    return Err(FormatError::malformed(
                        F,
                        at,
                        format!("expected \"facet\" or \"endsolid\", found {w:?}"),
                    ))
                }
                None => return Err(FormatError::truncated(F, at, "no endsolid")),
            }
            words.expect("normal")?;
            for _ in 0..3 {
                words.number()?;
            }
            words.expect("outer")?;
            words.expect("loop")?;
            let mut t = [[0f32; 3]; 3];
            for (v, corner) in t.iter_mut().enumerate() {
                words.expect("vertex")?;
                let at = words.line();
                for c in corner.iter_mut() {
                    *c = words.number()?;
                }
                check_corner(*corner, triangles.len(), v, at)?;
            }
            words.expect("endloop")?;
            words.expect("endfacet")?;
            check_count(F, "triangles", triangles.len() as u64 + 1)?;
            triangles.push(t);
        }
    }
    Ok(soup(triangles))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_size_check_uses_the_header_count() {
        let mut b = vec![0u8; 84];
        assert!(binary_size_matches(&b));
        b[80] = 2;
        assert!(!binary_size_matches(&b));
        b.resize(84 + 100, 0);
        assert!(binary_size_matches(&b));
        assert!(!binary_size_matches(&b[..83]));
    }

    #[test]
    fn text_detection_rejects_control_bytes() {
        assert!(is_text(b"solid a\r\n\tfacet"));
        assert!(!is_text(b"solid a\0"));
        assert!(!is_text(&[b's', 0x7f]));
        assert!(is_text("solid Würfel".as_bytes()));
        assert!(is_text(&[b's', 0xfc]));
    }
}
