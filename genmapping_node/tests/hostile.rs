//! Crafted inputs against the built `genmapping` tools: each must end within 30 s with a named
//! error (or a correct result), never a panic, and stay under 1 GiB of memory.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How a child run ended.
#[derive(Debug)]
struct Outcome {
    /// Exit code (`None`: killed by a signal, e.g. at the deadline).
    code: Option<i32>,
    stderr: String,
    /// Peak resident memory of the child, bytes.
    peak_rss: u64,
    elapsed: Duration,
}

const DEADLINE: Duration = Duration::from_secs(30);
const MAX_RSS: u64 = 1 << 30;

/// Runs `genmapping ARGS`, killing it at the deadline, and reads its peak RSS from `wait4`.
fn run(args: &[&str]) -> Outcome {
    run_with(args, &[])
}

/// [`run`] with extra environment variables.
// The child is reaped by `wait4` (which alone reports its rusage), not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn run_with(args: &[&str], envs: &[(&str, &str)]) -> Outcome {
    let err_file = tempfile::NamedTempFile::new().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(args)
        .env("RUST_LOG", "warn")
        .envs(envs.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err_file.reopen().unwrap())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let t0 = Instant::now();
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: `pid` is our own child, not yet reaped; both out-pointers are valid.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if r == pid {
            break;
        }
        assert!(r == 0, "wait4 failed");
        if t0.elapsed() > DEADLINE {
            let _ = child.kill();
            // SAFETY: as above; blocks until the killed child is reaped.
            unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    Outcome {
        code,
        stderr: std::fs::read_to_string(err_file.path()).unwrap_or_default(),
        // ru_maxrss is in KiB on Linux.
        peak_rss: usage.ru_maxrss as u64 * 1024,
        elapsed: t0.elapsed(),
    }
}

/// Asserts a clean failure whose message holds every one of `needles`.
fn assert_refused(args: &[&str], needles: &[&str]) {
    assert_refused_with(args, &[], needles);
}

/// [`assert_refused`] with extra environment variables.
fn assert_refused_with(args: &[&str], envs: &[(&str, &str)], needles: &[&str]) {
    let o = run_with(args, envs);
    assert!(
        o.elapsed < DEADLINE,
        "{args:?}: still running after {:?}",
        o.elapsed
    );
    assert!(
        !o.stderr.contains("panicked"),
        "{args:?} panicked:\n{}",
        o.stderr
    );
    assert!(
        matches!(o.code, Some(c) if c != 0),
        "{args:?}: exit {:?}, expected an error\n{}",
        o.code,
        o.stderr
    );
    for n in needles {
        assert!(
            o.stderr.contains(n),
            "{args:?}: no {n:?} in the message:\n{}",
            o.stderr
        );
    }
    assert!(
        o.peak_rss <= MAX_RSS,
        "{args:?}: peak RSS {} MB",
        o.peak_rss >> 20
    );
}

/// Makes a FIFO at `path` (no writer: opening it for reading would block).
fn mkfifo(path: &Path) -> PathBuf {
    let c = std::ffi::CString::new(s(path)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    path.to_path_buf()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One MCAP record: opcode, u64 length, content.
fn record(op: u8, content: &[u8]) -> Vec<u8> {
    let mut out = vec![op];
    out.extend_from_slice(&(content.len() as u64).to_le_bytes());
    out.extend_from_slice(content);
    out
}

fn mcap_string(s: &str) -> Vec<u8> {
    let mut out = (s.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(s.as_bytes());
    out
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn header_record() -> Vec<u8> {
    let mut c = mcap_string("ros2");
    c.extend(mcap_string("hostile"));
    record(0x01, &c)
}

fn channel_record(id: u16, topic: &str) -> Vec<u8> {
    let mut c = id.to_le_bytes().to_vec();
    c.extend_from_slice(&0u16.to_le_bytes());
    c.extend(mcap_string(topic));
    c.extend(mcap_string("cdr"));
    c.extend_from_slice(&0u32.to_le_bytes()); // empty metadata map
    record(0x04, &c)
}

fn footer(summary_start: u64) -> Vec<u8> {
    let mut c = summary_start.to_le_bytes().to_vec();
    c.extend_from_slice(&0u64.to_le_bytes());
    c.extend_from_slice(&0u32.to_le_bytes());
    record(0x02, &c)
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p)
        .and_then(|mut f| f.write_all(bytes))
        .unwrap();
    p
}

#[test]
fn an_mcap_chunk_claiming_4_gib_is_refused_before_it_is_inflated() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = MAGIC.to_vec();
    file.extend(header_record());
    // 130 KB of "zstd" that claim 4 GiB: within zstd's ratio, beyond any real chunk.
    let packed = vec![0x28u8; 130_000];
    let mut c = Vec::new();
    c.extend_from_slice(&1u64.to_le_bytes());
    c.extend_from_slice(&2u64.to_le_bytes());
    c.extend_from_slice(&(4u64 << 30).to_le_bytes());
    c.extend_from_slice(&0u32.to_le_bytes());
    c.extend(mcap_string("zstd"));
    c.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    c.extend_from_slice(&packed);
    file.extend(record(0x06, &c));
    file.extend(footer(0));
    file.extend_from_slice(MAGIC);
    let bag = write(dir.path(), "big.mcap", &file);
    assert_refused(
        &["bag-info", "--check", s(&bag)],
        &["big.mcap", "claims 4294967296 uncompressed bytes"],
    );
}

#[test]
fn mcap_statistics_whose_counts_overflow_are_summed_without_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = MAGIC.to_vec();
    file.extend(header_record());
    let summary_start = file.len() as u64;
    file.extend(channel_record(1, "/a"));
    file.extend(channel_record(2, "/a"));
    let mut st = Vec::new();
    st.extend_from_slice(&u64::MAX.to_le_bytes()); // message_count
    st.extend_from_slice(&0u16.to_le_bytes()); // schema_count
    st.extend_from_slice(&2u32.to_le_bytes()); // channel_count
    st.extend_from_slice(&[0u8; 12]); // attachment, metadata, chunk counts
    st.extend_from_slice(&1u64.to_le_bytes());
    st.extend_from_slice(&2u64.to_le_bytes());
    let mut counts = Vec::new();
    for id in [1u16, 2] {
        counts.extend_from_slice(&id.to_le_bytes());
        counts.extend_from_slice(&(u64::MAX / 2 + 10).to_le_bytes());
    }
    st.extend_from_slice(&(counts.len() as u32).to_le_bytes());
    st.extend(counts);
    file.extend(record(0x0B, &st));
    file.extend(footer(summary_start));
    file.extend_from_slice(MAGIC);
    let bag = write(dir.path(), "stats.mcap", &file);
    let o = run(&["bag-info", s(&bag)]);
    assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
    assert!(o.code.is_some(), "killed: {o:?}");
    assert!(o.elapsed < DEADLINE);
}

#[test]
fn a_db3_whose_messages_is_a_recursive_view_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("view.db3");
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, \
         serialization_format TEXT, offered_qos_profiles TEXT);
         INSERT INTO topics VALUES (1, '/a', 'std_msgs/msg/String', 'cdr', '');
         CREATE VIEW messages AS WITH RECURSIVE r(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM r)
         SELECT x AS id, 1 AS topic_id, x AS timestamp, x'00' AS data FROM r;",
    )
    .unwrap();
    drop(conn);
    assert_refused(
        &["bag-info", "--check", s(&db)],
        &["view.db3", "`messages` is a view, not a table"],
    );
}

#[test]
fn a_fifo_named_like_a_bag_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = mkfifo(&dir.path().join("x.mcap"));
    assert_refused(&["bag-info", s(&fifo)], &["x.mcap", "FIFO"]);
}

#[test]
fn a_replay_rate_out_of_range_is_refused_by_the_argument_parser() {
    for rate in ["1e-300", "0", "-2", "inf", "1000"] {
        let arg = format!("--rate={rate}");
        assert_refused(
            &["replay", "nowhere", "--out", "x", &arg],
            &["--rate", "between 0.01 and 100"],
        );
    }
}

#[test]
fn an_osm_timeout_out_of_range_is_refused_by_the_argument_parser() {
    assert_refused(
        &[
            "osm",
            "--tiles",
            "t",
            "--lat",
            "60",
            "--lon",
            "25",
            "--out",
            "o.png",
            "--timeout",
            "1e20",
        ],
        &["--timeout", "86400"],
    );
}

#[test]
fn a_render_tile_of_zero_is_refused() {
    assert_refused(
        &["render", "nowhere", "--out", "x.png", "--tile", "0"],
        &["--tile", "16..=4096"],
    );
}

#[test]
fn weights_that_are_a_device_or_far_too_big_are_refused_before_reading() {
    assert_refused(
        &["eval", "--data", "nowhere", "--weights", "/dev/zero"],
        &["/dev/zero", "character device"],
    );
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.bpk");
    // Sparse: 2 GiB on paper, nothing on disk.
    std::fs::File::create(&big)
        .and_then(|f| f.set_len(2 << 30))
        .unwrap();
    assert_refused(
        &["eval", "--data", "nowhere", "--weights", s(&big)],
        &["big.bpk", "2147483648 bytes, more than"],
    );
}

#[test]
fn config_rig_and_params_files_that_are_not_regular_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = mkfifo(&dir.path().join("cfg.yaml"));
    assert_refused(
        &["eval", "--data", "nowhere", "--config", s(&fifo)],
        &["cfg.yaml", "FIFO"],
    );
    assert_refused(
        &["sim", "--rig", s(&fifo), "--out", s(&dir.path().join("o"))],
        &["cfg.yaml", "FIFO"],
    );
    assert_refused(
        &["replay", "nowhere", "--out", "x", "--params", s(&fifo)],
        &["cfg.yaml", "FIFO"],
    );
    assert_refused(
        &[
            "sim",
            "--rig",
            "/dev/zero",
            "--out",
            s(&dir.path().join("o")),
        ],
        &["character device"],
    );
}

#[test]
fn an_osm_way_spanning_the_world_is_refused_by_the_tile_cap() {
    let dir = tempfile::tempdir().unwrap();
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6">
  <node id="1" lat="-60.0" lon="-179.0"/>
  <node id="2" lat="60.0" lon="179.0"/>
  <way id="1"><nd ref="1"/><nd ref="2"/><tag k="highway" v="primary"/></way>
</osm>
"#;
    let map = write(dir.path(), "world.osm", xml.as_bytes());
    let out = dir.path().join("tiles");
    assert_refused(
        &["osm-tiles", "--map", s(&map), "--out", s(&out)],
        &["world.osm", "--max-tiles"],
    );
    assert!(!out.exists(), "tiles were written before the refusal");
}

#[test]
fn an_extract_with_more_nodes_than_the_cap_is_refused_naming_the_cap() {
    // The committed Helsinki extract against a cap of 1000 nodes stands in for a PBF whose
    // blocks inflate to billions: the same check stops both.
    let pbf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/osm/helsinki.osm.pbf"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.png");
    assert_refused_with(
        &[
            "osm",
            "--map",
            pbf,
            "--lat",
            "60.1699",
            "--lon",
            "24.9384",
            "--yaw-deg",
            "90",
            "--out",
            s(&out),
        ],
        &[("GENMAPPING_MAX_OSM_NODES", "1000")],
        &[
            "helsinki.osm.pbf",
            "more than 1000 nodes",
            "GENMAPPING_MAX_OSM_NODES",
        ],
    );
    assert!(!out.exists());
}

#[test]
fn train_refuses_an_out_that_its_own_log_would_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["w.csv", "W.CSV.csv"] {
        let out = dir.path().join(name);
        assert_refused(
            &["train", "--data", "nowhere", "--out", s(&out)],
            &[name, "name the weights W.bpk"],
        );
        assert!(!out.exists());
    }
}

#[test]
fn sim_checks_its_bag_folder_before_writing_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    let out = dir.path().join("data");
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/rigs/nuscenes.yaml");
    assert_refused(
        &[
            "sim",
            "--rig",
            rig,
            "--frames",
            "1",
            "--image-size",
            "160x90",
            "--out",
            s(&out),
            "--bag",
            s(&bag),
        ],
        &["bag", "already exists"],
    );
    assert!(
        !out.exists(),
        "the dataset was written before the bag was checked"
    );
}
