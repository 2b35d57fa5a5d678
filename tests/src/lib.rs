//! Shared helpers for the workspace integration tests.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};

pub mod msgdef;
pub mod registry;
pub mod schema;

/// The workspace root (the folder holding the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    // This crate sits one level below the root; CARGO_MANIFEST_DIR is fixed at compile time.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// The committed test data folder, `tests/fixtures`.
pub fn fixtures_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// The Python with the test peers installed: `$GENMAPPING_PYTHON`, else `<root>/.venv/bin/python`.
pub fn test_python() -> PathBuf {
    match std::env::var_os("GENMAPPING_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => workspace_root().join(".venv/bin/python"),
    }
}

/// Panics with setup instructions unless the test Python exists; returns its path.
pub fn require_test_python() -> PathBuf {
    let python = test_python();
    // A missing peer is a failure, not a skip: a green run must mean the check really ran.
    assert!(
        python.exists(),
        "the test Python {} does not exist: run tests/setup.sh (creates .venv from \
         tests/python/requirements.txt) or set GENMAPPING_PYTHON to a Python with those packages",
        python.display()
    );
    python
}
