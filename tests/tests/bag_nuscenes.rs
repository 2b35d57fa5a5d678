//! A bag converted from real nuScenes frames (`genmapping nuscenes --bag`, four key frames of
//! scene-0523 in `genmapping_node/tests/data`) read back by the independent `rosbags`
//! package: every topic a vehicle records plus the ground truth, with the source's own JPEG
//! bytes, calibration and stamps.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use tests::{read_bag_with_rosbags, workspace_root};

fn stamp_ns(header: &Value) -> i64 {
    header["stamp"]["sec"].as_i64().unwrap() * 1_000_000_000
        + header["stamp"]["nanosec"].as_i64().unwrap()
}

/// The committed nuScenes frames.
fn data() -> PathBuf {
    workspace_root().join("genmapping_node/tests/data/nuscenes-scene-0523")
}

/// Converts scene-0523 into a dataset and a bag under `dir`; returns the bag.
fn converted_bag(dir: &Path) -> PathBuf {
    let (out, bag) = (dir.join("ds"), dir.join("bag"));
    let done = genmapping::real::nuscenes::convert(
        &data(),
        "v1.0-trainval",
        &["scene-0523".to_string()],
        &out,
        Some(&bag),
        |_, _, _| {},
    )
    .unwrap();
    assert_eq!(done.len(), 1);
    assert_eq!(done[0].frames, 4);
    bag
}

/// Every topic a vehicle records, and the ground truth, with its type and count.
fn check_topics(v: &Value) {
    let topics: BTreeMap<&str, (&str, u64)> = v["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["name"].as_str().unwrap(),
                (t["type"].as_str().unwrap(), t["count"].as_u64().unwrap()),
            )
        })
        .collect();
    for cam in genmapping::real::nuscenes::CAMERAS {
        let cam = cam.to_lowercase();
        assert_eq!(
            topics[format!("/{cam}/image_raw/compressed").as_str()],
            ("sensor_msgs/msg/CompressedImage", 4)
        );
        assert_eq!(
            topics[format!("/{cam}/camera_info").as_str()],
            ("sensor_msgs/msg/CameraInfo", 4)
        );
    }
    assert_eq!(topics["/tf_static"], ("tf2_msgs/msg/TFMessage", 1));
    assert_eq!(topics["/gps/fix"], ("sensor_msgs/msg/NavSatFix", 4));
    assert_eq!(
        topics["/ground_truth/semantic"],
        ("nav_msgs/msg/OccupancyGrid", 4)
    );
    assert_eq!(
        topics["/ground_truth/elements"],
        ("genmapping_msgs/msg/MapElementArray", 4)
    );
    // One map → base_link per distinct camera stamp: six per frame here.
    assert_eq!(topics["/tf"].1, 24);
}

/// The nuScenes table `name`, as JSON.
fn table(name: &str) -> Value {
    let p = data().join("v1.0-trainval").join(format!("{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The calibrated sensors' camera intrinsics, row-major (six cameras).
fn table_intrinsics() -> Vec<Vec<f64>> {
    let intrinsics: Vec<Vec<f64>> = table("calibrated_sensor")
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| {
            let rows = c["camera_intrinsic"].as_array()?;
            (rows.len() == 3).then(|| {
                rows.iter()
                    .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
                    .collect()
            })
        })
        .collect();
    assert_eq!(intrinsics.len(), 6);
    intrinsics
}

/// A compressed image at its own capture stamp, with the JPEG file's bytes.
fn check_image(value: &Value, log: u64, topic: &str, by_file: &BTreeMap<i64, &Value>) {
    let stamp = stamp_ns(&value["header"]);
    assert_eq!(log as i64, stamp);
    let sd = by_file[&stamp];
    let file = std::fs::read(data().join(sd["filename"].as_str().unwrap())).unwrap();
    let bytes: Vec<u8> = value["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_u64().unwrap() as u8)
        .collect();
    assert_eq!(bytes, file, "{topic} at {stamp}");
    assert_eq!(value["format"], "jpeg");
}

/// A camera_info of the full image size whose K is one of the tables' intrinsics.
fn check_camera_info(value: &Value, topic: &str, intrinsics: &[Vec<f64>]) {
    assert_eq!(
        (value["width"].as_u64(), value["height"].as_u64()),
        (Some(1600), Some(900))
    );
    // K is the table's camera_intrinsic of that camera, row-major.
    let k: Vec<f64> = value["k"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        intrinsics.iter().any(|t| t == &k),
        "{topic}: K {k:?} is none of the tables' intrinsics"
    );
}

/// The semantic ground truth: the grid's size, and boundary its only labelled class.
fn check_semantic_grid(value: &Value) {
    assert_eq!(value["info"]["width"], 400);
    assert_eq!(value["info"]["height"], 200);
    let cells = value["data"].as_array().unwrap();
    let boundary = cells.iter().filter(|c| c.as_i64() == Some(3)).count();
    assert!(boundary > 500, "{boundary} boundary cells");
    assert!(
        cells.iter().all(|c| matches!(c.as_i64(), Some(-1 | 0 | 3))),
        "boundary is the only class this scene labels"
    );
}

#[test]
fn rosbags_reads_a_converted_nuscenes_bag_with_the_source_bytes_and_stamps() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = converted_bag(tmp.path());
    let v = read_bag_with_rosbags(&bag);
    check_topics(&v);

    // The tables, to compare with.
    let sample_data = table("sample_data");
    let by_file: BTreeMap<i64, &Value> = sample_data
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d["fileformat"] == "jpg")
        .map(|d| (d["timestamp"].as_i64().unwrap() * 1000, d))
        .collect();
    let intrinsics = table_intrinsics();
    let mut infos = 0;
    let messages = v["messages"].as_array().unwrap();
    let mut images = 0;
    let mut last_log = 0u64;
    for m in messages {
        let log = m["log_time"].as_u64().unwrap();
        assert!(log >= last_log, "log times in order");
        last_log = log;
        let value = &m["value"];
        let topic = m["topic"].as_str().unwrap();
        if topic.ends_with("/image_raw/compressed") {
            check_image(value, log, topic, &by_file);
            images += 1;
        } else if topic.ends_with("/camera_info") {
            check_camera_info(value, topic, &intrinsics);
            infos += 1;
        } else if topic == "/ground_truth/semantic" {
            check_semantic_grid(value);
        } else if topic == "/tf" {
            let t = &value["transforms"][0];
            assert_eq!(t["header"]["frame_id"], "map");
            assert_eq!(t["child_frame_id"], "base_link");
        } else if topic == "/gps/fix" {
            // Boston Seaport.
            assert!((value["latitude"].as_f64().unwrap() - 42.35).abs() < 0.05);
            assert!((value["longitude"].as_f64().unwrap() + 71.05).abs() < 0.05);
        }
    }
    assert_eq!((images, infos), (24, 24));
}
