//! `genmapping sim` writes a dataset that `genmapping render` and the reader accept.

use std::path::PathBuf;
use std::process::Command;

use genmapping::sim::Dataset;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn sim_then_render_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let status = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(root())
        .args([
            "sim",
            "--rig",
            "params/rigs/argoverse2.yaml",
            "--world",
            "lanelet2",
            "--seed",
            "2",
        ])
        .args([
            "--frames",
            "2",
            "--image-size",
            "128x97",
            "--corruption",
            "fog:easy",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 2);
    assert_eq!(ds.manifest().world, "lanelet2");
    assert_eq!(ds.manifest().corruption.as_deref(), Some("fog:easy"));
    assert_eq!(ds.manifest().cameras.len(), 7);
    // The portrait front camera is rendered portrait.
    let ring_front = &ds.manifest().cameras[1];
    assert!(ring_front.height > ring_front.width, "{ring_front:?}");
    let png = dir.path().join("mosaic.png");
    let status = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["render"])
        .arg(&out)
        .args(["--frame", "1", "--out"])
        .arg(&png)
        .status()
        .unwrap();
    assert!(status.success());
    let img = image::open(&png).unwrap();
    assert!(img.width() >= 1600 && img.height() >= 800);
    // Refuses to write into a dataset that exists, and names bad arguments.
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(root())
        .args([
            "sim",
            "--rig",
            "params/rigs/nuscenes.yaml",
            "--frames",
            "1",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
}

/// Frame 0 of a 2-frame nuScenes-rig drive of `seed`, plain or randomised, with its manifest.
fn drive(dir: &std::path::Path, name: &str, seed: &str, randomize: bool) -> Dataset {
    let out = dir.join(name);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_genmapping"));
    cmd.current_dir(root()).args([
        "sim",
        "--rig",
        "params/rigs/nuscenes.yaml",
        "--seed",
        seed,
        "--frames",
        "2",
        "--image-size",
        "320x180",
        "--out",
    ]);
    cmd.arg(&out);
    if randomize {
        cmd.arg("--randomize");
    }
    assert!(cmd.status().unwrap().success());
    Dataset::open(&out).unwrap()
}

#[test]
fn a_randomised_drive_changes_the_look_and_nothing_else_and_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let plain = drive(dir.path(), "plain", "7", false);
    let a = drive(dir.path(), "a", "7", true);
    let b = drive(dir.path(), "b", "7", true);
    assert!(!plain.manifest().randomized);
    assert!(a.manifest().randomized);
    let (p, fa, fb) = (
        plain.load(1).unwrap().frame,
        a.load(1).unwrap().frame,
        b.load(1).unwrap().frame,
    );
    // The same world, route and ground truth; other pixels; the same pixels again.
    assert_eq!(p.gt, fa.gt);
    assert_eq!(p.pose, fa.pose);
    for (ip, ia) in p.images.iter().zip(&fa.images) {
        let changed = ip.rgb.iter().zip(&ia.rgb).filter(|(x, y)| x != y).count();
        assert!(
            changed > ip.rgb.len() / 10,
            "{}: {changed} bytes differ",
            ip.name
        );
    }
    for (ia, ib) in fa.images.iter().zip(&fb.images) {
        assert_eq!(ia.rgb, ib.rgb, "{}", ia.name);
    }
}
