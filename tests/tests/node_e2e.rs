//! End to end, three processes on loopback only: a player process plays a simulated drive
//! (rosbag2) onto DDS, the node runs as its own process with the shipped params file, and this
//! test subscribes: the OccupancyGrids must be what the pipeline computes offline from the same
//! frames, and the markers must carry the ids frame-to-frame association gives.

use std::path::Path;
use std::time::Duration;

use genmapping::frontend::convert::grid_cells;
use genmapping::frontend::topics::QosKind;
use genmapping::frontend::tracker::ElementTracker;
use genmapping::pipeline::MapOutput;
use genmapping::ros::peer::Peer;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::visualization_msgs::{Marker, MarkerArray};
use tests::netns;
use tests::node::{
    ChildProcess, collect, node_args, node_params, offline_jobs, offline_outputs, pipeline,
    sim_bag, small_rig, weights_param,
};

const FRAMES: usize = 4;

/// Cells of `got` that differ from `want`, and the largest difference.
fn differences(got: &[i8], want: &[i8]) -> (usize, i32) {
    let mut n = 0;
    let mut max = 0;
    for (a, b) in got.iter().zip(want) {
        if a != b {
            n += 1;
            max = max.max((i32::from(*a) - i32::from(*b)).abs());
        }
    }
    (n, max)
}

/// The stamp of a grid, ns.
fn stamp(g: &OccupancyGrid) -> i64 {
    g.header.stamp.as_nanos()
}

/// What the node received: the grids of each class, the marker arrays, and the node itself
/// (stopped, for its log).
struct Received {
    grids: Vec<Vec<OccupancyGrid>>,
    markers: Vec<MarkerArray>,
    node: ChildProcess,
}

/// Starts the node with `extra` and a player of `bag` at half speed, waits for the player to
/// end, collects the maps up to the frame at `last`, and stops the node cleanly.
fn play_and_listen(dir: &Path, bag: &Path, extra: &[&str], last: i64) -> Received {
    let mut peer = Peer::new("e2e_listener", 0, &["lo".to_string()]).unwrap();
    let grids: Vec<_> = ["divider", "ped_crossing", "boundary"]
        .iter()
        .map(|c| {
            peer.subscribe::<OccupancyGrid>(&format!("/genmapping_node/map/{c}"), QosKind::Map)
                .unwrap()
        })
        .collect();
    let markers = peer
        .subscribe::<MarkerArray>("/genmapping_node/map/markers", QosKind::Map)
        .unwrap();

    let mut node = ChildProcess::start(
        "node",
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        &node_args(extra),
        dir,
    );
    // Half speed: one frame a second, so the node maps every frame rather than the newest.
    let mut play = ChildProcess::start(
        "play",
        Path::new(env!("CARGO_BIN_EXE_dds_play")),
        &[
            bag.display().to_string(),
            "--rate".into(),
            "0.5".into(),
            "--wait".into(),
            "60".into(),
        ],
        dir,
    );
    assert_eq!(
        play.wait(Duration::from_secs(180)),
        Some(true),
        "player:\n{}\nnode:\n{}",
        play.log(),
        node.log()
    );
    let received: Vec<Vec<OccupancyGrid>> = grids
        .iter()
        .map(|rx| {
            collect(rx, Duration::from_secs(90), |got: &[OccupancyGrid]| {
                got.last().is_some_and(|g| stamp(g) == last)
            })
        })
        .collect();
    let marker_arrays = collect(
        &markers,
        Duration::from_secs(10),
        |got: &[MarkerArray]| got.len() == received[0].len(),
    );
    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "node:\n{}",
        node.log()
    );
    Received {
        grids: received,
        markers: marker_arrays,
        node,
    }
}

/// The newest frame always gets mapped, at least half of the frames are, and each grid is
/// the offline pipeline's map of its frame.
fn check_grids_match_offline(received: &Received, offline: &[MapOutput], last: i64) {
    // The newest frame always gets mapped, and at least half of the frames were (the node
    // may skip frames when it falls behind, never the last).
    for (class, got) in received.grids.iter().enumerate() {
        assert!(
            got.len() * 2 >= FRAMES && got.last().map(stamp) == Some(last),
            "class {}: {} grids, stamps {:?}; node:\n{}",
            class + 1,
            got.len(),
            got.iter().map(stamp).collect::<Vec<_>>(),
            received.node.log()
        );
        for g in got {
            let want = offline
                .iter()
                .find(|o| o.stamp_ns == stamp(g))
                .unwrap_or_else(|| panic!("grid at {} is not a bag frame", stamp(g)));
            assert_eq!(g.header.frame_id, "base_link");
            assert_eq!((g.info.width, g.info.height), (400, 200));
            let expect = grid_cells(want, class + 1);
            let (n, max) = differences(&g.data, &expect);
            // Same inputs, same weights: the same map (parallel float sums may differ in the
            // last bit, which can move a value across a rounding edge by one percent).
            assert!(
                max <= 1 && n * 1000 <= expect.len(),
                "class {} at {}: {n} cells differ, by up to {max}",
                class + 1,
                stamp(g)
            );
            let unknown = |d: &[i8]| d.iter().filter(|&&v| v == -1).count();
            assert_eq!(unknown(&g.data), unknown(&expect));
        }
    }
}

/// The (namespace, id) of the markers in `arr` with `action`.
fn marker_ids(arr: &MarkerArray, action: i32) -> Vec<(String, i32)> {
    arr.markers
        .iter()
        .filter(|m| m.action == action)
        .map(|m| (m.ns.clone(), m.id))
        .collect()
}

/// Marker ids: exactly what the tracker gives over the frames the node published; deletes
/// only of ids shown before, and some ids kept from one frame to the next.
fn check_marker_ids(received: &Received, offline: &[MapOutput]) {
    let marker_arrays = &received.markers;
    let stamps: Vec<i64> = received.grids[0].iter().map(stamp).collect();
    let mut tracker = ElementTracker::default();
    let mut persisted = 0;
    let mut previous: Vec<(String, i32)> = Vec::new();
    assert_eq!(marker_arrays.len(), stamps.len());
    for (arr, s) in marker_arrays.iter().zip(&stamps) {
        let out = offline.iter().find(|o| o.stamp_ns == *s).unwrap();
        let ids = tracker.assign(&out.elements);
        let adds = marker_ids(arr, Marker::ADD);
        let want: Vec<(String, i32)> = out
            .elements
            .iter()
            .zip(&ids.ids)
            .map(|(e, id)| (e.class.name().to_string(), *id as i32))
            .collect();
        assert_eq!(adds, want, "markers at {s}");
        for m in arr.markers.iter().filter(|m| m.action == Marker::ADD) {
            assert_eq!(m.r#type, Marker::LINE_STRIP);
            assert!(m.points.len() >= 2);
        }
        let deletes = marker_ids(arr, Marker::DELETE);
        // Every DELETE is for an id shown before and not shown now.
        for d in &deletes {
            assert!(previous.contains(d) && !adds.contains(d), "{d:?} at {s}");
        }
        persisted += adds.iter().filter(|a| previous.contains(a)).count();
        previous = adds;
    }
    assert!(
        persisted > 0,
        "no element kept its id from one frame to the next: {:?}",
        marker_arrays
            .iter()
            .map(|a| a
                .markers
                .iter()
                .map(|m| (m.ns.clone(), m.id, m.action))
                .collect::<Vec<_>>())
            .collect::<Vec<_>>()
    );
}

#[test]
fn node_maps_a_played_bag_like_the_offline_pipeline() {
    if !netns::isolate(
        module_path!(),
        "node_maps_a_played_bag_like_the_offline_pipeline",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rig = small_rig(400, 225);
    let bag = sim_bag(&tmp.path().join("drive"), &rig, FRAMES, 3);

    let weights = weights_param(tmp.path());
    let extra = ["-p", weights.as_str()];
    let params = node_params(&extra);
    let jobs = offline_jobs(&bag, &params);
    assert_eq!(jobs.len(), FRAMES, "every frame of the bag syncs offline");
    let mut p = pipeline(&params);
    let offline: Vec<MapOutput> = offline_outputs(&mut p, &jobs);

    let last = offline.last().unwrap().stamp_ns;
    let received = play_and_listen(tmp.path(), &bag, &extra, last);
    check_grids_match_offline(&received, &offline, last);
    check_marker_ids(&received, &offline);
}
