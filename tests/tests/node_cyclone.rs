//! Interop with a foreign DDS implementation, on loopback only: Eclipse Cyclone DDS (PyPI
//! `cyclonedds`, tests/python/cyclone_peer.py) publishes a simulated drive with ROS 2 type
//! names — images, camera_info, TF, GPS — and receives the node's grids and markers, which must
//! be what the pipeline computes offline from the same frames.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use genmapping::frontend::convert::grid_cells;
use genmapping_msgs::visualization_msgs::Marker;
use tests::node::{
    ChildProcess, node_args, node_params, offline_jobs, offline_outputs, pipeline, sim_bag,
    small_rig, weights_param,
};
use tests::{netns, require_test_python, workspace_root};

const FRAMES: usize = 3;

/// Cyclone DDS on loopback only.
const CYCLONE_CONFIG: &str = r#"<CycloneDDS><Domain id="any"><General>
<Interfaces><NetworkInterface name="lo"/></Interfaces>
<AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>"#;

#[test]
fn cyclone_dds_feeds_the_node_and_reads_its_maps() {
    if !netns::isolate(
        module_path!(),
        "cyclone_dds_feeds_the_node_and_reads_its_maps",
    ) {
        return;
    }
    let python = require_test_python();
    let tmp = tempfile::tempdir().unwrap();
    // 800×450 at most: Cyclone's Python serializer is slow.
    let rig = small_rig(400, 225);
    let bag = sim_bag(&tmp.path().join("drive"), &rig, FRAMES, 11);
    let weights = weights_param(tmp.path());
    let extra = ["-p", weights.as_str()];
    let params = node_params(&extra);
    let jobs = offline_jobs(&bag, &params);
    assert_eq!(jobs.len(), FRAMES);
    let offline = offline_outputs(&mut pipeline(&params), &jobs);

    let mut node = ChildProcess::start(
        "node",
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        &node_args(&extra),
        tmp.path(),
    );
    let out_json = tmp.path().join("cyclone.json");
    let peer = Command::new(&python)
        .arg(workspace_root().join("tests/python/cyclone_peer.py"))
        .arg(&bag)
        .arg(&out_json)
        .args(["--period", "2.0", "--wait", "150"])
        .env("CYCLONEDDS_URI", CYCLONE_CONFIG)
        .output()
        .expect("running the Cyclone DDS peer");
    node.assert_running();
    assert!(
        peer.status.success(),
        "cyclone peer {}:\n{}\n{}\nnode:\n{}",
        peer.status,
        String::from_utf8_lossy(&peer.stdout),
        String::from_utf8_lossy(&peer.stderr),
        node.log()
    );
    assert!(
        node.terminate(Duration::from_secs(20)),
        "node:\n{}",
        node.log()
    );

    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    let grids = got["grids"].as_array().expect("grids");
    assert!(!grids.is_empty());
    let last = offline.last().unwrap().stamp_ns;
    assert_eq!(grids.last().unwrap()["stamp_ns"].as_i64(), Some(last));
    for g in grids {
        let stamp = g["stamp_ns"].as_i64().unwrap();
        let want = offline
            .iter()
            .find(|o| o.stamp_ns == stamp)
            .unwrap_or_else(|| panic!("grid at {stamp} is not a sent frame"));
        assert_eq!(g["frame_id"], "base_link");
        assert_eq!(
            (g["width"].as_u64(), g["height"].as_u64()),
            (Some(400), Some(200))
        );
        let data: Vec<i8> = g["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap() as i8)
            .collect();
        let expect = grid_cells(want, 1);
        let differ = data
            .iter()
            .zip(&expect)
            .filter(|(a, b)| (i32::from(**a) - i32::from(**b)).abs() > 1)
            .count();
        let unknown = |d: &[i8]| d.iter().filter(|&&v| v == -1).count();
        assert_eq!(
            differ, 0,
            "divider grid at {stamp} differs from the offline map"
        );
        assert_eq!(unknown(&data), unknown(&expect));
    }
    // Marker arrays reached Cyclone with their structure intact.
    let arrays: Vec<&serde_json::Value> = got["markers"]
        .as_object()
        .expect("markers")
        .values()
        .flat_map(|v| v.as_array().unwrap())
        .collect();
    assert!(arrays.len() >= grids.len(), "one marker array per map");
    let names = ["divider", "ped_crossing", "boundary"];
    for arr in arrays {
        for m in arr.as_array().unwrap() {
            assert!(names.contains(&m["ns"].as_str().unwrap()), "{m}");
            if m["action"].as_i64() == Some(i64::from(Marker::ADD)) {
                assert_eq!(m["type"].as_i64(), Some(i64::from(Marker::LINE_STRIP)));
                assert!(m["points"].as_array().unwrap().len() >= 2);
            } else {
                assert_eq!(m["action"].as_i64(), Some(i64::from(Marker::DELETE)));
            }
        }
    }
}
