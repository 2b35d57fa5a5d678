//! Loopback-only network namespaces for the DDS tests (docs/DESIGN.md, Conventions).
//!
//! A DDS test calls [`isolate`] first. Outside a namespace it re-runs itself — the same test
//! binary, filtered to exactly this test — under `unshare -n` with `lo` up (multicast on), and
//! passes only if that run passes; inside, it returns and the body runs, so every participant
//! the test opens, in-process or in a child, can only reach loopback.

use std::process::Command;

/// Environment variable naming the test that runs inside its namespace.
pub const NETNS_ENV: &str = "GENMAPPING_TEST_NETNS";

/// The shell that brings loopback up in the new namespace, then runs the test binary.
const SETUP: &str = "ip link set lo up && ip link set lo multicast on && \
    (ip route add 224.0.0.0/4 dev lo 2>/dev/null || true) && exec \"$@\"";

/// Whether this process is the namespaced run of `test`.
fn inside(test: &str) -> bool {
    std::env::var(NETNS_ENV).is_ok_and(|v| v == test)
}

/// The name libtest gives `function` in `module` (a `module_path!()`, crate first).
fn harness_name(module: &str, function: &str) -> String {
    match module.split_once("::") {
        Some((_crate, path)) => format!("{path}::{function}"),
        None => function.to_string(),
    }
}

/// Makes sure the calling test runs in its own loopback-only network namespace: returns true
/// when the body should run (we are inside); otherwise runs the test inside one, asserts it
/// passed, and returns false (the caller then returns).
///
/// `module` is the caller's `module_path!()` and `function` the test function's name; the
/// harness knows the test as the module path without the crate (`node_e2e::function`, every
/// test file being a module of the one harness, `tests/tests/main.rs`).
#[must_use]
pub fn isolate(module: &str, function: &str) -> bool {
    let test = &harness_name(module, function);
    if inside(test) {
        return true;
    }
    let exe = std::env::current_exe().expect("the test binary's path");
    let mut attempts = Vec::new();
    // As root `unshare -n` suffices; otherwise a user namespace maps us to root in it.
    for flags in [["-n"].as_slice(), ["-r", "-n"].as_slice()] {
        let out = Command::new("unshare")
            .args(flags)
            .args(["sh", "-c", SETUP, "netns"])
            .arg(&exe)
            .args(["--exact", test, "--nocapture", "--test-threads=1"])
            .env(NETNS_ENV, test)
            .output()
            .unwrap_or_else(|e| panic!("cannot run unshare (util-linux): {e}"));
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let passed = format!("test {test} ... ok");
        if out.status.success() && stdout.contains(&passed) {
            print!("{stdout}");
            eprint!("{stderr}");
            return false;
        }
        // `unshare` itself refused (no privilege): try the next way in. Anything else is the
        // test's own failure and is reported as it is.
        let refused = stderr.contains("unshare failed") && !stdout.contains("running 1 test");
        attempts.push(format!(
            "unshare {}: {}\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
            flags.join(" "),
            out.status
        ));
        if !refused {
            break;
        }
    }
    panic!(
        "test {test} failed inside its network namespace:\n{}",
        attempts.join("\n")
    );
}

#[cfg(test)]
mod tests {
    use super::harness_name;

    #[test]
    fn the_harness_name_drops_the_crate_and_keeps_the_file_module() {
        assert_eq!(
            harness_name("integration::node_e2e", "maps_a_bag"),
            "node_e2e::maps_a_bag"
        );
        assert_eq!(
            harness_name("integration::node_e2e::inner", "maps_a_bag"),
            "node_e2e::inner::maps_a_bag"
        );
        assert_eq!(harness_name("bag_fuzz", "reads"), "reads");
    }
}
