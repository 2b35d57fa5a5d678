//! A drive written by the simulator's bag writer (what `genmapping sim --bag` does) is read
//! back by the independent `rosbags` package with every topic, type, count and value right.

use std::collections::BTreeMap;
use std::path::Path;

use genmapping::bag::{Bag, type_description_hash};
use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::sim::bag_out::ImageFormat;
use genmapping::sim::{SimBagWriter, SimFrame, Simulator, procedural};
use genmapping_msgs::RosMessage;
use genmapping_msgs::genmapping::MapElementArray;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;
use serde_json::Value;
use tests::{json_same, read_bag_with_rosbags, workspace_root};

const FRAMES: usize = 3;

fn frames() -> (Rig, Vec<SimFrame>) {
    let rig = Rig::load(&workspace_root().join("params/rigs/nuscenes.yaml")).unwrap();
    let rig = rig.resized(&[(160, 90); 6]).unwrap();
    let world = procedural::generate(5, 60.0);
    let sim = Simulator::new(world, &rig, BevGrid::default(), 0.5, 5, None);
    let frames = (0..FRAMES).map(|k| sim.frame(k)).collect();
    (rig, frames)
}

fn write(dir: &Path, rig: &Rig, frames: &[SimFrame], format: ImageFormat) {
    let mut w = SimBagWriter::create(dir, rig, format).unwrap();
    for f in frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
}

/// Every message of our bag decoded by our reader into its Rust type, as JSON, in log order.
fn read_with_ours(dir: &Path) -> Vec<(String, u64, Value)> {
    let bag = Bag::open(dir).unwrap();
    let types: BTreeMap<String, String> = bag
        .topics()
        .iter()
        .map(|t| (t.name.clone(), t.type_name.clone()))
        .collect();
    bag.messages()
        .map(|m| {
            let m = m.unwrap();
            let ty = types[&*m.topic].as_str();
            let value = match ty {
                "sensor_msgs/msg/Image" => serde_json::to_value(m.decode::<Image>().unwrap()),
                "sensor_msgs/msg/CompressedImage" => {
                    serde_json::to_value(m.decode::<CompressedImage>().unwrap())
                }
                "sensor_msgs/msg/CameraInfo" => {
                    serde_json::to_value(m.decode::<CameraInfo>().unwrap())
                }
                "tf2_msgs/msg/TFMessage" => serde_json::to_value(m.decode::<TFMessage>().unwrap()),
                "sensor_msgs/msg/NavSatFix" => {
                    serde_json::to_value(m.decode::<NavSatFix>().unwrap())
                }
                "nav_msgs/msg/OccupancyGrid" => {
                    serde_json::to_value(m.decode::<OccupancyGrid>().unwrap())
                }
                "genmapping_msgs/msg/MapElementArray" => {
                    serde_json::to_value(m.decode::<MapElementArray>().unwrap())
                }
                other => panic!("unexpected type {other} on {}", m.topic),
            }
            .unwrap();
            (m.topic.to_string(), m.log_time_ns, value)
        })
        .collect()
}

/// The topics, types, counts and QoS a recording of `rig` would have.
fn expected_topics(rig: &Rig) -> Vec<(String, &'static str, u64, &'static str)> {
    let mut want: Vec<(String, &str, u64, &str)> = Vec::new();
    for cam in &rig.cameras {
        let name = cam.model.name.to_lowercase();
        want.push((
            format!("/{name}/image_raw"),
            Image::TYPE_NAME,
            3,
            "best_effort volatile",
        ));
        want.push((
            format!("/{name}/camera_info"),
            CameraInfo::TYPE_NAME,
            3,
            "best_effort volatile",
        ));
    }
    want.push((
        "/tf_static".into(),
        TFMessage::TYPE_NAME,
        1,
        "reliable transient_local",
    ));
    want.push(("/tf".into(), TFMessage::TYPE_NAME, 3, "reliable volatile"));
    want.push((
        "/gps/fix".into(),
        NavSatFix::TYPE_NAME,
        3,
        "best_effort volatile",
    ));
    want.push((
        "/ground_truth/semantic".into(),
        OccupancyGrid::TYPE_NAME,
        3,
        "reliable transient_local",
    ));
    want.push((
        "/ground_truth/elements".into(),
        MapElementArray::TYPE_NAME,
        3,
        "reliable transient_local",
    ));
    want
}

/// Topics, types, counts, hashes and QoS as rosbags reads them are [`expected_topics`].
fn check_topics(got: &Value, rig: &Rig) {
    let want = expected_topics(rig);
    let topics = got["topics"].as_array().unwrap();
    assert_eq!(topics.len(), want.len());
    for (name, ty, count, qos) in &want {
        let t = topics
            .iter()
            .find(|t| t["name"] == name.as_str())
            .unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(t["type"], *ty, "{name}");
        assert_eq!(t["count"], *count, "{name}");
        assert_eq!(t["digest"], type_description_hash(ty).unwrap(), "{name}");
        let q = &t["qos"][0];
        let q = format!(
            "{} {}",
            q["reliability"].as_str().unwrap(),
            q["durability"].as_str().unwrap()
        );
        assert_eq!(q, *qos, "{name}");
    }
}

/// rosbags' decoding of the bag at `dir` equals ours, message by message.
fn check_decoding_matches_ours(messages: &[Value], dir: &Path) {
    let ours = read_with_ours(dir);
    assert_eq!(messages.len(), ours.len());
    assert_eq!(ours.len(), 1 + FRAMES * (2 * 6 + 4));
    let mut errors = Vec::new();
    for (k, ((topic, log, value), m)) in ours.iter().zip(messages).enumerate() {
        assert_eq!(m["topic"], topic.as_str(), "message {k}");
        assert_eq!(m["log_time"].as_u64(), Some(*log), "message {k}");
        json_same(value, &m["value"], &format!("#{k} {topic}"), &mut errors);
    }
    assert!(
        errors.is_empty(),
        "{} differences:\n{}",
        errors.len(),
        errors.join("\n")
    );
}

/// The values of the messages on topic `name`, in order.
fn values_on<'a>(messages: &'a [Value], name: &str) -> Vec<&'a Value> {
    messages
        .iter()
        .filter(|m| m["topic"] == name)
        .map(|m| &m["value"])
        .collect()
}

/// The values are the frames' own: images, ground truth, GPS, pose and element counts.
fn check_frame_values(messages: &[Value], frames: &[SimFrame]) {
    let front = &values_on(messages, "/cam_front/image_raw");
    let gt = &values_on(messages, "/ground_truth/semantic");
    let gps = &values_on(messages, "/gps/fix");
    let tf = &values_on(messages, "/tf");
    let els = &values_on(messages, "/ground_truth/elements");
    for (k, f) in frames.iter().enumerate() {
        let img = &f.images[1];
        assert_eq!(img.name, "CAM_FRONT");
        let data: Vec<u8> = front[k]["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u8)
            .collect();
        assert_eq!(data, img.rgb, "frame {k} image");
        assert_eq!(front[k]["encoding"], "rgb8");
        assert_eq!(front[k]["header"]["frame_id"], "cam_front_optical_frame");
        let cells: Vec<u8> = gt[k]["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap() as u8)
            .collect();
        assert_eq!(cells, f.gt, "frame {k} GT grid");
        assert_eq!(gt[k]["info"]["width"], 400);
        assert_eq!(gt[k]["info"]["height"], 200);
        assert_eq!(
            gt[k]["info"]["origin"]["position"]["x"].as_f64(),
            Some(-30.0)
        );
        assert_eq!(
            gt[k]["info"]["origin"]["position"]["y"].as_f64(),
            Some(-15.0)
        );
        assert_eq!(gps[k]["latitude"].as_f64(), Some(f.gps.lat));
        assert_eq!(gps[k]["longitude"].as_f64(), Some(f.gps.lon));
        let t = &tf[k]["transforms"][0];
        assert_eq!(t["header"]["frame_id"], "map");
        assert_eq!(t["child_frame_id"], "base_link");
        assert_eq!(t["transform"]["translation"]["x"].as_f64(), Some(f.pose.x));
        let qz = t["transform"]["rotation"]["z"].as_f64().unwrap();
        let qw = t["transform"]["rotation"]["w"].as_f64().unwrap();
        assert!((2.0 * qz.atan2(qw) - f.pose.yaw).abs() < 1e-9);
        assert_eq!(
            els[k]["elements"].as_array().unwrap().len(),
            f.elements.len()
        );
    }
}

/// Static transforms: one per camera, base_link → its optical frame, equal to the rig.
fn check_static_transforms(messages: &[Value], rig: &Rig) {
    let stat = &values_on(messages, "/tf_static")[0]["transforms"];
    assert_eq!(stat.as_array().unwrap().len(), 6);
    for (t, cam) in stat.as_array().unwrap().iter().zip(&rig.cameras) {
        assert_eq!(t["header"]["frame_id"], "base_link");
        assert_eq!(t["child_frame_id"], cam.model.frame_id.as_str());
        let x = cam.base_link_from_camera.translation.vector.x;
        assert_eq!(t["transform"]["translation"]["x"].as_f64(), Some(x));
    }
}

#[test]
fn rosbags_reads_a_simulated_drive_with_every_value_right() {
    let (rig, frames) = frames();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("drive");
    write(&dir, &rig, &frames, ImageFormat::Raw);
    let got = read_bag_with_rosbags(&dir);
    check_topics(&got, &rig);
    let messages = got["messages"].as_array().unwrap();
    check_decoding_matches_ours(messages, &dir);
    check_frame_values(messages, &frames);
    check_static_transforms(messages, &rig);
}

#[test]
fn compressed_drive_has_jpeg_images_that_decode_to_the_frames() {
    let (rig, frames) = frames();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("drive_jpeg");
    write(&dir, &rig, &frames, ImageFormat::Jpeg);
    let got = read_bag_with_rosbags(&dir);
    let topics = got["topics"].as_array().unwrap();
    let t = topics
        .iter()
        .find(|t| t["name"] == "/cam_front/image_raw/compressed")
        .expect("compressed topic");
    assert_eq!(t["type"], CompressedImage::TYPE_NAME);
    assert_eq!(t["count"], FRAMES as u64);
    assert!(!topics.iter().any(|t| t["name"] == "/cam_front/image_raw"));
    let jpegs: Vec<&Value> = got["messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["topic"] == "/cam_front/image_raw/compressed")
        .collect();
    for (k, (m, f)) in jpegs.iter().zip(&frames).enumerate() {
        let bytes: Vec<u8> = m["value"]["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u8)
            .collect();
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        assert_eq!((img.width(), img.height()), (160, 90));
        let want = &f.images[1].rgb;
        let mae: f64 = img
            .as_raw()
            .iter()
            .zip(want)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / want.len() as f64;
        assert!(
            mae < 6.0,
            "frame {k}: JPEG differs from the render by {mae:.2} on average"
        );
    }
}
