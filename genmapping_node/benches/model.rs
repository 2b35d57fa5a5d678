//! The network per frame on six nuScenes-rig cameras: the forward pass of `lite` and `paper`
//! (inputs already prepared, as the pipeline hands them over) and one training step of `lite`
//! (forward, the three losses, backward, AdamW) at batch 1.
//!
//! The frames come from `genmapping sim` (procedural world, seed 3, 800×450 images), written
//! to a temporary folder first.

use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use burn::module::Module;
use burn::optim::AdamWConfig;
use burn::tensor::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use genmapping::model::NetworkConfig;
use genmapping::model::infer::MapModel;
use genmapping::model::input::InputTables;
use genmapping::model::network::GenMapping;
use genmapping::train::data::{Augment, Source, make_sample};
use genmapping::train::loss::LossWeights;
use genmapping::train::train_step;

fn dataset(dir: &Path) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let status = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(&root)
        .args(["sim", "--rig", "params/rigs/nuscenes.yaml", "--seed", "3"])
        .args(["--frames", "2", "--image-size", "800x450", "--out"])
        .arg(dir)
        .status()
        .expect("run genmapping sim");
    assert!(status.success(), "genmapping sim failed");
}

fn model(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("temporary folder");
    let data = tmp.path().join("sim");
    dataset(&data);
    let src = Source::open(&data, false).expect("open the simulated dataset");

    let mut g = c.benchmark_group("network_6cam_nuscenes");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for name in ["lite", "paper"] {
        let cfg = NetworkConfig::named(name).expect("shipped config");
        let sample = make_sample(&cfg, &src, 0, Augment::NONE, &mut InputTables::new())
            .expect("a sample of the simulated frame");
        let model = MapModel::untrained(cfg);
        g.bench_function(format!("{name}_forward"), |b| {
            b.iter(|| {
                model
                    .forward_probs(black_box(&sample.inputs))
                    .map(|p| p.len())
            })
        });
    }

    let cfg = NetworkConfig::named("lite").expect("shipped config");
    let device = Device::default().autodiff();
    device.seed(1);
    let batch = vec![
        make_sample(&cfg, &src, 1, Augment::NONE, &mut InputTables::new())
            .expect("a sample of the simulated frame"),
    ];
    let mut net = Some(GenMapping::new(&cfg, &device));
    let mut optim = AdamWConfig::new().with_weight_decay(1e-4).init();
    let weights = LossWeights::default();
    g.bench_function("lite_train_step_batch1", |b| {
        b.iter(|| {
            let taken = net.take().expect("network put back after each step");
            let (next, parts) = train_step(taken, &mut optim, &batch, 1e-5, &weights, &device)
                .expect("a finite training step");
            net = Some(next);
            parts[0]
        })
    });
    g.finish();
    // Keep the trained-on network alive to the end, so its drop is outside the timings.
    drop(net.map(|n| n.valid()));
}

criterion_group!(benches, model);
criterion_main!(benches);
