//! A bag written by `genmapping::bag::BagWriter` is read by the independent `rosbags` package
//! (`AnyReader`, types from the bag's own schemas): every topic, type, count, QoS, hash and
//! message value must come back as written. `metadata.yaml` is checked as plain YAML.

use std::path::Path;

use genmapping::bag::{BagWriter, Qos, type_description_hash};
use genmapping_msgs::RosMessage;
use genmapping_msgs::builtin_interfaces::{Duration, Time};
use genmapping_msgs::genmapping::{MapElement, MapElementArray};
use genmapping_msgs::geometry_msgs::{
    Point, Pose, Quaternion, Transform, TransformStamped, Vector3,
};
use genmapping_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use genmapping_msgs::sensor_msgs::{CameraInfo, Image, NavSatFix, NavSatStatus, RegionOfInterest};
use genmapping_msgs::std_msgs::{ColorRGBA, Header};
use genmapping_msgs::tf2_msgs::TFMessage;
use genmapping_msgs::visualization_msgs::{Marker, MarkerArray};
use serde::Serialize;
use serde_json::Value;
use tests::{json_same, read_bag_with_rosbags};

fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.to_owned(),
    }
}

fn tf(sec: i32, parent: &str, child: &str, x: f64) -> TransformStamped {
    TransformStamped {
        header: header(sec, 250, parent),
        child_frame_id: child.to_owned(),
        transform: Transform {
            translation: Vector3 {
                x,
                y: -1.25,
                z: 1.5,
            },
            rotation: Quaternion {
                x: 0.5,
                y: -0.5,
                z: 0.5,
                w: -0.5,
            },
        },
    }
}

fn image(i: u32) -> Image {
    Image {
        header: header(10 + i as i32, 7 * i, "cam_front_optical"),
        height: 5,
        width: 7,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 21,
        data: (0..105u32)
            .map(|k| ((k * 13 + i * 31) % 256) as u8)
            .collect(),
    }
}

fn camera_info(i: u32) -> CameraInfo {
    CameraInfo {
        header: header(10 + i as i32, 0, "cam_front_optical"),
        height: 900,
        width: 1600,
        distortion_model: "plumb_bob".into(),
        d: vec![-0.1, 0.01, 0.001, -0.0005, 0.0],
        k: [1266.4, 0.0, 816.3, 0.0, 1266.4, 491.5, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            1266.4, 0.0, 816.3, 0.0, 0.0, 1266.4, 491.5, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 1,
        binning_y: 2,
        roi: RegionOfInterest {
            x_offset: 3,
            y_offset: 4,
            height: 5,
            width: 6,
            do_rectify: true,
        },
    }
}

fn fix(i: u32) -> NavSatFix {
    NavSatFix {
        header: header(10 + i as i32, 1, "gps"),
        status: NavSatStatus {
            status: 1,
            service: 5,
        },
        latitude: 60.1699 + f64::from(i) * 1e-5,
        longitude: 24.9384,
        altitude: -3.75,
        position_covariance: [0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0],
        position_covariance_type: 2,
    }
}

fn grid(i: u32) -> OccupancyGrid {
    OccupancyGrid {
        header: header(10 + i as i32, 0, "base_link"),
        info: MapMetaData {
            map_load_time: Time { sec: 9, nanosec: 8 },
            resolution: 0.15,
            width: 8,
            height: 4,
            origin: Pose {
                position: Point {
                    x: -30.0,
                    y: -15.0,
                    z: 0.0,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        },
        data: (0..32i32)
            .map(|k| {
                if k % 5 == 0 {
                    -1
                } else {
                    ((k * 7 + i as i32) % 101) as i8
                }
            })
            .collect(),
    }
}

fn markers(i: u32) -> MarkerArray {
    let marker = |id: i32, action: i32| Marker {
        header: header(10 + i as i32, 0, "base_link"),
        ns: "divider".into(),
        id,
        r#type: Marker::LINE_STRIP,
        action,
        pose: Pose {
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
            ..Default::default()
        },
        scale: Vector3 {
            x: 0.2,
            y: 0.0,
            z: 0.0,
        },
        color: ColorRGBA {
            r: 1.0,
            g: 0.5,
            b: 0.25,
            a: 0.75,
        },
        lifetime: Duration {
            sec: 1,
            nanosec: 500,
        },
        frame_locked: true,
        points: vec![
            Point {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            Point {
                x: 3.5,
                y: -2.0,
                z: 0.1,
            },
        ],
        colors: vec![ColorRGBA {
            r: 0.1,
            g: 0.2,
            b: 0.3,
            a: 1.0,
        }],
        text: format!("élément {id}"),
        ..Default::default()
    };
    MarkerArray {
        markers: vec![marker(i as i32, Marker::ADD), marker(100, Marker::DELETE)],
    }
}

fn elements(i: u32) -> MapElementArray {
    MapElementArray {
        header: header(10 + i as i32, 3, "base_link"),
        elements: vec![
            MapElement {
                class_id: MapElement::DIVIDER,
                id: 7 + i,
                confidence: 0.875,
                closed: false,
                points: vec![
                    Point {
                        x: -10.0,
                        y: 1.5,
                        z: 0.0,
                    },
                    Point {
                        x: 12.25,
                        y: 1.75,
                        z: 0.0,
                    },
                ],
            },
            MapElement {
                class_id: MapElement::PED_CROSSING,
                id: 9,
                confidence: 0.3,
                closed: true,
                points: (0..4)
                    .map(|k| Point {
                        x: f64::from(k),
                        y: f64::from(k * k),
                        z: 0.0,
                    })
                    .collect(),
            },
        ],
    }
}

/// What was written: topic, log time, message as serde JSON (the field names of the .msg).
struct Written {
    topic: &'static str,
    log_time: u64,
    value: Value,
}

fn written<T: Serialize>(topic: &'static str, log_time: u64, msg: &T) -> Written {
    Written {
        topic,
        log_time,
        value: serde_json::to_value(msg).unwrap(),
    }
}

fn write_bag(dir: &Path) -> Vec<Written> {
    let mut w = BagWriter::create(dir).unwrap();
    let images = w
        .add_topic::<Image>("/cam_front/image_raw", Qos::SENSOR)
        .unwrap();
    let infos = w
        .add_topic::<CameraInfo>("/cam_front/camera_info", Qos::SENSOR)
        .unwrap();
    let tf_static = w
        .add_topic::<TFMessage>("/tf_static", Qos::default_for_topic("/tf_static"))
        .unwrap();
    let tf_dyn = w
        .add_topic::<TFMessage>("/tf", Qos::default_for_topic("/tf"))
        .unwrap();
    let gps = w.add_topic::<NavSatFix>("/gps/fix", Qos::SENSOR).unwrap();
    let div = w
        .add_topic::<OccupancyGrid>("/genmapping_node/map/divider", Qos::LATCHED)
        .unwrap();
    let mk = w
        .add_topic::<MarkerArray>("/genmapping_node/map/markers", Qos::LATCHED)
        .unwrap();
    let el = w
        .add_topic::<MapElementArray>("/genmapping_node/map/elements", Qos::LATCHED)
        .unwrap();
    let mut out = Vec::new();
    let t0 = 1_700_000_000_000_000_000u64;
    let statics = TFMessage {
        transforms: vec![
            tf(0, "base_link", "cam_front_optical", 1.7),
            tf(0, "base_link", "gps", -0.5),
        ],
    };
    w.write(&tf_static, t0, &statics).unwrap();
    out.push(written("/tf_static", t0, &statics));
    for i in 0..3u32 {
        let t = t0 + 1_000_000 + u64::from(i) * 100_000_000;
        let (img, info) = (image(i), camera_info(i));
        w.write(&images, t, &img).unwrap();
        out.push(written("/cam_front/image_raw", t, &img));
        w.write(&infos, t + 1000, &info).unwrap();
        out.push(written("/cam_front/camera_info", t + 1000, &info));
        let dynamic = TFMessage {
            transforms: vec![tf(10 + i as i32, "map", "base_link", f64::from(i) * 0.75)],
        };
        w.write(&tf_dyn, t + 2000, &dynamic).unwrap();
        out.push(written("/tf", t + 2000, &dynamic));
        if i < 2 {
            let (f, g, m, e) = (fix(i), grid(i), markers(i), elements(i));
            w.write(&gps, t + 3000, &f).unwrap();
            out.push(written("/gps/fix", t + 3000, &f));
            w.write(&div, t + 4000, &g).unwrap();
            out.push(written("/genmapping_node/map/divider", t + 4000, &g));
            w.write(&mk, t + 5000, &m).unwrap();
            out.push(written("/genmapping_node/map/markers", t + 5000, &m));
            w.write(&el, t + 6000, &e).unwrap();
            out.push(written("/genmapping_node/map/elements", t + 6000, &e));
        }
    }
    w.finish().unwrap();
    out
}

const TOPICS: [(&str, &str, u64, &str); 8] = [
    (
        "/cam_front/image_raw",
        Image::TYPE_NAME,
        3,
        "best_effort volatile",
    ),
    (
        "/cam_front/camera_info",
        CameraInfo::TYPE_NAME,
        3,
        "best_effort volatile",
    ),
    (
        "/tf_static",
        TFMessage::TYPE_NAME,
        1,
        "reliable transient_local",
    ),
    ("/tf", TFMessage::TYPE_NAME, 3, "reliable volatile"),
    ("/gps/fix", NavSatFix::TYPE_NAME, 2, "best_effort volatile"),
    (
        "/genmapping_node/map/divider",
        OccupancyGrid::TYPE_NAME,
        2,
        "reliable transient_local",
    ),
    (
        "/genmapping_node/map/markers",
        MarkerArray::TYPE_NAME,
        2,
        "reliable transient_local",
    ),
    (
        "/genmapping_node/map/elements",
        MapElementArray::TYPE_NAME,
        2,
        "reliable transient_local",
    ),
];

#[test]
fn rosbags_reads_every_topic_and_value_of_our_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("our_bag");
    let mut expected = write_bag(&dir);
    let got = read_bag_with_rosbags(&dir);

    let topics = got["topics"].as_array().unwrap();
    assert_eq!(topics.len(), TOPICS.len());
    for (name, ty, count, qos) in TOPICS {
        let t = topics
            .iter()
            .find(|t| t["name"] == name)
            .unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(t["type"], ty, "{name}");
        assert_eq!(t["count"], count, "{name}");
        assert_eq!(t["digest"], type_description_hash(ty).unwrap(), "{name}");
        let q = &t["qos"][0];
        assert_eq!(
            format!(
                "{} {}",
                q["reliability"].as_str().unwrap(),
                q["durability"].as_str().unwrap()
            ),
            qos,
            "{name}"
        );
        assert_eq!(t["qos"].as_array().unwrap().len(), 1, "{name}");
    }

    expected.sort_by_key(|w| w.log_time);
    let messages = got["messages"].as_array().unwrap();
    assert_eq!(messages.len(), expected.len());
    assert_eq!(messages.len(), 18);
    let mut errors = Vec::new();
    for (k, (w, m)) in expected.iter().zip(messages).enumerate() {
        assert_eq!(m["topic"], w.topic, "message {k}");
        assert_eq!(m["log_time"].as_u64(), Some(w.log_time), "message {k}");
        json_same(
            &w.value,
            &m["value"],
            &format!("#{k} {}", w.topic),
            &mut errors,
        );
    }
    assert!(
        errors.is_empty(),
        "{} differences:\n{}",
        errors.len(),
        errors.join("\n")
    );
}

#[test]
fn metadata_yaml_has_what_ros2_bag_expects() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("meta_bag");
    let written = write_bag(&dir);
    let text = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let info = &doc["rosbag2_bagfile_information"];
    let first = written.iter().map(|w| w.log_time).min().unwrap();
    let last = written.iter().map(|w| w.log_time).max().unwrap();
    assert_eq!(info["version"].as_u64(), Some(9));
    assert_eq!(info["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(info["duration"]["nanoseconds"].as_u64(), Some(last - first));
    assert_eq!(
        info["starting_time"]["nanoseconds_since_epoch"].as_u64(),
        Some(first)
    );
    assert_eq!(info["message_count"].as_u64(), Some(18));
    assert_eq!(info["compression_format"].as_str(), Some(""));
    assert_eq!(info["compression_mode"].as_str(), Some(""));
    assert_eq!(info["ros_distro"].as_str(), Some("jazzy"));
    let files: Vec<&str> = info["relative_file_paths"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(files, ["meta_bag_0.mcap"]);
    assert!(dir.join("meta_bag_0.mcap").is_file());
    let f = &info["files"][0];
    assert_eq!(f["path"].as_str(), Some("meta_bag_0.mcap"));
    assert_eq!(f["message_count"].as_u64(), Some(18));
    assert_eq!(
        f["starting_time"]["nanoseconds_since_epoch"].as_u64(),
        Some(first)
    );
    assert_eq!(f["duration"]["nanoseconds"].as_u64(), Some(last - first));
    let topics = info["topics_with_message_count"].as_sequence().unwrap();
    assert_eq!(topics.len(), TOPICS.len());
    for (name, ty, count, qos) in TOPICS {
        let t = topics
            .iter()
            .find(|t| t["topic_metadata"]["name"].as_str() == Some(name))
            .unwrap();
        let m = &t["topic_metadata"];
        assert_eq!(t["message_count"].as_u64(), Some(count), "{name}");
        assert_eq!(m["type"].as_str(), Some(ty), "{name}");
        assert_eq!(m["serialization_format"].as_str(), Some("cdr"), "{name}");
        assert_eq!(
            m["type_description_hash"].as_str(),
            type_description_hash(ty),
            "{name}"
        );
        let profiles = m["offered_qos_profiles"].as_sequence().unwrap();
        assert_eq!(profiles.len(), 1);
        let p = &profiles[0];
        let rd = format!(
            "{} {}",
            p["reliability"].as_str().unwrap(),
            p["durability"].as_str().unwrap()
        );
        assert_eq!(rd, qos, "{name}");
        for key in [
            "history",
            "depth",
            "deadline",
            "lifespan",
            "liveliness",
            "liveliness_lease_duration",
            "avoid_ros_namespace_conventions",
        ] {
            assert!(!p[key].is_null(), "{name}: QoS lacks {key}");
        }
        assert_eq!(p["deadline"]["sec"].as_u64(), Some(9_223_372_036));
    }
}

#[test]
fn the_comparison_sees_differences() {
    let mut errors = Vec::new();
    let a = serde_json::json!({"data": [1, 2, 3], "x": 0.15, "s": "a"});
    json_same(
        &a,
        &serde_json::json!({"data": [1, 2, 3], "x": 0.15000000596046448, "s": "a"}),
        "",
        &mut errors,
    );
    assert!(errors.is_empty(), "{errors:?}");
    json_same(
        &a,
        &serde_json::json!({"data": [1, 2, 4], "x": 0.16, "s": "b"}),
        "",
        &mut errors,
    );
    assert_eq!(errors.len(), 3, "{errors:?}");
}
