//! Training: a network overfits four simulated frames, checkpoints resume, the CLI writes its
//! weights and log, and every branch of a trained network matters.

use std::path::{Path, PathBuf};
use std::process::Command;

use genmapping::model::MapModel;
use genmapping::train::{TrainOptions, sidecar, train};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A small network for a small grid: the behaviour under test does not depend on width.
const TINY: &str = "name: tiny
camera_width: 64
camera_height: 32
dim: 8
encoder_depths: [1, 1, 1, 1]
decoder_depths: [1, 1, 1, 1]
d_state: 4
expand: 2
perspective_widths: [4, 8, 16]
perspective_stage2_blocks: 1
perspective_stage3_dilations: [2]
# No dropout: this network is meant to memorise.
perspective_dropout: [0.0, 0.0]
prior_d8: [4, 8, 8]
prior_d4: [16, 32]
use_prior: true
use_perspective: true
";

fn sim(out: &Path, seed: u64, frames: usize) {
    let status = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(root())
        .args([
            "sim",
            "--rig",
            "params/rigs/nuscenes.yaml",
            "--world",
            "procedural",
        ])
        .args(["--seed", &seed.to_string(), "--frames", &frames.to_string()])
        .args([
            "--image-size",
            "320x180",
            "--range-x",
            "-16,16",
            "--range-y",
            "-8,8",
        ])
        .args(["--resolution", "0.25", "--out"])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success(), "genmapping sim failed");
}

fn tiny_config(dir: &Path) -> String {
    let p = dir.join("tiny.yaml");
    std::fs::write(&p, TINY).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn overfits_four_frames_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("ds");
    sim(&data, 5, 4);
    let out = dir.path().join("w.bpk");
    let mut opts = TrainOptions::new(vec![data.clone()], out.clone());
    opts.config = tiny_config(dir.path());
    opts.augment = false;
    opts.lr = 3e-3;
    opts.min_lr = 1e-3;
    opts.epochs = 160;
    opts.seed = 1;
    let mut losses = Vec::new();
    let report = train(&opts, |s| losses.push(s.loss), |_| {}).unwrap();
    assert!(report.validated_on_training_frames);
    assert_eq!(report.log.len(), 160);
    let first = losses[..4].iter().sum::<f32>() / 4.0;
    let last = losses[losses.len() - 4..].iter().sum::<f32>() / 4.0;
    assert!(
        last <= 0.1 * first,
        "loss fell only from {first} to {last} in {} steps",
        losses.len()
    );
    // The log: one row per epoch, the first "loss" column is the total loss.
    let csv = std::fs::read_to_string(sidecar(&out, ".csv")).unwrap();
    let lines: Vec<_> = csv.lines().collect();
    assert_eq!(lines.len(), 161);
    let header: Vec<_> = lines[0].split(',').collect();
    let col = header.iter().position(|h| h.contains("loss")).unwrap();
    assert_eq!(header[col], "loss");
    let last_row: Vec<_> = lines[160].split(',').collect();
    let logged: f64 = last_row[col].parse().unwrap();
    assert!((logged - report.log[159].loss).abs() < 1e-5);
    // Memorised frames are mapped well.
    assert!(
        report.log[159].val_miou > 0.5,
        "mIoU {}",
        report.log[159].val_miou
    );

    // Resume: two more epochs continue from epoch 160 and keep the history, the first run
    // stopping after one of them on the two-epoch schedule, the second going on.
    let mut more = opts.clone();
    more.resume = Some(out.clone());
    more.epochs = 162;
    more.stop_after = Some(161);
    let mut steps = Vec::new();
    let part = train(&more, |s| steps.push(s.step), |_| {}).unwrap();
    assert_eq!(part.log.len(), 161);
    assert_eq!(steps.first(), Some(&(160 * 4 + 1)));
    more.stop_after = None;
    steps.clear();
    let resumed = train(&more, |s| steps.push(s.step), |_| {}).unwrap();
    assert_eq!(resumed.log.len(), 162);
    assert_eq!(steps.first(), Some(&(161 * 4 + 1)));
    assert_eq!(resumed.log[160].lr, part.log[160].lr);
    assert!(resumed.log[161].loss < 2.0 * report.log[159].loss);

    // Every branch matters in the trained network: blanking its input changes the logits.
    let model = MapModel::load(&opts.config, Some(&out)).unwrap();
    let deltas = genmapping::train::branch_sensitivity(&model, &data, 0).unwrap();
    for (name, d) in [
        ("IPM image", deltas[0]),
        ("perspective images", deltas[1]),
        ("OSM raster", deltas[2]),
    ] {
        assert!(
            d > 1e-4,
            "zeroing the {name} changed the logits by only {d}"
        );
    }
}

#[test]
fn the_cli_trains_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("ds");
    sim(&data, 9, 2);
    let out = dir.path().join("cli.bpk");
    let cfg = tiny_config(dir.path());
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["train", "--config", &cfg, "--epochs", "2", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("validation used the training frames"),
        "{stdout}"
    );
    assert!(out.exists() && sidecar(&out, ".csv").exists());
    assert!(sidecar(&out, ".state.json").exists() && sidecar(&out, ".optim.bpk").exists());
    // Evaluation of those weights: JSON fields as documented, fractions in [0, 1].
    let json = dir.path().join("eval.json");
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args([
            "eval",
            "--config",
            &cfg,
            "--corruption",
            "fog:easy",
            "--data",
        ])
        .arg(&data)
        .arg("--weights")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["frames"], 2);
    let unit = |x: &serde_json::Value| x.as_f64().is_some_and(|x| (0.0..=1.0).contains(&x));
    assert!(unit(&v["miou"]) && unit(&v["map"]), "{v}");
    for class in ["divider", "ped_crossing", "boundary"] {
        assert!(unit(&v["iou"][class]) && unit(&v["ap"][class]), "{v}");
        // The cell counts behind each IoU, which pool datasets.
        let (i, u) = (v["cells"][class][0].as_f64(), v["cells"][class][1].as_f64());
        let (i, u) = (i.unwrap(), u.unwrap());
        assert!(
            u > 0.0 && (i / u - v["iou"][class].as_f64().unwrap()).abs() < 1e-9,
            "{v}"
        );
    }
    assert!(v["fps"].as_f64().unwrap() > 0.0);
    // The ratio of a dataset to itself is exactly 1.
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["eval", "--config", &cfg, "--ratio", "--train-data"])
        .arg(&data)
        .arg("--data")
        .arg(&data)
        .arg("--weights")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("M_A→B / M_A = 1.0000"), "{stdout}");
    // Without weights, a config other than lite cannot use the built-in weights: the error
    // says what to pass.
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["eval", "--config", &cfg, "--data"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("weights"));
    // A folder that is not a dataset is named in the error.
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["train", "--config", &cfg, "--data"])
        .arg(dir.path())
        .arg("--out")
        .arg(dir.path().join("x.bpk"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&*dir.path().to_string_lossy()), "{err}");
    assert!(!dir.path().join("x.bpk").exists());
}

/// A converted dataset (format version 2: JPEG images, a rig per frame, no `pv_gt`, no OSM
/// extract) that labels only the boundary: training reads it, leaves the unlabelled classes
/// out of its targets, and learns (the loss falls over a few epochs on the same frames).
#[test]
fn trains_on_a_converted_dataset_that_labels_one_class() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("av2");
    // The synthetic Argoverse 2 layout fixture (not Argoverse data).
    let log = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/argoverse2/5a1e1e55-0000-4000-8000-00000000a2f0");
    genmapping::real::argoverse2::convert(&log, &data, None, 0.5, |_, _| {}).unwrap();
    let manifest = data.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    m["labelled_classes"] = serde_json::json!(["boundary"]);
    std::fs::write(&manifest, m.to_string()).unwrap();
    let ds = genmapping::sim::Dataset::open(&data).unwrap();
    assert_eq!(ds.labelled(), [false, false, true]);
    let cfg = tiny_config(dir.path());
    let out = dir.path().join("w.bpk");
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args([
            "train", "--config", &cfg, "--epochs", "4", "--batch", "1", "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(sidecar(&out, ".csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "loss").unwrap();
    let losses: Vec<f64> = rows
        .map(|r| r.split(',').nth(col).unwrap().parse().unwrap())
        .collect();
    assert_eq!(losses.len(), 4);
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    assert!(losses[3] < losses[0], "the loss falls: {losses:?}");
    // Validation scores the labelled class only: divider and ped_crossing are n/a, not 0.
    let last = csv.lines().last().unwrap();
    let cols: Vec<&str> = last.split(',').collect();
    let at = |name: &str| cols[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!(
        (at("val_iou_divider"), at("val_iou_ped_crossing")),
        ("n/a", "n/a"),
        "{last}"
    );
    assert!(at("val_iou_boundary").parse::<f64>().is_ok(), "{last}");
    // Its evaluation scores the boundary only.
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .args(["eval", "--config", &cfg, "--data"])
        .arg(&data)
        .arg("--weights")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("divider n/a"), "{text}");
}

#[test]
fn the_drivable_head_starts_from_headless_weights_and_learns_the_road_surface() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("ds");
    sim(&data, 6, 4);
    // Weights of the network without the head, as a stage 1 trained before it.
    let headless = dir.path().join("w0.bpk");
    let mut opts = TrainOptions::new(vec![data.clone()], headless.clone());
    opts.config = tiny_config(dir.path());
    opts.augment = false;
    opts.epochs = 1;
    train(&opts, |_| {}, |_| {}).unwrap();
    let cfg = dir.path().join("tiny_drivable.yaml");
    std::fs::write(&cfg, format!("{TINY}drivable_head: true\n")).unwrap();
    let out = dir.path().join("w.bpk");
    let mut opts = TrainOptions::new(vec![data.clone()], out.clone());
    opts.config = cfg.to_string_lossy().into_owned();
    opts.init = Some(headless.clone());
    opts.augment = false;
    opts.lr = 3e-3;
    opts.min_lr = 1e-3;
    opts.epochs = 40;
    opts.seed = 1;
    train(&opts, |_| {}, |_| {}).unwrap();
    // Headless weights do not fit the network with the head outside `--init`.
    assert!(MapModel::load(&opts.config, Some(&headless)).is_err());
    let mut model = MapModel::load(&opts.config, Some(&out)).unwrap();
    let ds = genmapping::sim::Dataset::open(&data).unwrap();
    model.set_grid(ds.grid().unwrap(), 0.0);
    let (mut agree, mut seen) = (0usize, 0usize);
    for k in 0..ds.len() {
        let loaded = ds.load(k).unwrap();
        let pred = model
            .predict(&loaded.rig, &loaded.frame.views(), None)
            .unwrap();
        let p = pred.drivable.expect("the network has the head");
        for ((&truth, &prob), &count) in loaded.frame.drivable.iter().zip(&p).zip(&pred.ipm.count) {
            if count > 0 {
                seen += 1;
                agree += usize::from((prob > 0.5) == (truth == 1));
            }
        }
    }
    let accuracy = agree as f64 / seen as f64;
    assert!(
        accuracy > 0.9,
        "drivable accuracy on the training frames {accuracy:.3}"
    );
    // A network without the head predicts no drivable area.
    let mut plain = MapModel::load(&tiny_config(dir.path()), Some(&headless)).unwrap();
    plain.set_grid(ds.grid().unwrap(), 0.0);
    let loaded = ds.load(0).unwrap();
    let pred = plain
        .predict(&loaded.rig, &loaded.frame.views(), None)
        .unwrap();
    assert!(pred.drivable.is_none());
}
