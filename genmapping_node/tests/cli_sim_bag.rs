//! `genmapping sim --bag` end to end: the built binary writes a dataset and a bag of the same
//! drive, and `genmapping bag-info` reports it.

use std::path::Path;
use std::process::Command;

use genmapping::bag::Bag;
use genmapping::sim::Dataset;

fn genmapping() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_genmapping"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    c
}

#[test]
fn sim_writes_a_bag_of_the_same_drive() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, bag) = (tmp.path().join("data"), tmp.path().join("bag"));
    let out = genmapping()
        .args([
            "sim",
            "--rig",
            "params/rigs/nuscenes.yaml",
            "--world",
            "procedural",
        ])
        .args([
            "--seed",
            "4",
            "--frames",
            "2",
            "--image-size",
            "160x90",
            "--compressed",
        ])
        .arg("--out")
        .arg(&data)
        .arg("--bag")
        .arg(&bag)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!tmp.path().join("bag.partial").exists());
    let ds = Dataset::open(&data).unwrap();
    assert_eq!(ds.len(), 2);
    let b = Bag::open(&bag).unwrap();
    assert_eq!(b.topics().len(), 6 * 2 + 5);
    let jpeg = b.topic("/cam_back/image_raw/compressed").unwrap();
    assert_eq!(jpeg.message_count, 2);
    assert_eq!(b.topic("/tf_static").unwrap().message_count, 1);
    // The GT in the bag is the dataset's GT.
    let grids: Vec<_> = b
        .typed::<genmapping_msgs::nav_msgs::OccupancyGrid>("/ground_truth/semantic")
        .unwrap()
        .map(|m| m.unwrap().message)
        .collect();
    for (k, g) in grids.iter().enumerate() {
        let frame = ds.frame(k).unwrap();
        let cells: Vec<u8> = g.data.iter().map(|&c| c as u8).collect();
        assert_eq!(cells, frame.gt, "frame {k}");
    }
    let info = genmapping().arg("bag-info").arg(&bag).output().unwrap();
    assert!(info.status.success());
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("/ground_truth/elements"), "{text}");
    assert!(text.contains("sensor_msgs/msg/CompressedImage"), "{text}");
}

#[test]
fn compressed_without_a_bag_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = genmapping()
        .args([
            "sim",
            "--rig",
            "params/rigs/nuscenes.yaml",
            "--frames",
            "1",
            "--compressed",
        ])
        .arg("--out")
        .arg(tmp.path().join("d"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--bag"));
}
