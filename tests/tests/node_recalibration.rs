//! Live recalibration, on loopback only: a new `/tf_static` for one camera while the node runs
//! moves that camera's IPM footprint in the very next published map, and nothing else.

use std::path::Path;
use std::sync::mpsc::Receiver;
use std::time::Duration;

use genmapping::frontend::topics::QosKind;
use genmapping::geometry::{Rig, isometry_from_transform, transform_from_isometry};
use genmapping::grid::BevGrid;
use genmapping::ipm::IpmLut;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::Image;
use genmapping_msgs::tf2_msgs::TFMessage;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use tests::netns;
use tests::node::{
    ChildProcess, FramePublisher, Recording, collect, node_args, node_params, sim_bag, small_rig,
    weights_param,
};

const T0: i64 = 1_800_000_000_000_000_000;

/// Cells camera `cam` of `rig` sees, alone.
fn footprint(rig: &Rig, cam: usize) -> Vec<bool> {
    let one = Rig {
        name: "one".into(),
        source: rig.source.clone(),
        cameras: vec![rig.cameras[cam].clone()],
    };
    IpmLut::build(&one, &BevGrid::default(), 0.0)
        .coverage_count()
        .into_iter()
        .map(|c| c > 0)
        .collect()
}

/// Cells the cameras of `rig` other than `cam` see.
fn others_footprint(rig: &Rig, cam: usize) -> Vec<bool> {
    let mut rest = rig.clone();
    rest.cameras.remove(cam);
    IpmLut::build(&rest, &BevGrid::default(), 0.0)
        .coverage_count()
        .into_iter()
        .map(|c| c > 0)
        .collect()
}

/// The node's boundary map and IPM image of the frame at `stamp`.
fn map_at(
    grids: &Receiver<OccupancyGrid>,
    ipm: &Receiver<Image>,
    stamp: i64,
) -> (OccupancyGrid, Image) {
    let g = collect(grids, Duration::from_secs(90), |g: &[OccupancyGrid]| {
        g.iter().any(|g| g.header.stamp.as_nanos() == stamp)
    })
    .into_iter()
    .find(|g| g.header.stamp.as_nanos() == stamp)
    .unwrap_or_else(|| panic!("no map at {stamp}"));
    let i = collect(ipm, Duration::from_secs(10), |i: &[Image]| {
        i.iter().any(|i| i.header.stamp.as_nanos() == stamp)
    })
    .into_iter()
    .find(|i| i.header.stamp.as_nanos() == stamp)
    .unwrap_or_else(|| panic!("no IPM image at {stamp}"));
    (g, i)
}

/// The recording's `/tf_static` with camera `front` turned 30° to the left about base_link z,
/// on its mount; with that camera's old and new pose.
fn turned_front_camera(
    rec: &Recording,
    front: usize,
) -> (TFMessage, Isometry3<f64>, Isometry3<f64>) {
    let frame_id = &rec.infos[front].header.frame_id;
    let mut tf = rec.tf_static.clone();
    let t = tf
        .transforms
        .iter_mut()
        .find(|t| &t.child_frame_id == frame_id)
        .expect("cam_front in /tf_static");
    let old: Isometry3<f64> = isometry_from_transform("cam_front", &t.transform).unwrap();
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
    let new = Isometry3::from_parts(old.translation, turn * old.rotation);
    t.transform = transform_from_isometry(&new);
    (tf, old, new)
}

/// The maps before and after: visibility changed only inside cam_front's footprints, and
/// cells only cam_front saw follow its footprint from the old pose to the new.
fn check_visibility_follows_the_camera(
    before: &OccupancyGrid,
    after: &OccupancyGrid,
    fp_old: &[bool],
    fp_new: &[bool],
    others: &[bool],
) {
    let seen = |g: &OccupancyGrid, i: usize| g.data[i] != -1;
    let mut changed = 0;
    for i in 0..before.data.len() {
        if seen(before, i) != seen(after, i) {
            changed += 1;
            assert!(
                fp_old[i] != fp_new[i],
                "cell {i} changed visibility outside cam_front's footprints"
            );
        }
    }
    // Cells only cam_front saw, that it no longer sees, went unknown (and the reverse).
    let only_old = (0..fp_old.len())
        .filter(|&i| fp_old[i] && !fp_new[i] && !others[i])
        .count();
    assert!(only_old > 100, "the turn uncovers cells only cam_front saw");
    for i in 0..fp_old.len() {
        if !others[i] {
            assert_eq!(seen(after, i), fp_new[i], "cell {i}");
            assert_eq!(seen(before, i), fp_old[i], "cell {i}");
        }
    }
    assert!(changed >= only_old);
}

/// The IPM image moved too, and only inside cam_front's old or new footprint.
fn check_ipm_follows_the_camera(before: &Image, after: &Image, fp_old: &[bool], fp_new: &[bool]) {
    let mut px_changed = 0;
    for i in 0..fp_old.len() {
        if before.data[i * 3..i * 3 + 3] != after.data[i * 3..i * 3 + 3] {
            px_changed += 1;
            assert!(
                fp_old[i] || fp_new[i],
                "IPM cell {i} changed outside cam_front"
            );
        }
    }
    assert!(px_changed > 100);
}

#[test]
fn a_new_camera_pose_moves_its_footprint_in_the_next_map() {
    if !netns::isolate(
        module_path!(),
        "a_new_camera_pose_moves_its_footprint_in_the_next_map",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rig = small_rig(400, 225);
    let bag = sim_bag(&tmp.path().join("drive"), &rig, 2, 9);
    let weights = weights_param(tmp.path());
    let extra = ["-p", weights.as_str()];
    let params = node_params(&extra);
    let rec = Recording::read(&bag, &params.cameras);

    let mut node = ChildProcess::start(
        "node",
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        &node_args(&extra),
        tmp.path(),
    );
    let mut fp = FramePublisher::new("recal_publisher", &params.cameras);
    let grids = fp
        .peer
        .subscribe::<OccupancyGrid>("/genmapping_node/map/boundary", QosKind::Map)
        .unwrap();
    let ipm = fp
        .peer
        .subscribe::<Image>("/genmapping_node/debug/ipm", QosKind::Map)
        .unwrap();
    assert!(
        fp.wait_for_node(Duration::from_secs(60)),
        "node:\n{}",
        node.log()
    );
    fp.send_tf_static(&rec.tf_static);
    std::thread::sleep(Duration::from_millis(500));

    fp.send_frame(&rec, 0, T0, &[], None);
    let (before, ipm_before) = map_at(&grids, &ipm, T0);

    // cam_front turns 30° to the left about base_link z, on its mount.
    let front = params
        .cameras
        .iter()
        .position(|c| c == "cam_front")
        .unwrap();
    let (tf, old, new) = turned_front_camera(&rec, front);
    fp.send_tf_static(&tf);
    std::thread::sleep(Duration::from_millis(500));

    // The next frame — the same images, so only the calibration differs.
    fp.send_frame(&rec, 0, T0 + 500_000_000, &[], None);
    let (after, ipm_after) = map_at(&grids, &ipm, T0 + 500_000_000);
    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "node:\n{}",
        node.log()
    );

    // The footprints of cam_front before and after, computed offline from the two poses.
    let mut rig_old = rig.clone();
    rig_old.cameras[front].base_link_from_camera = old;
    let mut rig_new = rig.clone();
    rig_new.cameras[front].base_link_from_camera = new;
    let (fp_old, fp_new) = (footprint(&rig_old, front), footprint(&rig_new, front));
    assert_ne!(fp_old, fp_new);
    let others = others_footprint(&rig, front);
    check_visibility_follows_the_camera(&before, &after, &fp_old, &fp_new, &others);
    check_ipm_follows_the_camera(&ipm_before, &ipm_after, &fp_old, &fp_new);
}
