//! Our MCAP files checked by the `mcap` Python package (the format's reference reader): all
//! CRCs valid, profile `ros2`, one `ros2msg` schema per type holding the full definition,
//! `cdr` channels with rosbag2's metadata keys, chunk compression as asked, and statistics that
//! match what was written.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use genmapping::bag::{
    BagWriter, ChunkCompression, Qos, WriterOptions, message_definition, type_description_hash,
};
use genmapping_msgs::RosMessage;
use genmapping_msgs::genmapping::MapElementArray;
use genmapping_msgs::sensor_msgs::Image;
use genmapping_msgs::tf2_msgs::TFMessage;
use serde_json::Value;
use tests::{require_test_python, workspace_root};

/// Writes a bag into `dir` with the given chunking: 12 images and TF messages, one static TF,
/// and map elements every fourth frame.
fn write_sample_bag(dir: &Path, compression: ChunkCompression, chunk_size: Option<u64>) {
    let mut w = BagWriter::create_with(
        dir,
        WriterOptions {
            compression,
            chunk_size,
        },
    )
    .unwrap();
    let img = w.add_topic::<Image>("/cam/image_raw", Qos::SENSOR).unwrap();
    let tf = w
        .add_topic::<TFMessage>("/tf", Qos::RELIABLE_VOLATILE)
        .unwrap();
    let tfs = w
        .add_topic::<TFMessage>("/tf_static", Qos::LATCHED)
        .unwrap();
    let el = w
        .add_topic::<MapElementArray>("/map/elements", Qos::LATCHED)
        .unwrap();
    w.write(&tfs, 10, &TFMessage::default()).unwrap();
    for i in 0..12u64 {
        let image = Image {
            height: 4,
            width: 100,
            step: 300,
            encoding: "rgb8".into(),
            data: (0..1200u64).map(|k| ((k * i) % 251) as u8).collect(),
            ..Default::default()
        };
        w.write(&img, 100 + i * 10, &image).unwrap();
        w.write(&tf, 101 + i * 10, &TFMessage::default()).unwrap();
        if i % 4 == 0 {
            w.write(&el, 102 + i * 10, &MapElementArray::default())
                .unwrap();
        }
    }
    w.finish().unwrap();
}

/// What `check_mcap.py` reports on `file`; fails (naming `ctx`) if any CRC or record is bad.
fn check_mcap(python: &Path, file: &Path, ctx: &str) -> Value {
    let out = Command::new(python)
        .arg(workspace_root().join("tests/python/check_mcap.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{ctx}: check_mcap.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Profile `ros2` and the chunk compressions wanted.
fn check_profile_and_compression(got: &Value, want: &[&str], ctx: &str) {
    assert_eq!(got["profile"], "ros2", "{ctx}");
    let compressions: Vec<&str> = got["chunk_compressions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(compressions, want, "{ctx}");
}

/// One `ros2msg` schema per type, holding its full definition; returns the names by id.
fn check_schemas(got: &Value, ctx: &str) -> BTreeMap<u64, String> {
    let schemas = got["schemas"].as_array().unwrap();
    assert_eq!(schemas.len(), 3, "{ctx}: one schema per type");
    let mut schema_names = BTreeMap::new();
    for s in schemas {
        let name = s["name"].as_str().unwrap();
        assert_eq!(s["encoding"], "ros2msg", "{ctx}");
        assert_eq!(
            s["data"].as_str(),
            message_definition(name),
            "{ctx}: {name}"
        );
        schema_names.insert(s["id"].as_u64().unwrap(), name.to_owned());
    }
    schema_names
}

/// Each channel: `cdr`, its schema, rosbag2's metadata keys with the type hash and QoS, and
/// the number of messages written.
fn check_channels(got: &Value, schema_names: &BTreeMap<u64, String>, ctx: &str) {
    let expected = [
        (
            "/cam/image_raw",
            Image::TYPE_NAME,
            12,
            "best_effort",
            "volatile",
        ),
        ("/tf", TFMessage::TYPE_NAME, 12, "reliable", "volatile"),
        (
            "/tf_static",
            TFMessage::TYPE_NAME,
            1,
            "reliable",
            "transient_local",
        ),
        (
            "/map/elements",
            MapElementArray::TYPE_NAME,
            3,
            "reliable",
            "transient_local",
        ),
    ];
    let channels = got["channels"].as_array().unwrap();
    assert_eq!(channels.len(), expected.len(), "{ctx}");
    for (topic, ty, count, reliability, durability) in expected {
        let c = channels.iter().find(|c| c["topic"] == topic).unwrap();
        assert_eq!(c["message_encoding"], "cdr", "{ctx}");
        assert_eq!(
            schema_names[&c["schema_id"].as_u64().unwrap()],
            ty,
            "{ctx}: {topic}"
        );
        let meta = c["metadata"].as_object().unwrap();
        let keys: Vec<&str> = meta.keys().map(String::as_str).collect();
        assert_eq!(keys, ["offered_qos_profiles", "topic_type_hash"], "{ctx}");
        assert_eq!(
            meta["topic_type_hash"].as_str(),
            type_description_hash(ty),
            "{ctx}"
        );
        let qos = meta["offered_qos_profiles"].as_str().unwrap();
        assert!(
            qos.starts_with("- history: unknown\n  depth: 0\n"),
            "{ctx}: {qos}"
        );
        assert!(
            qos.contains(&format!("\n  reliability: {reliability}\n")),
            "{ctx}: {qos}"
        );
        assert!(
            qos.contains(&format!("\n  durability: {durability}\n")),
            "{ctx}: {qos}"
        );
        let id = c["id"].as_u64().unwrap().to_string();
        assert_eq!(
            got["messages_per_channel"][&id].as_u64(),
            Some(count),
            "{ctx}: {topic}"
        );
    }
}

/// The statistics record matches what was written (and small chunks make many chunks).
fn check_statistics(got: &Value, chunk_size: Option<u64>, ctx: &str) {
    let stats = &got["statistics"];
    assert_eq!(stats["message_count"], 28, "{ctx}");
    assert_eq!(stats["channel_count"], 4, "{ctx}");
    assert_eq!(stats["schema_count"], 3, "{ctx}");
    assert_eq!(stats["message_start_time"], 10, "{ctx}");
    assert_eq!(stats["message_end_time"], 211, "{ctx}");
    if chunk_size == Some(2048) {
        assert!(
            stats["chunk_count"].as_u64().unwrap() > 3,
            "{ctx}: small chunks wanted"
        );
    }
}

#[test]
fn mcap_python_reads_our_files_with_valid_crcs_and_rosbag2_layout() {
    let python = require_test_python();
    for (compression, chunk_size, want) in [
        (ChunkCompression::Zstd, Some(768 * 1024), vec!["zstd"]),
        (ChunkCompression::Lz4, Some(2048), vec!["lz4"]),
        (ChunkCompression::None, Some(2048), vec![""]),
        (ChunkCompression::None, None, vec![]),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("m");
        write_sample_bag(&dir, compression, chunk_size);
        let ctx = format!("{compression:?}/{chunk_size:?}");
        let got = check_mcap(&python, &dir.join("m_0.mcap"), &ctx);
        check_profile_and_compression(&got, &want, &ctx);
        let schema_names = check_schemas(&got, &ctx);
        check_channels(&got, &schema_names, &ctx);
        check_statistics(&got, chunk_size, &ctx);
    }
}
