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
