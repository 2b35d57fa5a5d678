//! The Python with the test peers, for the tests that run the repository's Python scripts;
//! shared with the workspace tests crate (`tests/src/lib.rs`).

use std::path::{Path, PathBuf};

/// The Python with the test peers installed: `$GENMAPPING_PYTHON`, else `<root>/.venv/bin/python`.
pub fn test_python() -> PathBuf {
    match std::env::var_os("GENMAPPING_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        // Both crates that include this file sit one level below the workspace root.
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"),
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

/// What the repository's Python script `script` (a path from the workspace root) prints on
/// stdout when the test Python runs it with `args`; panics with its output if it fails.
pub fn run_test_script(script: &str, args: &[&Path]) -> Vec<u8> {
    let python = require_test_python();
    let out = std::process::Command::new(&python)
        .arg(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join(script),
        )
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", python.display()));
    assert!(
        out.status.success(),
        "{script} failed:\n{}\n--- stdout\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    out.stdout
}
