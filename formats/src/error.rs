//! The error type of every reader and writer.

use core::fmt;
use std::path::PathBuf;

use nexus_core::mesh::MeshError;

use crate::Format;

/// Where in a file an error was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A 1-based line of a text format.
    Line(usize),
    /// A 0-based byte offset of a binary format.
    Byte(usize),
    /// A glTF object, such as `accessor 3` or `node 7`.
    Item(String),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Byte(n) => write!(f, "byte {n}"),
            Location::Item(s) => f.write_str(s),
        }
    }
}

/// Errors of reading and writing mesh files.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum FormatError {
    /// The file system refused a read or a write.
    Io {
        /// The mesh file, or the external glTF buffer, that failed.
        path: PathBuf,
        /// The `std::io::Error`'s text.
        message: String,
    },
    /// Neither the extension nor the content says which format this is.
    UnknownFormat {
        /// The path as displayed.
        name: String,
    },
    /// The content breaks the format's grammar.
    Malformed {
        /// The format being read or written.
        format: Format,
        /// Where in the file, when the reader knows.
        at: Option<Location>,
        /// What is wrong, in words.
        message: String,
    },
    /// The content ends before the data it announces.
    Truncated {
        /// The format being read.
        format: Format,
        /// Where the data ran out, when the reader knows.
        at: Option<Location>,
        /// What is cut short, in words.
        message: String,
    },
    /// Valid in the format, but not supported here (an extension, a feature, writing).
    Unsupported {
        /// The format being read or written.
        format: Format,
        /// The unsupported feature, in words.
        what: String,
    },
    /// More elements than [`crate::MAX_ELEMENTS`], or a GLB larger than its
    /// 32-bit length field can state.
    TooLarge {
        /// The format being read or written.
        format: Format,
        /// What was counted, plural (`"vertices"`, `"bytes"`).
        what: &'static str,
        /// How many the file has or would need.
        count: u64,
        /// How many are allowed.
        limit: u64,
    },
    /// Per-vertex normals whose count differs from the vertex count.
    NormalCount {
        /// How many normals there are.
        normals: usize,
        /// How many vertices there are.
        vertices: usize,
    },
    /// A normal with a NaN or infinite component.
    NonFiniteNormal {
        /// The 0-based index of the first such vertex.
        vertex: usize,
    },
    /// The decoded mesh fails [`nexus_core::Mesh::validate`].
    InvalidMesh(MeshError),
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let prefix = |f: &mut fmt::Formatter<'_>, format: &Format, at: &Option<Location>| {
            write!(f, "{format}: ")?;
            match at {
                Some(at) => write!(f, "{at}: "),
                None => Ok(()),
            }
        };
        match self {
            FormatError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            FormatError::UnknownFormat { name } => write!(
                f,
                "{name}: unknown mesh format (expected .ply, .obj, .stl, .gltf or .glb)"
            ),
            FormatError::Malformed {
                format,
                at,
                message,
            } => {
                prefix(f, format, at)?;
                f.write_str(message)
            }
            FormatError::Truncated {
                format,
                at,
                message,
            } => {
                prefix(f, format, at)?;
                write!(f, "truncated: {message}")
            }
            FormatError::Unsupported { format, what } => {
                write!(f, "{format}: unsupported: {what}")
            }
            FormatError::TooLarge {
                format,
                what,
                count,
                limit,
            } => write!(f, "{format}: {count} {what} exceed the limit of {limit}"),
            FormatError::NormalCount { normals, vertices } => {
                write!(f, "{normals} normals for {vertices} vertices")
            }
            FormatError::NonFiniteNormal { vertex } => {
                write!(
                    f,
                    "the normal of vertex {vertex} has a NaN or infinite component"
                )
            }
            FormatError::InvalidMesh(e) => write!(f, "invalid mesh: {e}"),
        }
    }
}

/// The display already says the inner mesh error, so it is no `source` too
/// (a chain printer would say it twice).
impl core::error::Error for FormatError {}

impl From<MeshError> for FormatError {
    fn from(e: MeshError) -> Self {
        FormatError::InvalidMesh(e)
    }
}

/// Shorthand constructors used by the readers.
impl FormatError {
    pub(crate) fn malformed(
        format: Format,
        at: Option<Location>,
        message: impl Into<String>,
    ) -> Self {
        FormatError::Malformed {
            format,
            at,
            message: message.into(),
        }
    }

    pub(crate) fn truncated(
        format: Format,
        at: Option<Location>,
        message: impl Into<String>,
    ) -> Self {
        FormatError::Truncated {
            format,
            at,
            message: message.into(),
        }
    }

    pub(crate) fn unsupported(format: Format, what: impl Into<String>) -> Self {
        FormatError::Unsupported {
            format,
            what: what.into(),
        }
    }
}
