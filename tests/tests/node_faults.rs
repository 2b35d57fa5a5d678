//! Faults, on loopback only: a camera stops, GPS loses its fix, malformed images arrive — the
//! node (its own process) keeps publishing maps, `/diagnostics` says why, and SIGTERM ends it
//! cleanly.

use std::cell::Cell;
use std::path::Path;
use std::sync::mpsc::Receiver;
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

/// The status named `…suffix` in the last diagnostics received within 10 s of one whose
/// message holds `needle`; `what` names it when there is none.
fn diagnosis(
    diags: &Receiver<DiagnosticArray>,
    suffix: &str,
    needle: &str,
    what: &str,
) -> DiagnosticStatus {
    let d = collect(diags, Duration::from_secs(10), |d: &[DiagnosticArray]| {
        d.last()
            .and_then(|d| status(d, suffix))
            .is_some_and(|s| s.message.contains(needle))
    });
    d.last()
        .and_then(|d| status(d, suffix))
        .expect(what)
        .clone()
}

/// The test's side of the wire: the recorded frames, sent with increasing stamps, and the
/// node's divider maps of them.
struct Drive<'a> {
    fp: &'a FramePublisher,
    rec: &'a Recording,
    grids: &'a Receiver<OccupancyGrid>,
    /// Frames sent so far.
    k: Cell<i64>,
}

impl Drive<'_> {
    /// The stamp of the next frame to send.
    fn next_stamp(&self) -> i64 {
        T0 + self.k.get() * PERIOD
    }

    /// Sends `n` frames a second apart, then waits for the map of the last one (the node maps
    /// the newest frame; the ones before may be skipped or, while a camera times out,
    /// unsynced).
    fn send_until_mapped(
        &self,
        skip: &[usize],
        fix: Option<&NavSatFix>,
        n: usize,
    ) -> Option<OccupancyGrid> {
        let mut want = 0;
        for i in 0..n {
            if i > 0 {
                std::thread::sleep(Duration::from_secs(1));
            }
            let k = self.k.get();
            self.fp
                .send_frame(self.rec, k as usize, self.next_stamp(), skip, fix);
            want = self.next_stamp();
            self.k.set(k + 1);
        }
        collect(
            self.grids,
            Duration::from_secs(90),
            |g: &[OccupancyGrid]| g.iter().any(|g| g.header.stamp.as_nanos() == want),
        )
        .into_iter()
        .find(|g| g.header.stamp.as_nanos() == want)
    }
}

/// Cells of `g` the node marks unknown.
fn unknown(g: &OccupancyGrid) -> usize {
    g.data.iter().filter(|&&v| v == -1).count()
}

/// cam_back stops: after camera_timeout (in stamps) maps come from the others, with its
/// cells unknown, and its status warns that it is missing.
fn check_a_camera_stops(
    drive: &Drive,
    cameras: &[String],
    diags: &Receiver<DiagnosticArray>,
    full: &OccupancyGrid,
) {
    let back = cameras.iter().position(|c| c == "cam_back").unwrap();
    let without = drive
        .send_until_mapped(&[back], None, 5)
        .expect("maps keep coming without cam_back");
    assert!(
        unknown(&without) > unknown(full),
        "the back camera's cells are unknown now"
    );
    let s = diagnosis(diags, "camera cam_back", "missing", "a cam_back status");
    assert_eq!(s.level, DiagnosticStatus::WARN, "{s:?}");
    assert!(s.message.contains("/cam_back/image_raw"), "{}", s.message);
}

/// GPS loses its fix: still mapped, flagged.
fn check_gps_loses_its_fix(drive: &Drive, diags: &Receiver<DiagnosticArray>) {
    let mut lost = drive.rec.frames[0].fix.clone().unwrap_or_default();
    lost.status = NavSatStatus {
        status: NavSatStatus::STATUS_NO_FIX,
        service: NavSatStatus::SERVICE_GPS,
    };
    assert!(drive.send_until_mapped(&[], Some(&lost), 1).is_some());
    let gps = diagnosis(diags, "gps", "no fix", "a gps status");
    assert_eq!(gps.level, DiagnosticStatus::WARN);
    assert!(gps.message.contains("no fix"), "{gps:?}");
}

/// Malformed images (a wrong encoding, and fewer bytes than step × height) are rejected,
/// counted and named, and the node maps the next good frame.
fn check_malformed_images(drive: &Drive, cameras: &[String], diags: &Receiver<DiagnosticArray>) {
    let front = cameras.iter().position(|c| c == "cam_front").unwrap();
    let mut bad = drive.rec.frames[0].images[front].clone();
    bad.encoding = "yuv422".into();
    bad.header.stamp = genmapping_msgs::builtin_interfaces::Time::from_nanos(drive.next_stamp());
    drive.fp.send_image(front, &bad);
    let mut short = bad.clone();
    short.encoding = "rgb8".into();
    short.data.truncate(1000);
    drive.fp.send_image(front, &short);
    let s = diagnosis(
        diags,
        "camera cam_front",
        "rejected /cam_front/image_raw",
        "a cam_front status",
    );
    assert_eq!(s.level, DiagnosticStatus::WARN);
    assert!(
        s.message.contains("rejected /cam_front/image_raw"),
        "{}",
        s.message
    );
    let rejected = s.values.iter().find(|kv| kv.key == "rejected").unwrap();
    assert_eq!(rejected.value, "2", "{s:?}");
    // …and the node maps the next good frame.
    assert!(drive.send_until_mapped(&[], None, 1).is_some());
}

#[test]
fn node_keeps_mapping_through_faults_and_says_why() {
    if !netns::isolate(
        module_path!(),
        "node_keeps_mapping_through_faults_and_says_why",
    ) {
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

    let drive = Drive {
        fp: &fp,
        rec: &rec,
        grids: &grids,
        k: Cell::new(0),
    };
    // All six cameras.
    let full = drive
        .send_until_mapped(&[], None, 2)
        .expect("a map from all cameras");
    check_a_camera_stops(&drive, &params.cameras, &diags, &full);
    check_gps_loses_its_fix(&drive, &diags);
    check_malformed_images(&drive, &params.cameras, &diags);

    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "SIGTERM should end the node cleanly:\n{}",
        node.log()
    );
    assert!(node.log().contains("shutting down"), "{}", node.log());
}
