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

/// Runs `genmapping ARGS` to success (for setting up a case).
fn ok(args: &[&str]) {
    let o = run(args);
    assert_eq!(o.code, Some(0), "{args:?}:\n{}", o.stderr);
}

#[test]
fn no_tool_replaces_an_existing_output_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let keep = b"the user's file";
    let taken = |name: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, keep).unwrap();
        p
    };
    let map = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/osm/helsinki.osm.pbf"
    );
    let png = taken("osm.png");
    let osm = [
        "osm",
        "--map",
        map,
        "--lat",
        "60.17",
        "--lon",
        "24.94",
        "--yaw-deg",
        "0",
        "--out",
        s(&png),
    ];
    assert_refused(&osm, &["osm.png", "exists", "--force"]);
    assert_eq!(std::fs::read(&png).unwrap(), keep);
    // With --force it is replaced.
    let mut forced = osm.to_vec();
    forced.push("--force");
    ok(&forced);
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");

    let json = taken("eval.json");
    assert_refused(
        &["eval", "--data", "nowhere", "--json", s(&json)],
        &["eval.json", "exists", "--force"],
    );
    let render = taken("render.png");
    assert_refused(
        &["render", "nowhere", "--out", s(&render)],
        &["render.png", "exists"],
    );
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/rigs/nuscenes.yaml");
    let ipm = taken("ipm.png");
    assert_refused(
        &[
            "ipm",
            "--rig",
            rig,
            "--image",
            "CAM_FRONT=x.jpg",
            "--out",
            s(&ipm),
        ],
        &["ipm.png", "exists"],
    );
    let weights = taken("w.bpk");
    assert_refused(
        &["train", "--data", "nowhere", "--out", s(&weights)],
        &["w.bpk", "exists", "--force"],
    );
    // The log beside new weights is protected too.
    let log = taken("v.csv");
    let v = dir.path().join("v.bpk");
    assert_refused(
        &["train", "--data", "nowhere", "--out", s(&v)],
        &[s(&log), "exists"],
    );
    // Resuming into the same weights is what --resume is for: it gets past the check (and
    // fails on the missing data instead).
    assert_refused(
        &[
            "train",
            "--data",
            "nowhere",
            "--resume",
            s(&weights),
            "--out",
            s(&weights),
        ],
        &["nowhere"],
    );
    for f in [&png, &json, &render, &ipm, &log] {
        assert!(f.exists());
    }
    assert_eq!(std::fs::read(&weights).unwrap(), keep);

    let tiles = dir.path().join("tiles");
    std::fs::create_dir(&tiles).unwrap();
    std::fs::write(tiles.join("notes.txt"), keep).unwrap();
    assert_refused(
        &["osm-tiles", "--map", map, "--out", s(&tiles)],
        &["not empty", "--force"],
    );
    ok(&["osm-tiles", "--map", map, "--out", s(&tiles), "--force"]);
    assert_eq!(std::fs::read(tiles.join("notes.txt")).unwrap(), keep);
}

#[test]
fn a_failed_replay_leaves_no_partial_and_a_rerun_says_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/rigs/nuscenes.yaml");
    let (data, bag) = (dir.path().join("drive"), dir.path().join("bag"));
    ok(&[
        "sim",
        "--rig",
        rig,
        "--frames",
        "3",
        "--image-size",
        "160x90",
        "--out",
        s(&data),
        "--bag",
        s(&bag),
    ]);
    // The vehicle topics only (no ground truth, which replay reads before it starts writing),
    // so that the cut below is met while the output is being written.
    let good = dir.path().join("good");
    rewrite_bag(
        &bag,
        &good,
        |t| !t.starts_with("/ground_truth"),
        |_, _| None,
    );
    // A copy cut short, as a full disk or a crash of the recorder would leave it.
    let bag = dir.path().join("cut");
    std::fs::create_dir(&bag).unwrap();
    for e in std::fs::read_dir(&good).unwrap() {
        let p = e.unwrap().path();
        let to = bag.join(p.file_name().unwrap());
        if p.extension().is_some_and(|e| e == "mcap") {
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&to, &bytes[..bytes.len() * 2 / 3]).unwrap();
        } else {
            std::fs::copy(&p, &to).unwrap();
        }
    }
    let out = dir.path().join("map_bag");
    let partial = dir.path().join("map_bag.partial");
    for _ in 0..2 {
        assert_refused(
            &["replay", s(&bag), "--out", s(&out), "--fast"],
            &["replaying", "mcap"],
        );
        assert!(!out.exists(), "a failed replay left {}", out.display());
        assert!(
            !partial.exists(),
            "a failed replay left {}",
            partial.display()
        );
    }
    // A partial bag from a replay that was killed (no clean-up ran) is named, and kept.
    std::fs::create_dir(&partial).unwrap();
    assert_refused(
        &["replay", s(&good), "--out", s(&out), "--fast"],
        &["map_bag.partial", "remove or rename it first"],
    );
    assert!(partial.exists());
}

#[test]
fn the_demo_never_empties_a_folder_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    // A folder of the user's with names the demo also uses, but no demo.json and no marker.
    let mine = dir.path().join("mine");
    std::fs::create_dir_all(mine.join("png")).unwrap();
    std::fs::write(mine.join("png/holiday.png"), b"mine").unwrap();
    assert_refused(
        &["demo", "--out", s(&mine), "--frames", "1"],
        &["no demo wrote it"],
    );
    assert!(mine.join("png/holiday.png").exists());
    // A marker cannot name something outside the folder.
    let marked = dir.path().join("marked");
    std::fs::create_dir(&marked).unwrap();
    std::fs::write(dir.path().join("victim"), b"keep").unwrap();
    std::fs::write(marked.join(".genmapping-demo"), "png\n../victim\n/etc\n").unwrap();
    std::fs::write(marked.join("notes.txt"), b"mine").unwrap();
    assert_refused(
        &["demo", "--out", s(&marked), "--frames", "1"],
        &["notes.txt", "did not write"],
    );
    assert!(dir.path().join("victim").exists());
    assert!(marked.join("notes.txt").exists());
}

#[test]
fn bag_metadata_naming_files_outside_the_bag_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A real recording beside the crafted bag.
    let real = dir.path().join("real");
    let mut w = genmapping::bag::BagWriter::create(&real).unwrap();
    let t = w
        .add_topic::<genmapping_msgs::std_msgs::Header>("/chatter", genmapping::bag::Qos::SENSOR)
        .unwrap();
    w.write(&t, 1, &genmapping_msgs::std_msgs::Header::default())
        .unwrap();
    w.finish().unwrap();
    let meta = std::fs::read_to_string(real.join("metadata.yaml")).unwrap();
    let outside = real.join("real_0.mcap");
    for entry in ["../real/real_0.mcap", outside.to_str().unwrap()] {
        let evil = dir.path().join("evil");
        let _ = std::fs::remove_dir_all(&evil);
        std::fs::create_dir(&evil).unwrap();
        std::fs::write(
            evil.join("metadata.yaml"),
            meta.replace("- real_0.mcap", &format!("- {entry}")),
        )
        .unwrap();
        assert_refused(
            &["bag-info", s(&evil)],
            &[
                "relative_file_paths",
                entry,
                "not a path inside the bag folder",
            ],
        );
    }
}

/// A 5 s sim drive (10 frames, compressed images) rewritten by `edit`, which may replace a
/// message's CDR bytes (`Some`) or keep them (`None`); returns the new bag.
fn edited_drive(dir: &Path, edit: impl FnMut(&str, &[u8]) -> Option<Vec<u8>>) -> PathBuf {
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/rigs/nuscenes.yaml");
    let (data, bag) = (dir.join("drive"), dir.join("bag"));
    ok(&[
        "sim",
        "--rig",
        rig,
        "--frames",
        "10",
        "--frame-period",
        "0.5",
        "--image-size",
        "160x90",
        "--compressed",
        "--out",
        s(&data),
        "--bag",
        s(&bag),
    ]);
    let out = dir.join("edited");
    rewrite_bag(&bag, &out, |_| true, edit);
    out
}

/// Copies the topics of `input` that `keep` accepts into a new bag `out`, with the CDR bytes
/// `edit` gives a message (`None`: as they were).
fn rewrite_bag(
    input: &Path,
    out: &Path,
    keep: impl Fn(&str) -> bool,
    mut edit: impl FnMut(&str, &[u8]) -> Option<Vec<u8>>,
) {
    let input = genmapping::bag::Bag::open(input).unwrap();
    let mut w = genmapping::bag::BagWriter::create(out).unwrap();
    let mut topics = std::collections::HashMap::new();
    for t in input.topics().iter().filter(|t| keep(&t.name)) {
        let qos = t
            .offered_qos_profiles
            .first()
            .copied()
            .unwrap_or(genmapping::bag::Qos::SENSOR);
        topics.insert(
            t.name.clone(),
            w.add_topic_raw(&t.name, &t.type_name, qos, None).unwrap(),
        );
    }
    for m in input.messages() {
        let m = m.unwrap();
        if let Some(t) = topics.get(&*m.topic) {
            let data = edit(&m.topic, &m.data).unwrap_or_else(|| m.data.to_vec());
            w.write_raw(*t, m.log_time_ns, m.publish_time_ns, &data)
                .unwrap();
        }
    }
    w.finish().unwrap();
}

/// A 200-byte progressive JPEG whose frame header declares `w`×`h` (no real scan data).
fn progressive_jpeg(w: u16, h: u16) -> Vec<u8> {
    let mut j = vec![0xFF, 0xD8];
    j.extend([0xFF, 0xDB, 0x00, 0x43, 0x00]);
    j.extend([1u8; 64]);
    j.extend([0xFF, 0xC2, 0x00, 0x11, 0x08]);
    j.extend(h.to_be_bytes());
    j.extend(w.to_be_bytes());
    j.extend([0x03, 0x01, 0x11, 0x00, 0x02, 0x11, 0x00, 0x03, 0x11, 0x00]);
    j.extend([0xFF, 0xC4, 0x00, 0x14, 0x00, 0x01]);
    j.extend([0u8; 15]);
    j.push(0x00);
    j.extend([
        0xFF, 0xDA, 0x00, 0x0C, 0x03, 0x01, 0x00, 0x02, 0x00, 0x03, 0x00, 0x00, 0x00, 0x00,
    ]);
    j.resize(198, 0);
    j.extend([0xFF, 0xD9]);
    j
}

/// Runs `replay BAG --out OUT --fast` to success and returns its stderr.
fn replay_ok(bag: &Path, out: &Path) -> String {
    let o = run(&["replay", s(bag), "--out", s(out), "--fast"]);
    assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
    assert_eq!(o.code, Some(0), "replay failed:\n{}", o.stderr);
    assert!(o.elapsed < DEADLINE, "replay took {:?}", o.elapsed);
    assert!(o.peak_rss <= MAX_RSS, "peak RSS {} MB", o.peak_rss >> 20);
    assert!(out.join("metadata.yaml").exists());
    o.stderr
}

#[test]
fn a_progressive_jpeg_declaring_65535_squared_is_refused_from_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let bomb = progressive_jpeg(65535, 65535);
    let mut replaced = 0;
    let bag = edited_drive(dir.path(), |topic, data| {
        (topic == "/cam_front/image_raw/compressed").then(|| {
            replaced += 1;
            let mut msg: genmapping_msgs::sensor_msgs::CompressedImage =
                genmapping_msgs::cdr::decode(data).unwrap();
            msg.data = bomb.clone();
            genmapping_msgs::cdr::encode(&msg).unwrap()
        })
    });
    assert_eq!(replaced, 10);
    let stderr = replay_ok(&bag, &dir.path().join("map"));
    assert!(
        stderr.contains("65535×65535 has more than the 67108864 pixels accepted"),
        "{stderr}"
    );
}

#[test]
fn bad_messages_in_a_bag_are_named_and_the_rest_is_mapped() {
    use genmapping_msgs::cdr;
    use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, NavSatFix};
    use genmapping_msgs::tf2_msgs::TFMessage;
    let dir = tempfile::tempdir().unwrap();
    let bag = edited_drive(dir.path(), |topic, data| match topic {
        // A calibration with no focal length at all.
        "/cam_back/camera_info" => {
            let mut m: CameraInfo = cdr::decode(data).unwrap();
            m.k = [0.0; 9];
            m.p = [0.0; 12];
            Some(cdr::encode(&m).unwrap())
        }
        // An image cut in the middle of its JPEG bytes' length field.
        "/cam_back_left/image_raw/compressed" => Some(data[..data.len().min(40)].to_vec()),
        // An image whose pixels are not a JPEG.
        "/cam_back_right/image_raw/compressed" => {
            let mut m: CompressedImage = cdr::decode(data).unwrap();
            m.data = b"\xFF\xD8 not really".to_vec();
            Some(cdr::encode(&m).unwrap())
        }
        // A pose 400 days ahead of the stream.
        "/tf" => {
            let mut m: TFMessage = cdr::decode(data).unwrap();
            // The second sample only: the first sets where the stream stands.
            if let Some(t) = m.transforms.first_mut()
                && t.header.stamp.nanosec != 0
            {
                t.header.stamp.sec = t.header.stamp.sec.saturating_add(400 * 86_400);
            }
            Some(cdr::encode(&m).unwrap())
        }
        // A fix at no place on Earth.
        "/gps/fix" => {
            let mut m: NavSatFix = cdr::decode(data).unwrap();
            m.latitude = f64::NAN;
            Some(cdr::encode(&m).unwrap())
        }
        _ => None,
    });
    let stderr = replay_ok(&bag, &dir.path().join("map"));
    for needle in [
        "rejected /cam_back/camera_info: camera cam_back: K's last row",
        "rejected /cam_back_left/image_raw/compressed",
        "rejected /cam_back_right/image_raw/compressed: cannot decode",
        "rejected /tf",
        "ahead of",
        "/gps/fix: unusable fix lat NaN",
    ] {
        assert!(stderr.contains(needle), "no {needle:?} in\n{stderr}");
    }
    // Once the failing cameras have been silent for `sync.camera_timeout` (3 s), the three good
    // ones map on their own.
    let out = genmapping::bag::Bag::open(dir.path().join("map")).unwrap();
    let grids = out
        .topic("/genmapping_node/map/divider")
        .map(|t| t.message_count)
        .unwrap_or(0);
    assert!((1..10).contains(&grids), "{grids} maps of 10 frames");
}

/// A PBF file of one `OSMHeader` block whose zlib data inflates to `inflated` zero bytes while
/// the block claims `raw_size`.
fn pbf_bomb(inflated: usize, raw_size: u64) -> Vec<u8> {
    use std::io::Write as _;
    fn varint(mut n: u64, out: &mut Vec<u8>) {
        loop {
            let b = (n & 0x7F) as u8;
            n >>= 7;
            if n == 0 {
                out.push(b);
                return;
            }
            out.push(b | 0x80);
        }
    }
    fn bytes_field(num: u64, data: &[u8], out: &mut Vec<u8>) {
        varint(num << 3 | 2, out);
        varint(data.len() as u64, out);
        out.extend_from_slice(data);
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..inflated >> 20 {
        z.write_all(&zeros).unwrap();
    }
    let z = z.finish().unwrap();
    let mut blob = Vec::new();
    varint(2 << 3, &mut blob);
    varint(raw_size, &mut blob);
    bytes_field(3, &z, &mut blob);
    let mut header = Vec::new();
    bytes_field(1, b"OSMHeader", &mut header);
    varint(3 << 3, &mut header);
    varint(blob.len() as u64, &mut header);
    let mut file = (header.len() as u32).to_be_bytes().to_vec();
    file.extend(header);
    file.extend(blob);
    file
}

#[test]
fn a_pbf_block_that_inflates_far_beyond_its_size_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.png");
    // 300 MiB of zeros in 300 KB; once claiming 1000 bytes, once claiming all 300 MiB.
    for (name, raw_size) in [("small.osm.pbf", 1000), ("big.osm.pbf", 300 << 20)] {
        let map = write(dir.path(), name, &pbf_bomb(300 << 20, raw_size));
        assert_refused(
            &[
                "osm",
                "--map",
                s(&map),
                "--lat",
                "60",
                "--lon",
                "25",
                "--yaw-deg",
                "0",
                "--out",
                s(&out),
            ],
            &[name, "not valid OSM PBF", "block 0"],
        );
    }
    assert!(!out.exists());
}

#[test]
fn a_cache_entry_with_an_absurd_fetch_time_is_discarded_and_the_tool_ends() {
    use genmapping::osm::tile_cache::DiskCache;
    use genmapping::osm::{LatLon, TileId};
    let dir = tempfile::tempdir().unwrap();
    let (tiles, cache_dir) = (dir.path().join("tiles"), dir.path().join("cache"));
    std::fs::create_dir(&tiles).unwrap();
    let (lat, lon) = (60.1699, 24.9384);
    let cache = DiskCache::new(&cache_dir, 1 << 20);
    let tile = TileId::containing(LatLon::new(lat, lon), 15);
    let entry = cache.put(tile, "test", b"<osm/>").unwrap();
    // The same entry with a fetch time 10^300 s from the epoch, its checksum made to match,
    // so only the time is wrong.
    let text = std::fs::read_to_string(&entry).unwrap();
    let (head, payload) = text.split_once("\n\n").unwrap();
    let mut lines: Vec<String> = head.lines().map(str::to_string).collect();
    lines.retain(|l| !l.starts_with("fnv1a64 "));
    for l in &mut lines {
        if l.starts_with("fetched ") {
            *l = "fetched 1e300".into();
        }
    }
    let covered = format!("{}\n", lines.join("\n"));
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in covered.bytes().chain(payload.bytes()) {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    std::fs::write(&entry, format!("{covered}fnv1a64 {h:016x}\n\n{payload}")).unwrap();
    let out = dir.path().join("o.png");
    let o = run(&[
        "osm",
        "--tiles",
        s(&tiles),
        "--cache",
        s(&cache_dir),
        "--z",
        "15",
        "--lat",
        "60.1699",
        "--lon",
        "24.9384",
        "--yaw-deg",
        "0",
        "--timeout",
        "5",
        "--out",
        s(&out),
    ]);
    assert!(o.elapsed < DEADLINE, "still running after {:?}", o.elapsed);
    assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
    assert!(o.code.is_some(), "killed: {}", o.stderr);
    assert!(
        o.stderr.contains("out of range or in the future"),
        "the bad entry is not named:\n{}",
        o.stderr
    );
    // Discarded, not kept to fail again.
    assert!(!entry.exists(), "the bad cache entry is still there");
}

/// Bad files and folders handed to `bag-info`: each refused, naming the file and the fault.
#[test]
fn bad_bag_files_are_refused_naming_the_file_and_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let empty = write(d, "empty.mcap", b"");
    let ros1 = write(d, "old.bag", b"#ROSBAG V2.0\n");
    let folder = d.join("nothing");
    std::fs::create_dir(&folder).unwrap();
    let random: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let db3 = write(d, "random.db3", &random);
    let bad_meta = d.join("badmeta");
    std::fs::create_dir(&bad_meta).unwrap();
    write(
        &bad_meta,
        "metadata.yaml",
        b"rosbag2_bagfile_information: [",
    );
    let no_messages = d.join("nomessages.db3");
    rusqlite::Connection::open(&no_messages)
        .unwrap()
        .execute_batch(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, \
             serialization_format TEXT, offered_qos_profiles TEXT);",
        )
        .unwrap();
    let mut brotli = MAGIC.to_vec();
    brotli.extend(header_record());
    let mut c = Vec::new();
    c.extend_from_slice(&1u64.to_le_bytes());
    c.extend_from_slice(&2u64.to_le_bytes());
    c.extend_from_slice(&16u64.to_le_bytes());
    c.extend_from_slice(&0u32.to_le_bytes());
    c.extend(mcap_string("brotli"));
    c.extend_from_slice(&16u64.to_le_bytes());
    c.extend_from_slice(&[7u8; 16]);
    brotli.extend(record(0x06, &c));
    brotli.extend(footer(0));
    brotli.extend_from_slice(MAGIC);
    let brotli = write(d, "brotli.mcap", &brotli);
    // A message record claiming a terabyte, in a 200-byte file.
    let mut huge = MAGIC.to_vec();
    huge.extend(header_record());
    huge.extend(channel_record(1, "/a"));
    huge.push(0x05);
    huge.extend_from_slice(&(1u64 << 40).to_le_bytes());
    huge.extend_from_slice(&[0u8; 64]);
    let huge = write(d, "huge.mcap", &huge);
    for (path, needles) in [
        (&empty, &["empty.mcap", "no MCAP magic"][..]),
        (&ros1, &["old.bag", "not a rosbag2 bag"][..]),
        (
            &folder,
            &["nothing", "no metadata.yaml and no .mcap or .db3 file"][..],
        ),
        (&db3, &["random.db3", "not a database"][..]),
        (&bad_meta, &["metadata.yaml", "bad metadata.yaml"][..]),
        (&no_messages, &["nomessages.db3", "messages"][..]),
        (&brotli, &["brotli.mcap", "brotli"][..]),
        (&huge, &["huge.mcap"][..]),
        (
            &PathBuf::from("/dev/zero"),
            &["/dev/zero", "character device"][..],
        ),
    ] {
        assert_refused(&["bag-info", "--check", s(path)], needles);
    }
}

/// A refused command line and the needles its message must hold.
type Refusal<'a> = (Vec<&'a str>, &'static [&'static str]);

/// The shipped nuScenes rig.
const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/rigs/nuscenes.yaml");
/// The shipped Helsinki extract.
const MAP: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../params/osm/helsinki.osm.pbf"
);

/// `sim` arguments that must be refused, writing to `o`.
fn bad_sim_arguments(o: &str) -> Vec<Refusal<'_>> {
    let sim = |extra: &[&'static str]| {
        let mut v: Vec<&str> = vec!["sim", "--rig", RIG, "--out", o];
        v.extend_from_slice(extra);
        v
    };
    vec![
        (sim(&["--frames", "0"]), &["--frames", "0"]),
        (
            sim(&["--image-size", "0x0"]),
            &["--image-size", "empty size"],
        ),
        (
            sim(&["--image-size", "100000x100000"]),
            &["--image-size", "at most 8192"],
        ),
        (
            sim(&["--image-size", "800"]),
            &["--image-size", "expected WxH"],
        ),
        (sim(&["--range-x", "10,-10"]), &["range x", "empty"]),
        (sim(&["--resolution", "0.0001"]), &["too large"]),
        (
            sim(&["--corruption", "fog:nope"]),
            &["fog:nope", "easy or hard"],
        ),
        (
            sim(&["--yaw-jitter", "200"]),
            &["--yaw-jitter", "between 0 and 180"],
        ),
        (
            sim(&["--yaw-jitter", "20", "--bag", "/nonexistent/bag"]),
            &["--yaw-jitter", "--bag"],
        ),
        (
            sim(&["--islands", "--world", "lanelet2"]),
            &["--islands", "procedural worlds only"],
        ),
        (
            sim(&["--oblique", "--world", "lanelet2"]),
            &["--oblique", "procedural worlds only"],
        ),
        (
            sim(&["--lots", "--world", "lanelet2"]),
            &["--lots", "procedural worlds only"],
        ),
        (
            sim(&["--wide", "--world", "lanelet2"]),
            &["--wide", "procedural worlds only"],
        ),
    ]
}

/// `osm` and `osm-tiles` arguments that must be refused, writing to `o`.
fn bad_osm_arguments(o: &str) -> Vec<Refusal<'_>> {
    let osm = |extra: &[&'static str]| {
        let mut v: Vec<&str> = vec!["osm", "--map", MAP, "--out", o, "--lon", "24.94"];
        v.extend_from_slice(extra);
        v
    };
    vec![
        (
            osm(&["--lat", "91", "--yaw-deg", "0"]),
            &["latitude outside"],
        ),
        (
            osm(&["--lat", "NaN", "--yaw-deg", "0"]),
            &["lat NaN", "not finite"],
        ),
        (
            osm(&["--lat", "60.17", "--yaw-deg", "inf"]),
            &["yaw inf", "not finite"],
        ),
        (
            osm(&["--lat", "60.17", "--yaw-deg", "0", "--thickness", "0"]),
            &["thickness 0", "1..=1000"],
        ),
        (
            osm(&["--lat", "60.17", "--yaw-deg", "0", "--highways", ""]),
            &["--highways", "empty value"],
        ),
        (
            vec!["osm-tiles", "--map", MAP, "--out", o, "--z", "30"],
            &["--z 30"],
        ),
        (
            vec!["osm-tiles", "--map", MAP, "--out", o, "--max-tiles", "0"],
            &["--max-tiles", "0"],
        ),
    ]
}

/// `train`, `eval` and `replay` arguments that must be refused, writing to `o`.
fn bad_train_eval_replay_arguments(o: &str) -> Vec<Refusal<'_>> {
    vec![
        (
            vec![
                "train", "--data", "nowhere", "--out", "w.bpk", "--epochs", "0",
            ],
            &["epochs must be ≥ 1"],
        ),
        (
            vec![
                "train",
                "--data",
                "nowhere",
                "--out",
                "w.bpk",
                "--osm-dropout",
                "2",
            ],
            &["--osm-dropout", "probability"],
        ),
        (
            vec!["eval", "--data", "nowhere", "--frames", "5..2"],
            &["--frames", "START is after END"],
        ),
        (
            vec!["eval", "--data", "nowhere", "--max-frames", "0"],
            &["--max-frames", "0"],
        ),
        (
            vec!["replay", "nowhere", "--out", o, "--rate", "NaN"],
            &["--rate", "between 0.01 and 100"],
        ),
    ]
}

/// Arguments out of range or malformed: refused before anything is read or written, naming
/// the argument.
#[test]
fn bad_arguments_are_refused_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = s(&out);
    let mut cases = bad_sim_arguments(o);
    cases.extend(bad_osm_arguments(o));
    cases.extend(bad_train_eval_replay_arguments(o));
    for (args, needles) in &cases {
        assert_refused(args, needles);
        assert!(!out.exists(), "{args:?} wrote {o}");
    }
}

/// A refused command line (owned) and the needles its message must hold.
type FileRefusal = (Vec<String>, Vec<&'static str>);

/// Bad OSM files in `d` handed to `osm`, writing to `out`.
fn bad_osm_files(d: &Path, out: &Path) -> Vec<FileRefusal> {
    let osm_of = |map: &Path| {
        vec![
            "osm".to_string(),
            "--map".into(),
            s(map).into(),
            "--lat".into(),
            "1".into(),
            "--lon".into(),
            "1".into(),
            "--yaw-deg".into(),
            "0".into(),
            "--out".into(),
            s(out).into(),
        ]
    };
    let empty = write(d, "empty.osm", b"");
    // Entities are not expanded (no "billion laughs"): the value stays `&lol2;`.
    let laughs = write(
        d,
        "laughs.osm",
        br#"<?xml version="1.0"?><!DOCTYPE l [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]><osm><node id="1" lat="&lol2;" lon="1"/></osm>"#,
    );
    let overflow = write(
        d,
        "overflow.osm",
        br#"<osm><node id="1" lat="1e400" lon="1"/></osm>"#,
    );
    vec![
        (osm_of(&empty), vec!["empty.osm", "the file is empty"]),
        (
            osm_of(&laughs),
            vec!["laughs.osm", "&lol2;", "not a coordinate"],
        ),
        (
            osm_of(&overflow),
            vec!["overflow.osm", "1e400", "not a coordinate"],
        ),
    ]
}

/// A bad image and a camera the rig lacks handed to `ipm`, writing to `out`.
fn bad_ipm_images(d: &Path, out: &Path) -> Vec<FileRefusal> {
    let not_image = write(d, "front.jpg", b"x\n");
    let ipm = |image: &str| {
        vec![
            "ipm".to_string(),
            "--rig".into(),
            RIG.into(),
            "--image".into(),
            image.into(),
            "--out".into(),
            s(out).into(),
        ]
    };
    vec![
        (
            ipm(&format!("CAM_FRONT={}", s(&not_image))),
            vec!["CAM_FRONT", "front.jpg", "decoding Jpeg"],
        ),
        (
            ipm(&format!("NOPE={}", s(&not_image))),
            vec!["no camera \"NOPE\"", "CAM_FRONT"],
        ),
    ]
}

/// A config that is a rig, cut weights and weights of another network handed to `eval`.
fn bad_eval_files(d: &Path) -> Vec<FileRefusal> {
    let eval = |extra: &[&str]| {
        let mut v = vec!["eval".to_string(), "--data".into(), "nowhere".into()];
        v.extend(extra.iter().map(|a| a.to_string()));
        v
    };
    let lite = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/weights/genmapping_lite.bpk"
    ))
    .unwrap();
    let cut = write(d, "cut.bpk", &lite[..1000]);
    let other = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/weights/baseline.bpk"
    );
    vec![
        (
            eval(&["--config", RIG]),
            vec!["nuscenes.yaml", "unknown field `rig`"],
        ),
        (
            eval(&["--weights", s(&cut)]),
            vec!["cut.bpk", "Invalid header"],
        ),
        (
            eval(&["--weights", other]),
            vec![
                "baseline.bpk",
                "does not fit the network",
                "another --config",
            ],
        ),
    ]
}

/// An empty folder handed to the dataset converters, writing to `d/data`.
fn bad_dataset_folders(d: &Path) -> Vec<FileRefusal> {
    let empty_dir = d.join("empty");
    std::fs::create_dir(&empty_dir).unwrap();
    let e = s(&empty_dir).to_string();
    let o = s(&d.join("data")).to_string();
    [
        (
            vec!["nuscenes", "--dataroot", &e, "--out", &o],
            vec!["v1.0-trainval is not a folder"],
        ),
        (
            vec!["argoverse2", "--log", &e, "--out", &o],
            vec!["calibration/intrinsics.feather"],
        ),
        (
            vec!["openlane", "--images", &e, "--lane3d", &e, "--out", &o],
            vec!["no .json file"],
        ),
    ]
    .into_iter()
    .map(|(args, needles)| (args.iter().map(|a| a.to_string()).collect(), needles))
    .collect()
}

/// Bad content in the files the tools read: each refused, naming the file and what is wrong.
#[test]
fn bad_input_files_are_refused_naming_the_file_and_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out.png");
    let mut cases = bad_osm_files(d, &out);
    cases.extend(bad_ipm_images(d, &out));
    cases.extend(bad_eval_files(d));
    cases.extend(bad_dataset_folders(d));
    for (args, needles) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_refused(&args, needles);
    }
    assert!(!out.exists());
    assert!(!d.join("data").exists() && !d.join("data.partial").exists());
}

#[test]
fn a_deeply_nested_osm_file_is_read_without_exhausting_the_stack() {
    let dir = tempfile::tempdir().unwrap();
    let mut xml = String::from("<osm>");
    xml.push_str(&"<a>".repeat(100_000));
    xml.push_str(&"</a>".repeat(100_000));
    xml.push_str("</osm>");
    let map = write(dir.path(), "deep.osm", xml.as_bytes());
    let out = dir.path().join("o.png");
    let o = run(&[
        "osm",
        "--map",
        s(&map),
        "--lat",
        "1",
        "--lon",
        "1",
        "--yaw-deg",
        "0",
        "--out",
        s(&out),
    ]);
    // A correct answer: no roads there, an empty prior.
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.elapsed < DEADLINE && o.peak_rss <= MAX_RSS);
    let png = image::open(&out).unwrap().to_luma8();
    assert!(png.pixels().all(|p| p.0[0] == 0));
}
