//! The committed fuzz corpora (`fuzz/corpus/<target>/`), replayed on stable through the same
//! target bodies `cargo fuzz` runs: no input panics in the project's code or lets a panic
//! escape, and each finishes quickly. A dependency's panic that our code contains (the JPEG,
//! PBF and burnpack decoders' guards) is allowed and counted, as the fuzzer allows it.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

#[path = "../../fuzz/src/targets.rs"]
#[allow(dead_code)]
mod targets;

static OWN_PANICS: AtomicUsize = AtomicUsize::new(0);
static CONTAINED: AtomicUsize = AtomicUsize::new(0);

#[test]
fn every_committed_fuzz_input_is_handled_without_a_panic() {
    std::panic::set_hook(Box::new(|info| {
        let file = info.location().map(|l| l.file()).unwrap_or("");
        if targets::in_dependency(file) {
            CONTAINED.fetch_add(1, Ordering::SeqCst);
        } else {
            OWN_PANICS.fetch_add(1, Ordering::SeqCst);
            eprintln!("panic: {info}");
        }
    }));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    let mut total = 0;
    let mut failures = Vec::new();
    for (name, body) in targets::TARGETS {
        let dir = root.join(name);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{name}: empty corpus");
        for f in files {
            let data = std::fs::read(&f).unwrap();
            let own_before = OWN_PANICS.load(Ordering::SeqCst);
            let t0 = Instant::now();
            let escaped = std::panic::catch_unwind(|| body(&data)).is_err();
            let took = t0.elapsed();
            if escaped || OWN_PANICS.load(Ordering::SeqCst) != own_before {
                failures.push(format!("{}: panicked", f.display()));
            } else if took > Duration::from_secs(10) {
                failures.push(format!("{}: took {took:?}", f.display()));
            }
            total += 1;
        }
    }
    let _ = std::panic::take_hook();
    eprintln!(
        "{total} inputs over {} targets, {} contained dependency panics",
        targets::TARGETS.len(),
        CONTAINED.load(Ordering::SeqCst)
    );
    assert!(failures.is_empty(), "{failures:#?}");
    // Every target has at least its seeds.
    assert!(total >= targets::TARGETS.len());
}
