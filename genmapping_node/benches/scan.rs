//! The selective-scan kernel on a lite-sized SS2D block: four directions × 64 channels,
//! L = 5000 (the 50×100 stage-1 feature map), N = 16; forward and backward.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use genmapping::model::scan::{ScanInputs, ScanShape, selective_scan, selective_scan_backward};

fn ramp(n: usize, lo: f32, hi: f32) -> Vec<f32> {
    // Deterministic, non-constant values: the kernel's cost does not depend on them.
    (0..n)
        .map(|i| lo + (hi - lo) * ((i * 7919) % 1000) as f32 / 1000.0)
        .collect()
}

fn scan(c: &mut Criterion) {
    let shape = ScanShape {
        batch: 1,
        groups: 4,
        channels: 64,
        len: 5000,
        state: 16,
    };
    let u = ramp(shape.seq_len(), -1.0, 1.0);
    let delta = ramp(shape.seq_len(), 0.001, 0.1);
    let a = ramp(shape.a_len(), -8.0, -0.5);
    let b = ramp(shape.bc_len(), -1.0, 1.0);
    let cc = ramp(shape.bc_len(), -1.0, 1.0);
    let d = ramp(shape.total_channels(), -1.0, 1.0);
    let inputs = ScanInputs {
        shape,
        u: &u,
        delta: &delta,
        a: &a,
        b: &b,
        c: &cc,
        d: &d,
    };
    let dy = ramp(shape.seq_len(), -1.0, 1.0);
    let mut g = c.benchmark_group("selective_scan_k4_e64_l5000_n16");
    g.sample_size(20);
    g.bench_function("forward", |bch| {
        bch.iter(|| selective_scan(black_box(&inputs)).map(|y| y.len()))
    });
    g.bench_function("backward", |bch| {
        bch.iter(|| selective_scan_backward(black_box(&inputs), &dy).map(|g| g.u.len()))
    });
    g.finish();
}

criterion_group!(benches, scan);
criterion_main!(benches);
