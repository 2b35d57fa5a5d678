//! `genmapping::bag` reads bags that the independent `rosbags` writer made (committed fixtures
//! from `tests/python/make_bag_fixtures.py`: MCAP plain and zstd-chunked, sqlite3), and MCAP
//! files with lz4, zstd and no chunks written by the Rust `mcap` writer.

use std::path::Path;
use std::process::Command;

use genmapping::bag::{Bag, BagWriter, ChunkCompression, Qos, StorageKind, WriterOptions};
use genmapping_msgs::RosMessage;
use genmapping_msgs::sensor_msgs::{Image, NavSatFix};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;
use tests::{fixtures_dir, require_test_python, workspace_root};

/// The fixture's topics, types, counts and serialization, its message count, start and
/// duration.
fn check_fixture_topics(bag: &Bag, path: &Path) {
    let mut topics: Vec<(&str, &str, u64, &str)> = bag
        .topics()
        .iter()
        .map(|t| {
            (
                t.name.as_str(),
                t.type_name.as_str(),
                t.message_count,
                t.serialization_format.as_str(),
            )
        })
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            ("/cam_front/image_raw", Image::TYPE_NAME, 3, "cdr"),
            ("/gps/fix", NavSatFix::TYPE_NAME, 1, "cdr"),
            ("/tf", TFMessage::TYPE_NAME, 2, "cdr"),
        ],
        "{}",
        path.display()
    );
    assert_eq!(bag.message_count(), 6);
    assert_eq!(bag.start_time_ns(), Some(1_000_000_000));
    assert_eq!(bag.duration_ns(), 200_000_000);
}

/// All the fixture's messages, in log-time order.
fn check_fixture_order(bag: &Bag, path: &Path) {
    let all: Vec<(String, u64)> = bag
        .messages()
        .map(|m| {
            let m = m.unwrap();
            (m.topic.to_string(), m.log_time_ns)
        })
        .collect();
    let expected: Vec<(String, u64)> = [
        ("/cam_front/image_raw", 1_000_000_000),
        ("/gps/fix", 1_020_000_000),
        ("/tf", 1_050_000_000),
        ("/cam_front/image_raw", 1_100_000_000),
        ("/tf", 1_150_000_000),
        ("/cam_front/image_raw", 1_200_000_000),
    ]
    .into_iter()
    .map(|(t, s)| (t.to_owned(), s))
    .collect();
    assert_eq!(all, expected, "{}", path.display());
}

/// The fixture's three images: stamps, frame, layout and pixels.
fn check_fixture_images(bag: &Bag) {
    let images: Vec<_> = bag
        .typed::<Image>("/cam_front/image_raw")
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(images.len(), 3);
    for (i, m) in images.iter().enumerate() {
        let (img, i32i) = (&m.message, i as i32);
        assert_eq!(m.log_time_ns, 1_000_000_000 + i as u64 * 100_000_000);
        assert_eq!(
            (img.header.stamp.sec, img.header.stamp.nanosec),
            (100 + i32i, 1000 * i as u32)
        );
        assert_eq!(img.header.frame_id, "cam_front");
        assert_eq!(
            (img.height, img.width, img.step, img.is_bigendian),
            (6, 8, 24, 0)
        );
        assert_eq!(img.encoding, "rgb8");
        let data: Vec<u8> = (0..144).map(|k| ((7 * i + k) % 256) as u8).collect();
        assert_eq!(img.data, data);
    }
}

/// The fixture's two map → base_link transforms.
fn check_fixture_tf(bag: &Bag) {
    let tfs: Vec<_> = bag
        .typed::<TFMessage>("/tf")
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(tfs.len(), 2);
    for (i, m) in tfs.iter().enumerate() {
        assert_eq!(m.message.transforms.len(), 1);
        let t = &m.message.transforms[0];
        assert_eq!(t.header.stamp.sec, 100 + i as i32);
        assert_eq!(
            (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
            ("map", "base_link")
        );
        let tr = &t.transform.translation;
        assert_eq!((tr.x, tr.y, tr.z), (i as f64 + 0.5, -2.25, 0.0));
        let r = &t.transform.rotation;
        assert_eq!((r.x, r.y, r.z, r.w), (0.0, 0.0, 0.6, 0.8));
    }
}

/// The fixture's one GPS fix, every field.
fn check_fixture_fix(bag: &Bag) {
    let fixes: Vec<_> = bag
        .typed::<NavSatFix>("/gps/fix")
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(fixes.len(), 1);
    let f = &fixes[0].message;
    assert_eq!((f.header.stamp.sec, f.header.stamp.nanosec), (100, 5));
    assert_eq!(f.header.frame_id, "gps");
    assert_eq!((f.status.status, f.status.service), (0, 1));
    assert_eq!(
        (f.latitude, f.longitude, f.altitude),
        (60.1699, 24.9384, 12.5)
    );
    let cov: Vec<f64> = (0..9).map(|k| 0.25 * f64::from(k)).collect();
    assert_eq!(f.position_covariance.to_vec(), cov);
    assert_eq!(f.position_covariance_type, 2);
}

/// Checks a bag holding the messages that make_bag_fixtures.py documents.
fn check_fixture_bag(path: &Path, storage: StorageKind) {
    let bag = Bag::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(bag.storage(), storage);
    check_fixture_topics(&bag, path);
    check_fixture_order(&bag, path);
    check_fixture_images(&bag);
    check_fixture_tf(&bag);
    check_fixture_fix(&bag);

    // Typed reads check the type.
    assert!(bag.typed::<Header>("/tf").is_err());
    assert!(bag.typed::<Image>("/nope").is_err());
}

#[test]
fn rosbags_mcap_bag_is_read() {
    check_fixture_bag(&fixtures_dir().join("bags/rosbags_mcap"), StorageKind::Mcap);
}

#[test]
fn rosbags_zstd_mcap_bag_is_read() {
    check_fixture_bag(&fixtures_dir().join("bags/rosbags_zstd"), StorageKind::Mcap);
}

#[test]
fn rosbags_sqlite3_bag_is_read() {
    check_fixture_bag(
        &fixtures_dir().join("bags/rosbags_db3"),
        StorageKind::Sqlite3,
    );
}

#[test]
fn bare_storage_files_are_read() {
    let bags = fixtures_dir().join("bags");
    check_fixture_bag(
        &bags.join("rosbags_mcap/rosbags_mcap.mcap"),
        StorageKind::Mcap,
    );
    check_fixture_bag(
        &bags.join("rosbags_zstd/rosbags_zstd.mcap"),
        StorageKind::Mcap,
    );
    check_fixture_bag(
        &bags.join("rosbags_db3/rosbags_db3.db3"),
        StorageKind::Sqlite3,
    );
    // Metadata-less open (no metadata.yaml, file found in the directory) gives the same.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::copy(
        bags.join("rosbags_zstd/rosbags_zstd.mcap"),
        tmp.path().join("x.mcap"),
    )
    .unwrap();
    check_fixture_bag(tmp.path(), StorageKind::Mcap);
}

#[test]
fn mcap_with_lz4_zstd_and_no_chunks_written_by_rust_is_read() {
    for (compression, chunk_size) in [
        (ChunkCompression::Lz4, Some(4096)),
        (ChunkCompression::Zstd, Some(4096)),
        (ChunkCompression::None, None),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("b");
        let mut w = BagWriter::create_with(
            &dir,
            WriterOptions {
                compression,
                chunk_size,
            },
        )
        .unwrap();
        let topic = w.add_topic::<Image>("/img", Qos::SENSOR).unwrap();
        let images: Vec<Image> = (0..20u32)
            .map(|i| Image {
                height: 10,
                width: 10,
                step: 30,
                encoding: "rgb8".into(),
                data: (0..300u32).map(|k| ((k + i) % 7) as u8).collect(),
                ..Default::default()
            })
            .collect();
        for (i, img) in images.iter().enumerate() {
            w.write(&topic, 1_000 + i as u64, img).unwrap();
        }
        w.finish().unwrap();
        let file = dir.join("b_0.mcap");
        let bytes = std::fs::read(&file).unwrap();
        // The chunk record's compression string is in the file: make sure we wrote what we test.
        let name: &[u8] = match compression {
            ChunkCompression::Lz4 => b"lz4",
            ChunkCompression::Zstd => b"zstd",
            ChunkCompression::None => b"",
        };
        if !name.is_empty() {
            assert!(
                bytes.windows(name.len()).any(|w| w == name),
                "{compression:?}"
            );
        }
        let bag = Bag::open(&file).unwrap();
        let read: Vec<Image> = bag
            .typed::<Image>("/img")
            .unwrap()
            .map(|m| m.unwrap().message)
            .collect();
        assert_eq!(read, images, "{compression:?}");
    }
}

#[test]
fn fixture_script_still_writes_these_bags() {
    let python = require_test_python();
    let tmp = tempfile::tempdir().unwrap();
    let script = workspace_root().join("tests/python/make_bag_fixtures.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (name, storage) in [
        ("rosbags_mcap", StorageKind::Mcap),
        ("rosbags_zstd", StorageKind::Mcap),
        ("rosbags_db3", StorageKind::Sqlite3),
    ] {
        check_fixture_bag(&tmp.path().join(name), storage);
        let fresh = Bag::open(tmp.path().join(name)).unwrap();
        let committed = Bag::open(fixtures_dir().join("bags").join(name)).unwrap();
        let a: Vec<_> = fresh.messages().map(|m| m.unwrap().data).collect();
        let b: Vec<_> = committed.messages().map(|m| m.unwrap().data).collect();
        assert_eq!(
            a, b,
            "{name}: the committed fixture differs from what the script writes"
        );
    }
}
