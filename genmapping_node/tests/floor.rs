//! The default weights' floor: on freshly generated procedural drives with seeds
//! never used in training (training used 1–60, 101, 102 and 5000), mIoU ≥ 0.45 through the
//! nuScenes rig the weights were trained on, and at least half of that through the
//! Argoverse 2 rig (seven cameras, other intrinsics and distortion, never trained on). Both
//! sets are generated here, by `genmapping sim`, and scored by `genmapping eval` with the
//! embedded weights.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn genmapping(args: &[&OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("run genmapping");
    assert!(
        out.status.success(),
        "genmapping {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A 12-frame procedural drive of world `seed` through `rig`, at the training image size.
fn drive(rig: &str, seed: u64, out: &Path) {
    let seed = seed.to_string();
    genmapping(&[
        "sim".as_ref(),
        "--rig".as_ref(),
        rig.as_ref(),
        "--seed".as_ref(),
        seed.as_ref(),
        "--frames".as_ref(),
        "12".as_ref(),
        "--image-size".as_ref(),
        "800x450".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
}

/// mIoU of the embedded weights on `data`, read back from `--json`.
fn miou(data: &Path, json: &Path) -> f64 {
    genmapping(&[
        "eval".as_ref(),
        "--data".as_ref(),
        data.as_os_str(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).expect("eval JSON")).expect("JSON");
    v["miou"].as_f64().expect("miou in the JSON")
}

#[test]
fn default_weights_meet_the_floor_on_unseen_worlds_and_an_unseen_rig() {
    let tmp = tempfile::tempdir().unwrap();
    let (nusc, av2) = (tmp.path().join("nusc"), tmp.path().join("av2"));
    drive("params/rigs/nuscenes.yaml", 9001, &nusc);
    drive("params/rigs/argoverse2.yaml", 9001, &av2);
    let m_nusc = miou(&nusc, &tmp.path().join("nusc.json"));
    let m_av2 = miou(&av2, &tmp.path().join("av2.json"));
    let ratio = m_av2 / m_nusc;
    eprintln!("floor: nuScenes rig mIoU {m_nusc:.3}, Argoverse 2 rig {m_av2:.3}, ratio {ratio:.3}");
    assert!(m_nusc >= 0.45, "nuScenes-rig mIoU {m_nusc:.3} < 0.45");
    assert!(
        ratio >= 0.5,
        "Argoverse 2 / nuScenes ratio {ratio:.3} < 0.5"
    );
}
