//! Helpers shared by the converter tests (`nuscenes.rs`, `argoverse2.rs`, `openlane.rs`).

use std::path::Path;

/// Asserts that a failed conversion left nothing at any of `outputs`, nor at their
/// `.partial` siblings (where the converters write until they finish).
pub fn assert_nothing_left(outputs: &[&Path], context: &str) {
    for p in outputs {
        let partial = genmapping::real::writer::partial_of(p);
        for q in [*p, partial.as_path()] {
            assert!(!q.exists(), "{} left behind ({context})", q.display());
        }
    }
}
