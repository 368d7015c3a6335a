//! Reading a file that another file names (a glTF buffer, a manifest row, a
//! bundle entry) from inside its own folder only.
//!
//! The name is hostile: it may climb out (`../`), be absolute, or name a link
//! to `/etc/passwd`, `/dev/zero` or a FIFO. [`read_contained`] accepts only a
//! relative name of plain components, resolves it (links included), and
//! reads it only when the result is a regular file inside the folder, and at
//! most `limit` bytes of it whatever its metadata says.

use core::fmt;
use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// Why a named file was not read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ContainedError {
    /// Empty, absolute, with a `..` component, a drive, a backslash or a NUL.
    NotRelative {
        /// The name as given.
        name: String,
    },
    /// The name resolves (through links) to a place outside the folder.
    Outside {
        /// The name as given.
        name: String,
    },
    /// It exists but is not a regular file (a folder, a device, a FIFO).
    NotAFile {
        /// `dir/name`, unresolved, so the message shows what the file named.
        path: PathBuf,
    },
    /// There is no such file.
    NotFound {
        /// `dir/name`, unresolved.
        path: PathBuf,
    },
    /// Longer than the limit.
    TooLarge {
        /// `dir/name`, unresolved.
        path: PathBuf,
        /// The limit in bytes that the caller set.
        limit: u64,
    },
    /// The file system refused.
    Io {
        /// `dir/name`, unresolved.
        path: PathBuf,
        /// The `std::io::Error`'s text.
        message: String,
    },
}

impl fmt::Display for ContainedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ContainedError::NotRelative { name } => write!(
                f,
                "{name:?} is not a relative path inside the folder (no `..`, no absolute path)"
            ),
            ContainedError::Outside { name } => {
                write!(f, "{name:?} resolves to a file outside its folder")
            }
            ContainedError::NotAFile { path } => {
                write!(f, "{}: not a regular file", path.display())
            }
            ContainedError::NotFound { path } => write!(f, "{}: no such file", path.display()),
            ContainedError::TooLarge { path, limit } => {
                write!(
                    f,
                    "{}: larger than the limit of {limit} bytes",
                    path.display()
                )
            }
            ContainedError::Io { path, message } => write!(f, "{}: {message}", path.display()),
        }
    }
}

impl core::error::Error for ContainedError {}

/// `dir/name` when `name` is a relative path of plain components that
/// resolves to a regular file inside `dir` (after following links).
pub fn contained_path(dir: &Path, name: &str) -> Result<PathBuf, ContainedError> {
    let not_relative = || ContainedError::NotRelative {
        name: name.to_string(),
    };
    if name.is_empty() || name.contains(['\\', '\0']) {
        return Err(not_relative());
    }
    let mut parts = 0;
    for c in Path::new(name).components() {
        match c {
            Component::Normal(_) => parts += 1,
            Component::CurDir => {}
            _ => return Err(not_relative()),
        }
    }
    if parts == 0 {
        return Err(not_relative());
    }
    let io = |path: &Path, e: std::io::Error| match e.kind() {
        std::io::ErrorKind::NotFound => ContainedError::NotFound {
            path: path.to_path_buf(),
        },
        _ => ContainedError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    };
    // `Path::new("scene.gltf").parent()` is the empty path: the current folder
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let joined = dir.join(name);
    // A missing folder is reported as the missing file it should hold.
    let root = dir.canonicalize().map_err(|e| io(&joined, e))?;
    let real = joined.canonicalize().map_err(|e| io(&joined, e))?;
    if !real.starts_with(&root) {
        return Err(ContainedError::Outside {
            name: name.to_string(),
        });
    }
    let meta = std::fs::metadata(&real).map_err(|e| io(&joined, e))?;
    if !meta.is_file() {
        return Err(ContainedError::NotAFile { path: joined });
    }
    Ok(real)
}

/// The bytes of `dir/name`, checked as [`contained_path`] does, and at most
/// `limit` bytes (counted while reading, not from the metadata).
pub fn read_contained(dir: &Path, name: &str, limit: u64) -> Result<Vec<u8>, ContainedError> {
    let real = contained_path(dir, name)?;
    let shown = dir.join(name);
    let io = |e: std::io::Error| ContainedError::Io {
        path: shown.clone(),
        message: e.to_string(),
    };
    let file = std::fs::File::open(&real).map_err(io)?;
    // The file may have been swapped between the check and the open.
    if !file.metadata().map_err(io)?.is_file() {
        return Err(ContainedError::NotAFile { path: shown });
    }
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(ContainedError::TooLarge { path: shown, limit });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("nexus-contained-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("inner/sub")).unwrap();
        std::fs::write(dir.join("outside.bin"), b"secret").unwrap();
        std::fs::write(dir.join("inner/a.bin"), b"abc").unwrap();
        std::fs::write(dir.join("inner/sub/b.bin"), b"0123456789").unwrap();
        dir
    }

    #[test]
    fn the_empty_folder_of_a_bare_file_name_is_the_current_one() {
        // what `Path::new("scene.gltf").parent()` gives; the test runs in the
        // crate's folder, which holds Cargo.toml
        assert_eq!(Path::new("scene.gltf").parent(), Some(Path::new("")));
        assert!(read_contained(Path::new(""), "Cargo.toml", 1 << 20).is_ok());
        assert_eq!(
            read_contained(Path::new(""), "../Cargo.toml", 1 << 20),
            Err(ContainedError::NotRelative {
                name: "../Cargo.toml".into()
            })
        );
    }

    #[test]
    fn reads_plain_names_inside_the_folder() {
        let dir = folder("plain");
        let inner = dir.join("inner");
        assert_eq!(read_contained(&inner, "a.bin", 100).unwrap(), b"abc");
        assert_eq!(
            read_contained(&inner, "./sub/b.bin", 100).unwrap(),
            b"0123456789"
        );
        assert_eq!(
            read_contained(&inner, "sub/../a.bin", 100),
            Err(ContainedError::NotRelative {
                name: "sub/../a.bin".into()
            })
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn refuses_names_that_climb_out_or_are_absolute() {
        let dir = folder("climb");
        let inner = dir.join("inner");
        for name in [
            "../outside.bin",
            "/etc/passwd",
            "",
            ".",
            "sub\\..\\..\\outside.bin",
            "a\0b",
        ] {
            let err = read_contained(&inner, name, 100).unwrap_err();
            assert!(
                matches!(err, ContainedError::NotRelative { .. }),
                "{name:?}: {err}"
            );
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn refuses_links_out_of_the_folder_and_files_that_are_not_regular() {
        let dir = folder("links");
        let inner = dir.join("inner");
        std::os::unix::fs::symlink(dir.join("outside.bin"), inner.join("link.bin")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", inner.join("zero.bin")).unwrap();
        std::os::unix::fs::symlink("sub/b.bin", inner.join("ok.bin")).unwrap();
        assert!(matches!(
            read_contained(&inner, "link.bin", 100),
            Err(ContainedError::Outside { .. })
        ));
        assert!(matches!(
            read_contained(&inner, "zero.bin", 100),
            Err(ContainedError::Outside { .. })
        ));
        assert!(matches!(
            read_contained(&inner, "sub", 100),
            Err(ContainedError::NotAFile { .. })
        ));
        assert_eq!(
            read_contained(&inner, "ok.bin", 100).unwrap(),
            b"0123456789"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn counts_the_limit_while_reading() {
        let dir = folder("limit");
        let inner = dir.join("inner");
        assert_eq!(read_contained(&inner, "sub/b.bin", 10).unwrap().len(), 10);
        assert!(matches!(
            read_contained(&inner, "sub/b.bin", 9),
            Err(ContainedError::TooLarge { limit: 9, .. })
        ));
        assert!(matches!(
            read_contained(&inner, "missing.bin", 9),
            Err(ContainedError::NotFound { .. })
        ));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
