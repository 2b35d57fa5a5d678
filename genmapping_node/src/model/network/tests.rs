use std::path::Path;

use burn::module::Module;
use burn::tensor::{Device, Distribution};
use rand::{Rng, SeedableRng};

use super::*;
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::ipm::RgbView;
use crate::model::infer::{load_weights_file, save_weights, to_network_input};
use crate::model::input::{FrameInputs, InputTables, prepare};

fn tiny() -> NetworkConfig {
    let text = include_str!("../../../../params/models/lite.yaml")
        .replace("name: lite", "name: tiny")
        .replace("dim: 24", "dim: 8")
        .replace("d_state: 8", "d_state: 4")
        .replace("camera_width: 176", "camera_width: 48")
        .replace("camera_height: 64", "camera_height: 24")
        .replace(
            "perspective_widths: [8, 16, 32]",
            "perspective_widths: [4, 8, 16]",
        )
        .replace("prior_d8: [8, 16, 32]", "prior_d8: [4, 4, 4]")
        .replace("prior_d4: [64, 128]", "prior_d4: [8, 8]");
    NetworkConfig::parse(&text, "tiny").unwrap()
}

fn small_grid() -> BevGrid {
    BevGrid::new([-12.0, 12.0], [-6.0, 6.0], 0.25).unwrap()
}

fn load_rig(name: &str, w: u32, h: u32) -> Rig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/rigs/{name}.yaml"));
    let rig = Rig::load(&path).unwrap();
    let n = rig.cameras.len();
    rig.resized(&vec![(w, h); n]).unwrap()
}

fn random_images(n: usize, w: usize, h: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..w * h * 3).map(|_| rng.random::<u8>()).collect())
        .collect()
}

fn inputs(cfg: &NetworkConfig, rig: &Rig, imgs: &[Vec<u8>], w: usize, h: usize) -> FrameInputs {
    let views: Vec<_> = imgs
        .iter()
        .map(|d| {
            Some(RgbView {
                width: w,
                height: h,
                data: d,
            })
        })
        .collect();
    let mut tables = InputTables::new();
    prepare(
        cfg,
        &small_grid(),
        0.0,
        rig,
        &views,
        None,
        &mut tables,
        false,
    )
    .unwrap()
    .0
}

#[test]
fn shapes_for_six_and_seven_camera_rigs() {
    let device = Device::default();
    for cfg in [tiny(), tiny_baseline()] {
        let net = cfg.init(&device);
        let baseline = cfg.mlp_view.is_some();
        // The baseline has no IPM embedding and no feature-IPM merge, only its view MLP.
        assert_eq!(net.patch_embed.is_none(), baseline);
        assert_eq!(net.perspective.is_none(), baseline);
        assert_eq!(net.view.is_some(), baseline);
        for (rig, cams) in [("nuscenes", 6), ("argoverse2", 7)] {
            let rig = load_rig(rig, 160, 90);
            assert_eq!(rig.cameras.len(), cams);
            let imgs = random_images(cams, 160, 90, 1);
            let inp = inputs(&cfg, &rig, &imgs, 160, 90);
            if baseline {
                assert_eq!(inp.feature_ipm.source_len, cams * 12 * 12);
            }
            let out = net.forward(to_network_input(&[&inp], &device)).unwrap();
            let grid = small_grid();
            assert_eq!(out.logits.dims(), [1, NUM_CLASSES, grid.rows, grid.cols]);
            assert_eq!(
                out.pv_logits.unwrap().dims(),
                [1, cams, PV_CLASSES, cfg.camera_height, cfg.camera_width]
            );
        }
    }
}

#[test]
fn a_rig_change_changes_the_feature_ipm_and_nothing_else() {
    let device = Device::default();
    let cfg = tiny();
    let net = cfg.init(&device);
    let rig = load_rig("nuscenes", 160, 90);
    let mut moved = rig.clone();
    moved.cameras[1].base_link_from_camera.translation.vector.y += 0.8;
    let imgs = random_images(6, 160, 90, 2);
    let a = to_network_input(&[&inputs(&cfg, &rig, &imgs, 160, 90)], &device);
    let b = to_network_input(&[&inputs(&cfg, &moved, &imgs, 160, 90)], &device);
    let pv = &net.perspective.as_ref().unwrap().branch;
    // The perspective branch works in camera space: identical features for both rigs.
    let fa = pv.forward(a.images.clone()).unwrap().features;
    let fb = pv.forward(b.images.clone()).unwrap().features;
    assert_eq!(
        (fa.clone() - fb).abs().max().into_scalar::<f32>(),
        0.0,
        "perspective features depend on the rig"
    );
    // Their IPM onto the grid moves with the camera.
    let ga = a.feature_ipm.apply(fa.clone());
    let gb = b.feature_ipm.apply(fa);
    assert!((ga - gb).abs().max().into_scalar::<f32>() > 1e-3);
    // And no weight depends on the rig: the same network serves both.
    let before = net.clone().into_record().into_bytes().unwrap().to_vec();
    let _ = net.forward(a).unwrap();
    let _ = net.forward(b).unwrap();
    let after = net.clone().into_record().into_bytes().unwrap().to_vec();
    assert_eq!(before, after);
}

#[test]
fn save_then_load_is_bit_exact() {
    let device = Device::default();
    let cfg = tiny();
    let net = cfg.init(&device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.bpk");
    save_weights(&net, &path).unwrap();
    let fresh = cfg.init(&device);
    let loaded = load_weights_file(fresh, &path).unwrap();
    let rig = load_rig("nuscenes", 160, 90);
    let imgs = random_images(6, 160, 90, 3);
    let inp = inputs(&cfg, &rig, &imgs, 160, 90);
    let x = net
        .forward(to_network_input(&[&inp], &device))
        .unwrap()
        .logits;
    let y = loaded
        .forward(to_network_input(&[&inp], &device))
        .unwrap()
        .logits;
    let xa: Vec<f32> = x.into_data().try_into_vec().unwrap();
    let ya: Vec<f32> = y.into_data().try_into_vec().unwrap();
    assert!(xa.iter().zip(&ya).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn weights_that_do_not_fit_are_an_error_naming_the_file() {
    let device = Device::default();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("other.bpk");
    save_weights(&tiny().init(&device), &path).unwrap();
    let lite = NetworkConfig::named("lite").unwrap().init(&device);
    let err = load_weights_file(lite, &path).unwrap_err().to_string();
    assert!(err.contains("other.bpk"), "{err}");
    let garbage = dir.path().join("garbage.bpk");
    std::fs::write(&garbage, b"not a burnpack file at all").unwrap();
    let err = load_weights_file(tiny().init(&device), &garbage)
        .unwrap_err()
        .to_string();
    assert!(err.contains("garbage.bpk"), "{err}");
}

#[test]
fn branches_can_be_switched_off() {
    let device = Device::default();
    let mut cfg = tiny();
    cfg.use_prior = false;
    cfg.use_perspective = false;
    let net = cfg.init(&device);
    assert!(net.prior.is_none() && net.perspective.is_none());
    let counts = net.param_counts();
    assert_eq!(counts.prior + counts.perspective, 0);
    let full = tiny().init(&device).param_counts();
    assert!(full.prior > 0 && full.perspective > 0);
    assert_eq!(full.principal, counts.principal);
    let rig = load_rig("nuscenes", 160, 90);
    let inp = inputs(&cfg, &rig, &random_images(6, 160, 90, 4), 160, 90);
    let out = net.forward(to_network_input(&[&inp], &device)).unwrap();
    assert!(out.pv_logits.is_none());
}

/// `tiny` as the camera-baked baseline: the MLP view transform instead of IPM.
fn tiny_baseline() -> NetworkConfig {
    let mut cfg = tiny();
    cfg.name = "tiny-baseline".into();
    cfg.use_perspective = false;
    cfg.view_transform = crate::model::config::ViewTransform::Mlp;
    cfg.mlp_view = Some(crate::model::config::MlpViewConfig {
        patch_rows: 12,
        patch_cols: 12,
        hidden: 16,
    });
    cfg
}

fn logits(net: &GenMapping, inp: &FrameInputs, device: &Device) -> Vec<f32> {
    net.forward(to_network_input(&[inp], device))
        .unwrap()
        .logits
        .into_data()
        .try_into_vec()
        .unwrap()
}

#[test]
fn the_baseline_sees_no_ipm_and_no_intrinsics_while_genmapping_does() {
    let device = Device::default();
    let rig = load_rig("nuscenes", 160, 90);
    let imgs = random_images(6, 160, 90, 6);
    // Another lens: 20 % longer focal lengths, same images and poses.
    let mut zoomed = rig.clone();
    for cam in &mut zoomed.cameras {
        cam.model.fx *= 1.2;
        cam.model.fy *= 1.2;
    }
    for (cfg, camera_baked) in [(tiny_baseline(), true), (tiny(), false)] {
        let net = cfg.init(&device);
        let inp = inputs(&cfg, &rig, &imgs, 160, 90);
        let base = logits(&net, &inp, &device);
        let other_lens = logits(&net, &inputs(&cfg, &zoomed, &imgs, 160, 90), &device);
        let mut no_ipm = inp.clone();
        no_ipm.ipm.fill(0.0);
        let without_ipm = logits(&net, &no_ipm, &device);
        let mut no_images = inp.clone();
        no_images.images.fill(0.0);
        let without_images = logits(&net, &no_images, &device);
        let differs = |a: &[f32], b: &[f32]| a.iter().zip(b).any(|(x, y)| (x - y).abs() > 1e-6);
        assert_eq!(
            differs(&base, &other_lens),
            !camera_baked,
            "{}: intrinsics",
            cfg.name
        );
        assert_eq!(
            differs(&base, &without_ipm),
            !camera_baked,
            "{}: IPM image",
            cfg.name
        );
        assert!(
            differs(&base, &without_images),
            "{}: camera images",
            cfg.name
        );
    }
}

#[test]
fn inference_without_m_pv_gives_the_training_forwards_logits() {
    let device = Device::default();
    let rig = load_rig("nuscenes", 160, 90);
    let imgs = random_images(6, 160, 90, 7);
    for cfg in [tiny(), tiny_baseline()] {
        let net = cfg.init(&device);
        let inp = inputs(&cfg, &rig, &imgs, 160, 90);
        let full = logits(&net, &inp, &device);
        let bev: Vec<f32> = net
            .forward_bev(to_network_input(&[&inp], &device))
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        assert_eq!(full, bev, "{}", cfg.name);
    }
}

/// The head as Burn ops (before the pixel shuffle, training's path) and fused on the host
/// (inference) both equal `head(final_expand(x))`, with a LayerNorm and a head bias that are
/// not at their initial values.
#[test]
fn the_head_ops_and_the_fused_host_head_equal_the_plain_head() {
    let device = Device::default();
    let mut net = tiny().init(&device);
    let c = net.final_expand.out;
    let random = |dims: usize| Tensor::<1>::random([dims], Distribution::Normal(0.0, 1.0), &device);
    net.final_expand.norm.gamma = burn::module::Param::from_tensor(random(c));
    net.final_expand.norm.beta = Some(burn::module::Param::from_tensor(random(c)));
    net.head.bias = Some(burn::module::Param::from_tensor(random(NUM_CLASSES)));
    let x = Tensor::<4>::random([2, 3, 5, c], Distribution::Normal(0.0, 1.0), &device);
    let vals = |t: Tensor<4>| -> Vec<f32> { t.into_data().try_into_vec().unwrap() };
    let plain = vals(
        net.head
            .forward(net.final_expand.forward(x.clone()))
            .permute([0, 3, 1, 2]),
    );
    for (name, got) in [
        ("ops", vals(net.head_logits_ops(x.clone()))),
        ("host", vals(net.head_logits_host(x.clone()).unwrap())),
        ("dispatched", vals(net.head_logits(x.clone()).unwrap())),
    ] {
        assert_eq!(got.len(), plain.len());
        for (i, (a, b)) in got.iter().zip(&plain).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                "{name}[{i}]: {a} vs {b}"
            );
        }
    }
}

/// With the drivable head, the ops and the fused host head give the same class logits as
/// without it plus `drivable(final_expand(x))` as a fifth plane, and the network's outputs split
/// them: class logits unchanged by the head, drivable logits on the grid.
#[test]
fn the_drivable_head_is_a_fifth_plane_in_both_heads_and_split_off_in_the_output() {
    let device = Device::default();
    let mut cfg = tiny();
    cfg.drivable_head = true;
    let mut net = cfg.init(&device);
    let c = net.final_expand.out;
    let random = |dims: usize| Tensor::<1>::random([dims], Distribution::Normal(0.0, 1.0), &device);
    net.final_expand.norm.beta = Some(burn::module::Param::from_tensor(random(c)));
    let head = net.drivable.as_mut().expect("the config asks for the head");
    head.bias = Some(burn::module::Param::from_tensor(random(1)));
    let x = Tensor::<4>::random([1, 3, 5, c], Distribution::Normal(0.0, 1.0), &device);
    let vals = |t: Tensor<4>| -> Vec<f32> { t.into_data().try_into_vec().unwrap() };
    let normed = net.final_expand.forward(x.clone());
    let mut plain = vals(net.head.forward(normed.clone()).permute([0, 3, 1, 2]));
    let drivable_head = net.drivable.as_ref().expect("head");
    plain.extend(vals(drivable_head.forward(normed).permute([0, 3, 1, 2])));
    for (name, got) in [
        ("ops", vals(net.head_logits_ops(x.clone()))),
        ("host", vals(net.head_logits_host(x.clone()).unwrap())),
    ] {
        assert_eq!(got.len(), plain.len(), "{name}");
        for (i, (a, b)) in got.iter().zip(&plain).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                "{name}[{i}]: {a} vs {b}"
            );
        }
    }
    let rig = load_rig("nuscenes", 160, 90);
    let inp = inputs(&cfg, &rig, &random_images(6, 160, 90, 5), 160, 90);
    let out = net.forward(to_network_input(&[&inp], &device)).unwrap();
    let grid = small_grid();
    assert_eq!(out.logits.dims(), [1, NUM_CLASSES, grid.rows, grid.cols]);
    let d = out.drivable_logits.expect("drivable logits");
    assert_eq!(d.dims(), [1, 1, grid.rows, grid.cols]);
    let (bev, host_d) = net
        .forward_bev_drivable(to_network_input(&[&inp], &device))
        .unwrap();
    let (a, b) = (vals(out.logits), vals(bev));
    assert!(
        a.iter()
            .zip(&b)
            .all(|(x, y)| (x - y).abs() <= 1e-4 * y.abs().max(1.0))
    );
    let (a, b) = (vals(d), vals(host_d.expect("inference drivable logits")));
    assert!(
        a.iter()
            .zip(&b)
            .all(|(x, y)| (x - y).abs() <= 1e-4 * y.abs().max(1.0))
    );
    // Without the head the network has no drivable output.
    let plain_net = tiny().init(&device);
    assert!(plain_net.drivable.is_none());
    let out = plain_net
        .forward(to_network_input(&[&inp], &device))
        .unwrap();
    assert!(out.drivable_logits.is_none());
}

#[test]
fn the_committed_baseline_weights_fit_the_baseline_config_only() {
    let device = Device::default();
    for name in ["baseline.bpk", "baseline_stage1.bpk"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../params/weights")
            .join(name);
        let baseline = NetworkConfig::named("baseline").unwrap();
        load_weights_file(baseline.init(&device), &path).unwrap();
        let lite = NetworkConfig::named("lite").unwrap();
        let err = load_weights_file(lite.init(&device), &path)
            .unwrap_err()
            .to_string();
        assert!(err.contains(name), "{err}");
    }
}
