//! Wire compatibility of genmapping_msgs with rosbags' independent CDR encoder.
//!
//! The fixtures in `tests/fixtures/cdr` come from `tests/python/make_cdr_fixtures.py`; the last
//! test here reruns that script and demands the same bytes, so fixtures cannot drift from it.

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;
use std::process::Command;

use tests::registry::all_messages;
use tests::{fixtures_dir, require_test_python, workspace_root};

fn read(path: &Path) -> Vec<u8> {
    fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn every_type_matches_rosbags_bytes_both_ways() {
    let dir = fixtures_dir().join("cdr");
    let mut failures = Vec::new();
    let entries = all_messages();
    for entry in &entries {
        let stem = entry.stem();
        let json = String::from_utf8(read(&dir.join(format!("{stem}.json")))).unwrap();
        let le = read(&dir.join(format!("{stem}.cdr")));
        let be = read(&dir.join(format!("{stem}.be.cdr")));
        assert_eq!(&le[..4], [0, 1, 0, 0], "{stem}.cdr is not CDR_LE");
        assert_eq!(&be[..4], [0, 0, 0, 0], "{stem}.be.cdr is not CDR_BE");
        if let Err(e) = (entry.check_wire)(&json, &le, &be) {
            failures.push(e);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert_eq!(entries.len(), 30);
}

#[test]
fn fixtures_and_types_cover_each_other() {
    let types: BTreeSet<String> = all_messages().iter().map(|e| e.stem()).collect();
    let mut files = BTreeSet::new();
    for item in fs::read_dir(fixtures_dir().join("cdr")).unwrap() {
        let name = item.unwrap().file_name().into_string().unwrap();
        let stem = name
            .strip_suffix(".be.cdr")
            .or_else(|| name.strip_suffix(".cdr"))
            .or_else(|| name.strip_suffix(".json"))
            .unwrap_or_else(|| panic!("unexpected fixture {name}"));
        files.insert(stem.to_string());
    }
    assert_eq!(
        files, types,
        "fixtures without a Rust type, or types without fixtures"
    );
}

#[test]
fn truncated_messages_are_errors_not_panics() {
    let dir = fixtures_dir().join("cdr");
    for entry in all_messages() {
        let bytes = read(&dir.join(format!("{}.cdr", entry.stem())));
        assert!(
            (entry.decodes)(&bytes),
            "{} fixture does not decode",
            entry.type_name
        );
        // Every field consumes bytes and rosbags adds no trailing padding, so every strict
        // prefix must fail cleanly.
        for len in 0..bytes.len() {
            assert!(
                !(entry.decodes)(&bytes[..len]),
                "{} decoded from {len} of {} bytes",
                entry.type_name,
                bytes.len()
            );
        }
    }
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    // Deterministic pseudo-random bytes behind a valid header: decoding may fail or (rarely)
    // succeed, but must return.
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut bytes = vec![0, 1, 0, 0];
    for _ in 0..512 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        bytes.push(state as u8);
    }
    for entry in all_messages() {
        for len in [4, 5, 9, 64, 516] {
            let _ = (entry.decodes)(&bytes[..len]);
        }
        // All 0xff after the header: every string or sequence length reads as 2^32 - 1 and
        // every bool is invalid, so only small fixed-size types (no such fields) may decode.
        let mut huge = vec![0, 1, 0, 0];
        huge.extend_from_slice(&[0xff; 24]);
        let fixture = read(
            &fixtures_dir()
                .join("cdr")
                .join(format!("{}.cdr", entry.stem())),
        );
        if fixture.len() > huge.len() {
            assert!(
                !(entry.decodes)(&huge),
                "{} decoded 0xff bytes",
                entry.type_name
            );
        }
    }
}

#[test]
fn corrupted_messages_never_panic() {
    // Overwrite each byte of each valid message in turn with values that break lengths,
    // bools and UTF-8; decoding must return (Ok or Err) every time.
    let dir = fixtures_dir().join("cdr");
    let mut errors = 0usize;
    for entry in all_messages() {
        let bytes = read(&dir.join(format!("{}.cdr", entry.stem())));
        for at in 4..bytes.len() {
            for value in [0x02, 0x80, 0xff] {
                let mut bad = bytes.clone();
                bad[at] = value;
                errors += usize::from(!(entry.decodes)(&bad));
            }
        }
    }
    // Many corruptions land on lengths, bools or string terminators and must be caught.
    assert!(errors > 1000, "only {errors} corruptions were rejected");
}

fn files_in(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|item| {
            let path = item.unwrap().path();
            (
                path.file_name().unwrap().to_string_lossy().into_owned(),
                read(&path),
            )
        })
        .collect();
    out.sort();
    out
}

#[test]
fn script_regenerates_the_committed_fixtures() {
    let python = require_test_python();
    let out = tempfile::tempdir().unwrap();
    let script = workspace_root().join("tests/python/make_cdr_fixtures.py");
    let run = Command::new(&python)
        .arg(&script)
        .arg(out.path())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    assert!(
        run.status.success(),
        "{} failed (is rosbags from tests/python/requirements.txt installed? run tests/setup.sh):\n{}",
        script.display(),
        String::from_utf8_lossy(&run.stderr)
    );
    for sub in ["cdr", "msg_defs"] {
        let fresh = files_in(&out.path().join(sub));
        let committed = files_in(&fixtures_dir().join(sub));
        let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
        assert_eq!(
            names(&fresh),
            names(&committed),
            "file lists of fixtures/{sub} differ"
        );
        for ((name, a), (_, b)) in fresh.iter().zip(&committed) {
            assert!(
                a == b,
                "fixtures/{sub}/{name} differs from what the script writes now: rerun \
                 `.venv/bin/python tests/python/make_cdr_fixtures.py` and commit"
            );
        }
    }
}
