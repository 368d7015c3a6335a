//! Helpers shared by the CLI tests: run the real binary, read its JSON,
//! and check its one-line failures.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures")
        .join(name)
}

pub fn nexus(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nexus"))
        .args(args)
        .output()
        .expect("the binary runs")
}

pub fn ok_json(args: &[&str]) -> Value {
    let out = nexus(args);
    assert!(
        out.status.success(),
        "nexus {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Fails with exit code 1 and one `error:` line mentioning `needle`.
pub fn fails_with(args: &[&str], needle: &str) {
    let out = nexus(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "nexus {args:?}: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(needle), "{stderr:?} lacks {needle:?}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}
