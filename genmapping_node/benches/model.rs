//! The network per frame on six nuScenes-rig cameras: the forward pass of `lite` and `paper`
//! (inputs already prepared, as the pipeline hands them over), one training step of `lite`
//! (forward, the three losses, backward, AdamW) at batch 1, and the node's whole per-frame
//! path, `Pipeline::run` with the embedded weights and the OSM prior (prior, input
//! preparation, forward, argmax, vectorization).
//!
//! The frames come from `genmapping sim` (procedural world, seed 3, 800×450 images), written
//! to a temporary folder first.

use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use burn::optim::AdamWConfig;
use burn::tensor::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use genmapping::model::NetworkConfig;
use genmapping::model::infer::MapModel;
use genmapping::model::input::InputTables;
use genmapping::osm::{LatLon, OsmPrior, OsmPriorConfig};
use genmapping::pipeline::{Frame, Pipeline, PipelineConfig};
use genmapping::sim::Dataset;
use genmapping::train::data::{Augment, Source, make_sample};
use genmapping::train::loss::LossWeights;
use genmapping::train::train_step;
use genmapping::vectorize::VectorizeConfig;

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
    // As the binaries do, so that these figures are the node's.
    genmapping::allocator::keep_freed_memory();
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
    let mut net = Some(cfg.init(&device));
    let mut optim = AdamWConfig::new().with_weight_decay(1e-4).init();
    let weights = LossWeights::default();
    g.bench_function("lite_train_step_batch1", |b| {
        b.iter(|| {
            let taken = net.take().expect("network put back after each step");
            let (next, parts) = train_step(taken, &mut optim, &batch, 1e-5, &weights, &device, 1)
                .expect("a finite training step");
            net = Some(next);
            parts[0]
        })
    });

    // The whole frame as the node maps it.
    let ds = Dataset::open(&data).expect("the simulated dataset");
    let osm = OsmPrior::load(ds.osm_path().expect("osm.osm"), &OsmPriorConfig::default())
        .expect("osm.osm");
    let mut model = MapModel::load("lite", None).expect("the embedded lite weights");
    model.set_grid(ds.grid().expect("grid"), 0.0);
    let mut pipeline = Pipeline::with_model(
        Box::new(model),
        PipelineConfig {
            osm: Some(osm.into()),
            vectorize: VectorizeConfig::default(),
        },
    );
    let frame = ds.frame(1).expect("frame 1");
    let rig = ds.rig().clone();
    g.bench_function("lite_pipeline_frame", |b| {
        b.iter(|| {
            let out = pipeline
                .run(&Frame {
                    stamp_ns: 0,
                    rig: &rig,
                    images: frame.views(),
                    fix: Some(LatLon::new(frame.gps.lat, frame.gps.lon)),
                    yaw: Some(frame.pose.yaw),
                })
                .expect("a mapped frame");
            assert!(
                out.prior.is_used(),
                "the prior is part of the measured path"
            );
            out.elements.len()
        })
    });
    g.finish();
}

criterion_group!(benches, model);
criterion_main!(benches);
