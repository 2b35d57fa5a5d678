use super::*;

/// A small deterministic generator (xorshift64*): tests need reproducible random inputs only.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40;
        v as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| self.range(lo, hi)).collect()
    }
}

/// Random inputs of `shape`, deterministic from `seed`.
fn random(shape: ScanShape, seed: u64) -> ScanBuffers {
    let mut r = Rng(seed);
    ScanBuffers {
        shape,
        u: r.vec(shape.seq_len(), -1.0, 1.0),
        // softplus outputs of a lite block sit around 0.001–0.1 (dt_min/dt_max of Mamba).
        delta: r.vec(shape.seq_len(), 0.001, 0.2),
        a: r.vec(shape.a_len(), -8.0, -0.5),
        b: r.vec(shape.bc_len(), -1.0, 1.0),
        c: r.vec(shape.bc_len(), -1.0, 1.0),
        d: r.vec(shape.total_channels(), -1.0, 1.0),
    }
}

/// The recurrence exactly as written, one step at a time, in f64 with `f64::exp`.
#[allow(clippy::needless_range_loop)]
fn reference(case: &ScanBuffers) -> Vec<f64> {
    let s = case.shape;
    let (l, n, e, k) = (s.len, s.state, s.channels, s.groups);
    let mut y = vec![0.0f64; s.seq_len()];
    for batch in 0..s.batch {
        for ch in 0..k * e {
            let g = ch / e;
            let seq = (batch * k * e + ch) * l;
            let bc = (batch * k + g) * l * n;
            let mut h = vec![0.0f64; n];
            for t in 0..l {
                let dt = case.delta[seq + t] as f64;
                let ut = case.u[seq + t] as f64;
                let mut acc = 0.0;
                for i in 0..n {
                    let a = case.a[ch * n + i] as f64;
                    h[i] = (dt * a).exp() * h[i] + dt * case.b[bc + t * n + i] as f64 * ut;
                    acc += case.c[bc + t * n + i] as f64 * h[i];
                }
                y[seq + t] = acc + case.d[ch] as f64 * ut;
            }
        }
    }
    y
}

#[test]
fn exp_neg_matches_std() {
    let mut worst = 0.0f32;
    for i in 0..100_000 {
        let x = -(i as f32) * 0.0008;
        let rel = ((exp_neg(x) - x.exp()) / x.exp()).abs();
        worst = worst.max(rel);
    }
    assert!(worst < 3e-7, "worst relative error {worst} on [−80, 0]");
    // Below the clamp the decay is zero for every purpose; the absolute error is what counts.
    assert!((exp_neg(-90.0) - (-90f32).exp()).abs() < 1e-37);
    assert_eq!(exp_neg(0.0), 1.0);
    assert!(exp_neg(-200.0) < 1e-37);
}

#[test]
fn forward_matches_the_sequential_reference() {
    for (shape, seed) in [
        (
            ScanShape {
                batch: 2,
                groups: 4,
                channels: 3,
                len: 37,
                state: 5,
            },
            1,
        ),
        (
            ScanShape {
                batch: 1,
                groups: 4,
                channels: 8,
                len: 5000,
                state: 16,
            },
            2,
        ),
    ] {
        let case = random(shape, seed);
        let y = selective_scan(&case.view()).unwrap();
        let want = reference(&case);
        let worst = y
            .iter()
            .zip(&want)
            .map(|(a, b)| (*a as f64 - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "{shape:?}: worst abs error {worst}");
    }
}

/// A scalar loss with a random weight per output, so every output's gradient matters.
fn loss(case: &ScanBuffers, w: &[f64]) -> f64 {
    reference(case).iter().zip(w).map(|(y, w)| y * w).sum()
}

fn check_gradient(
    name: &str,
    case: &mut ScanBuffers,
    w: &[f64],
    analytic: &[f32],
    pick: fn(&mut ScanBuffers) -> &mut Vec<f32>,
    indices: &[usize],
) {
    for &i in indices {
        let x0 = pick(case)[i];
        // Central differences in f64 on the f64 reference: the step only has to beat f32
        // rounding of the inputs.
        let h = 1e-3 * x0.abs().max(0.05);
        pick(case)[i] = x0 + h;
        let up = loss(case, w);
        pick(case)[i] = x0 - h;
        let down = loss(case, w);
        pick(case)[i] = x0;
        let numeric = (up - down) / (2.0 * (h as f64));
        let got = analytic[i] as f64;
        let tol = 1e-3 * numeric.abs().max(1.0);
        assert!(
            (got - numeric).abs() < tol,
            "∂/∂{name}[{i}]: analytic {got}, numeric {numeric}"
        );
    }
}

fn gradients_match(shape: ScanShape, seed: u64, samples: usize) {
    let mut case = random(shape, seed);
    let mut r = Rng(seed + 100);
    let w: Vec<f64> = (0..shape.seq_len())
        .map(|_| r.range(-1.0, 1.0) as f64)
        .collect();
    let dy: Vec<f32> = w.iter().map(|&v| v as f32).collect();
    let grads = selective_scan_backward(&case.view(), &dy).unwrap();
    let mut pick_idx = |len: usize| -> Vec<usize> {
        (0..samples)
            .map(|_| ((r.next() * len as f32) as usize).min(len - 1))
            .chain([0, len - 1])
            .collect()
    };
    let iu = pick_idx(shape.seq_len());
    let idl = pick_idx(shape.seq_len());
    let ia = pick_idx(shape.a_len());
    let ib = pick_idx(shape.bc_len());
    let ic = pick_idx(shape.bc_len());
    let id = pick_idx(shape.total_channels());
    check_gradient("u", &mut case, &w, &grads.u, |c| &mut c.u, &iu);
    check_gradient("delta", &mut case, &w, &grads.delta, |c| &mut c.delta, &idl);
    check_gradient("A", &mut case, &w, &grads.a, |c| &mut c.a, &ia);
    check_gradient("B", &mut case, &w, &grads.b, |c| &mut c.b, &ib);
    check_gradient("C", &mut case, &w, &grads.c, |c| &mut c.c, &ic);
    check_gradient("D", &mut case, &w, &grads.d, |c| &mut c.d, &id);
}

#[test]
fn every_gradient_matches_finite_differences() {
    let shape = ScanShape {
        batch: 2,
        groups: 2,
        channels: 3,
        len: 29,
        state: 4,
    };
    gradients_match(shape, 7, 12);
}

#[test]
fn gradients_hold_on_long_sequences() {
    let shape = ScanShape {
        batch: 1,
        groups: 2,
        channels: 2,
        len: 5000,
        state: 8,
    };
    gradients_match(shape, 11, 3);
}

#[test]
fn wrong_buffer_sizes_are_errors() {
    let shape = ScanShape {
        batch: 1,
        groups: 4,
        channels: 2,
        len: 10,
        state: 3,
    };
    let case = random(shape, 3);
    let mut inp = case.view();
    inp.b = &case.b[1..];
    let e = selective_scan(&inp).unwrap_err();
    assert_eq!((e.name, e.want), ("b", shape.bc_len()));
    let e = selective_scan_backward(&case.view(), &[0.0; 3]).unwrap_err();
    assert_eq!(e.name, "dy");
}

/// The AVX2 kernel (eight channels per register) against the portable one, forward and every
/// gradient, with a channel count that leaves a remainder for the portable path.
#[test]
fn avx2_kernel_matches_the_portable_one() {
    if !has_avx2() {
        eprintln!("no AVX2 + FMA on this CPU: only the portable kernel runs here");
        return;
    }
    let shape = ScanShape {
        batch: 2,
        groups: 2,
        channels: 13,
        len: 700,
        state: 6,
    };
    let case = random(shape, 21);
    let close = |name: &str, a: &[f32], b: &[f32], tol: f32| {
        assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * y.abs().max(1.0),
                "{name}[{i}]: avx2 {x}, portable {y}"
            );
        }
    };
    let fast = selective_scan_with(&case.view(), true).unwrap();
    let slow = selective_scan_with(&case.view(), false).unwrap();
    close("y", &fast, &slow, 1e-5);
    let want = reference(&case);
    let worst = fast
        .iter()
        .zip(&want)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-4, "worst abs error against f64 {worst}");
    let dy = Rng(5).vec(shape.seq_len(), -1.0, 1.0);
    let gf = selective_scan_backward_with(&case.view(), &dy, true).unwrap();
    let gs = selective_scan_backward_with(&case.view(), &dy, false).unwrap();
    close("du", &gf.u, &gs.u, 1e-4);
    close("ddelta", &gf.delta, &gs.delta, 1e-4);
    close("dA", &gf.a, &gs.a, 1e-4);
    close("dB", &gf.b, &gs.b, 1e-4);
    close("dC", &gf.c, &gs.c, 1e-4);
    close("dD", &gf.d, &gs.d, 1e-4);
}

#[test]
fn gradients_match_on_full_avx2_blocks() {
    let shape = ScanShape {
        batch: 1,
        groups: 2,
        channels: 9,
        len: 41,
        state: 8,
    };
    gradients_match(shape, 13, 10);
}
