//! The selective scan as a Burn op (the plain-Rust kernel behind one autodiff node) against the
//! naive Burn-op loop (one tensor op per time step), forward on a plain device and
//! forward + backward on an autodiff device.
//!
//! Sizes: four directions × 48 channels (lite: C = 24, expand 2), N = 8. Forward at L = 5000
//! (the 50×100 stage-1 map); forward + backward at L = 1250 (the stage-2 map), because the naive
//! loop's backward is quadratic in L (each per-step slice back-propagates into a full-size
//! zero tensor) and would take minutes per sample at L = 5000.

use std::hint::black_box;
use std::time::Duration;

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use genmapping::model::scan::ScanShape;
use genmapping::model::scan_op::{ScanTensors, selective_scan_op, selective_scan_reference};

fn ramp<const D: usize>(dims: [usize; D], lo: f32, hi: f32, device: &Device) -> Tensor<D> {
    // Deterministic, non-constant values: the cost does not depend on them.
    let n = dims.iter().product::<usize>();
    let v = (0..n)
        .map(|i| lo + (hi - lo) * ((i * 7919) % 1000) as f32 / 1000.0)
        .collect::<Vec<_>>();
    Tensor::from_data(TensorData::new(v, dims), device)
}

fn inputs(s: ScanShape, device: &Device, grad: bool) -> ScanTensors {
    let ke = s.total_channels();
    let seq = [s.batch, ke, s.len];
    let bc = [s.batch, s.groups, s.len, s.state];
    let leaf = |t: Tensor<3>| if grad { t.require_grad() } else { t };
    let leaf4 = |t: Tensor<4>| if grad { t.require_grad() } else { t };
    ScanTensors {
        u: leaf(ramp(seq, -1.0, 1.0, device)),
        delta: leaf(ramp(seq, 0.001, 0.1, device)),
        a: ramp([ke, s.state], -8.0, -0.5, device),
        b: leaf4(ramp(bc, -1.0, 1.0, device)),
        c: leaf4(ramp(bc, -1.0, 1.0, device)),
        d: ramp([ke], -1.0, 1.0, device),
        delta_softplus: false,
    }
}

fn shape(len: usize) -> ScanShape {
    ScanShape {
        batch: 1,
        groups: 4,
        channels: 48,
        len,
        state: 8,
    }
}

fn bench(c: &mut Criterion) {
    let plain = Device::default();
    let t = inputs(shape(5000), &plain, false);
    let mut g = c.benchmark_group("scan_op_forward_k4_e48_l5000_n8");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("custom_op", |bch| {
        bch.iter(|| selective_scan_op(black_box(t.clone())).map(|y| y.into_data()))
    });
    g.bench_function("naive_burn_loop", |bch| {
        bch.iter(|| selective_scan_reference(black_box(&t)).map(|y| y.into_data()))
    });
    g.finish();

    let ad = Device::default().autodiff();
    let mut g = c.benchmark_group("scan_op_forward_backward_k4_e48_l1250_n8");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    // Fresh leaves per sample (setup, not timed): a graph can be back-propagated once.
    let setup = || inputs(shape(1250), &ad, true);
    let grad_u = |t: ScanTensors, y: Tensor<3>| {
        let grads = y.sum().backward();
        t.u.grad(&grads).map(|g| g.into_data())
    };
    g.bench_function("custom_op", |bch| {
        bch.iter_batched(
            setup,
            |t| {
                let y = selective_scan_op(t.clone()).unwrap_or_else(|e| panic!("{e}"));
                grad_u(t, y)
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("naive_burn_loop", |bch| {
        bch.iter_batched(
            setup,
            |t| {
                let y = selective_scan_reference(&t).unwrap_or_else(|e| panic!("{e}"));
                grad_u(t, y)
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
