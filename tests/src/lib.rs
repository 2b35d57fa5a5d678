//! Shared helpers for the workspace integration tests.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};

pub mod msgdef;
pub mod netns;
pub mod node;
// The Overpass stand-in is shared with the library's own tile tests.
#[path = "../../genmapping_node/tests/common/overpass.rs"]
pub mod overpass;
// So is the lookup of the test Python.
#[path = "../../genmapping_node/tests/common/python.rs"]
mod python;
pub use python::{require_test_python, run_test_script, test_python};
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

/// Everything in the bag at `dir` as `tests/python/read_bag.py` prints it (the independent
/// `rosbags` reader): `{"topics": [...], "messages": [...]}`; panics with its error output if
/// the script fails.
pub fn read_bag_with_rosbags(dir: &Path) -> serde_json::Value {
    let out = run_test_script("tests/python/read_bag.py", &[dir]);
    serde_json::from_slice(&out).unwrap_or_else(|e| panic!("read_bag.py output: {e}"))
}

/// Collects the differences between two JSON values into `errors`, numbers compared as f64 with
/// a relative tolerance of 1e-6 (float32 fields reach Python widened to float64, and print
/// differently from serde's f32).
pub fn json_same(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
    errors: &mut Vec<String>,
) {
    match (a, b) {
        (serde_json::Value::Number(x), serde_json::Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() > 1e-6 * x.abs().max(y.abs()).max(1e-30) {
                errors.push(format!("{path}: wrote {x}, read {y}"));
            }
        }
        (serde_json::Value::Array(x), serde_json::Value::Array(y)) => {
            if x.len() != y.len() {
                errors.push(format!(
                    "{path}: {} elements written, {} read",
                    x.len(),
                    y.len()
                ));
                return;
            }
            for (k, (x, y)) in x.iter().zip(y).enumerate() {
                json_same(x, y, &format!("{path}[{k}]"), errors);
            }
        }
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            if kx != ky {
                errors.push(format!("{path}: fields {kx:?} written, {ky:?} read"));
                return;
            }
            for (k, v) in x {
                json_same(v, &y[k], &format!("{path}.{k}"), errors);
            }
        }
        (x, y) if x != y => errors.push(format!("{path}: wrote {x}, read {y}")),
        _ => {}
    }
}
