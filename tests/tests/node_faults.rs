//! Faults, on loopback only: a camera stops, GPS loses its fix, malformed images arrive — the
//! node (its own process) keeps publishing maps, `/diagnostics` says why, and SIGTERM ends it
//! cleanly.

use std::path::Path;
use std::time::Duration;

use genmapping::frontend::topics::QosKind;
use genmapping_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{NavSatFix, NavSatStatus};
use tests::netns;
use tests::node::{
    ChildProcess, FramePublisher, Recording, collect, node_args, node_params, sim_bag, small_rig,
    weights_param,
};

const T0: i64 = 1_800_000_000_000_000_000;
const PERIOD: i64 = 500_000_000;

fn status<'a>(d: &'a DiagnosticArray, suffix: &str) -> Option<&'a DiagnosticStatus> {
    d.status.iter().find(|s| s.name.ends_with(suffix))
}

#[test]
fn node_keeps_mapping_through_faults_and_says_why() {
    if !netns::isolate("node_keeps_mapping_through_faults_and_says_why") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rig = small_rig(400, 225);
    let bag = sim_bag(&tmp.path().join("drive"), &rig, 2, 5);
    let weights = weights_param(tmp.path());
    let extra = ["-p", "sync.camera_timeout:=1.0", "-p", &weights];
    let params = node_params(&extra);
    let rec = Recording::read(&bag, &params.cameras);

    let mut node = ChildProcess::start(
        "node",
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        &node_args(&extra),
        tmp.path(),
    );
    let mut fp = FramePublisher::new("faults_publisher", &params.cameras);
    let grids = fp
        .peer
        .subscribe::<OccupancyGrid>("/genmapping_node/map/divider", QosKind::Map)
        .unwrap();
    let diags = fp
        .peer
        .subscribe::<DiagnosticArray>("/diagnostics", QosKind::Diagnostics)
        .unwrap();
    assert!(
        fp.wait_for_node(Duration::from_secs(60)),
        "node:\n{}",
        node.log()
    );
    fp.send_tf_static(&rec.tf_static);
    std::thread::sleep(Duration::from_millis(500));

    let stamp = |k: i64| T0 + k * PERIOD;
    let k = std::cell::Cell::new(0i64);
    // Sends `n` frames a second apart, then waits for the map of the last one (the node maps
    // the newest frame; the ones before may be skipped or, while a camera times out, unsynced).
    let send_until_mapped =
        |fp: &FramePublisher, skip: &[usize], fix: Option<&NavSatFix>, n: usize| {
            let mut want = 0;
            for i in 0..n {
                if i > 0 {
                    std::thread::sleep(Duration::from_secs(1));
                }
                fp.send_frame(&rec, k.get() as usize, stamp(k.get()), skip, fix);
                want = stamp(k.get());
                k.set(k.get() + 1);
            }
            collect(&grids, Duration::from_secs(90), |g: &[OccupancyGrid]| {
                g.iter().any(|g| g.header.stamp.as_nanos() == want)
            })
            .into_iter()
            .find(|g| g.header.stamp.as_nanos() == want)
        };
    let unknown = |g: &OccupancyGrid| g.data.iter().filter(|&&v| v == -1).count();

    // All six cameras.
    let full = send_until_mapped(&fp, &[], None, 2).expect("a map from all cameras");

    // cam_back (index 4) stops: after camera_timeout (in stamps) maps come from the others.
    let back = params.cameras.iter().position(|c| c == "cam_back").unwrap();
    let without =
        send_until_mapped(&fp, &[back], None, 5).expect("maps keep coming without cam_back");
    assert!(
        unknown(&without) > unknown(&full),
        "the back camera's cells are unknown now"
    );
    let d = collect(
        &diags,
        Duration::from_secs(10),
        |d: &[DiagnosticArray]| {
            d.last()
                .and_then(|d| status(d, "camera cam_back"))
                .is_some_and(|s| s.message.contains("missing"))
        },
    );
    let s = d
        .last()
        .and_then(|d| status(d, "camera cam_back"))
        .expect("a cam_back status");
    assert_eq!(s.level, DiagnosticStatus::WARN, "{s:?}");
    assert!(s.message.contains("/cam_back/image_raw"), "{}", s.message);

    // GPS loses its fix: still mapped, flagged.
    let mut lost = rec.frames[0].fix.clone().unwrap_or_default();
    lost.status = NavSatStatus {
        status: NavSatStatus::STATUS_NO_FIX,
        service: NavSatStatus::SERVICE_GPS,
    };
    assert!(send_until_mapped(&fp, &[], Some(&lost), 1).is_some());
    let d = collect(
        &diags,
        Duration::from_secs(10),
        |d: &[DiagnosticArray]| {
            d.last()
                .and_then(|d| status(d, "gps"))
                .is_some_and(|s| s.message.contains("no fix"))
        },
    );
    let gps = d
        .last()
        .and_then(|d| status(d, "gps"))
        .expect("a gps status");
    assert_eq!(gps.level, DiagnosticStatus::WARN);
    assert!(gps.message.contains("no fix"), "{gps:?}");

    // Malformed images: a wrong encoding, and fewer bytes than step × height.
    let front = params
        .cameras
        .iter()
        .position(|c| c == "cam_front")
        .unwrap();
    let mut bad = rec.frames[0].images[front].clone();
    bad.encoding = "yuv422".into();
    bad.header.stamp = genmapping_msgs::builtin_interfaces::Time::from_nanos(stamp(k.get()));
    fp.send_image(front, &bad);
    let mut short = bad.clone();
    short.encoding = "rgb8".into();
    short.data.truncate(1000);
    fp.send_image(front, &short);
    let d = collect(
        &diags,
        Duration::from_secs(10),
        |d: &[DiagnosticArray]| {
            d.last()
                .and_then(|d| status(d, "camera cam_front"))
                .is_some_and(|s| s.message.contains("rejected /cam_front/image_raw"))
        },
    );
    let s = d
        .last()
        .and_then(|d| status(d, "camera cam_front"))
        .expect("a cam_front status");
    assert_eq!(s.level, DiagnosticStatus::WARN);
    assert!(
        s.message.contains("rejected /cam_front/image_raw"),
        "{}",
        s.message
    );
    let rejected = s.values.iter().find(|kv| kv.key == "rejected").unwrap();
    assert_eq!(rejected.value, "2", "{s:?}");
    // …and the node maps the next good frame.
    assert!(send_until_mapped(&fp, &[], None, 1).is_some());

    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "SIGTERM should end the node cleanly:\n{}",
        node.log()
    );
    assert!(node.log().contains("shutting down"), "{}", node.log());
}
