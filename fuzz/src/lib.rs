//! Fuzz targets for every parser of GenMapping's inputs; the bodies are in `targets.rs`,
//! shared with the stable corpus replay test.

pub mod targets;

/// Makes a dependency's panic unwind to the guard that contains it instead of aborting at once
/// (libFuzzer's hook aborts on every panic, caught or not). A panic in the project's own code
/// still aborts in the hook, and one that escapes aborts where `fuzz_target!` catches it.
pub fn contain_dependency_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let abort = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let file = info.location().map(|l| l.file()).unwrap_or("");
            if !targets::in_dependency(file) {
                abort(info);
            }
        }));
    });
}
