//! SiLU, `x·σ(x)`, and its derivative on host buffers, for the VSS blocks' gate and
//! convolution: one vectorised pass, where Burn's `silu` costs 3.1 ms on a stride-4 map of
//! 280 k values on a 2-core machine (libm `exp` and several passes over the tensor).

use rayon::prelude::*;

use super::softplus::exp_nonpositive;

/// σ(x) from `z = e^{−|x|}`, which never overflows: `1/(1+z)` for x ≥ 0, `z/(1+z)` below.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    let z = exp_nonpositive(-x.abs());
    let r = 1.0 / (1.0 + z);
    if x >= 0.0 { r } else { z * r }
}

#[inline(always)]
fn silu_body(v: &mut [f32]) {
    for x in v {
        *x *= sigmoid(*x);
    }
}

#[inline(always)]
fn grad_body(grad: &mut [f32], x: &[f32]) {
    for (g, &x) in grad.iter_mut().zip(x) {
        let s = sigmoid(x);
        // d/dx x·σ(x) = σ(x)·(1 + x·(1 − σ(x))).
        *g *= s * (1.0 + x * (1.0 - s));
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn silu_avx2(v: &mut [f32]) {
    silu_body(v);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn grad_avx2(grad: &mut [f32], x: &[f32]) {
    grad_body(grad, x);
}

/// Values per task when a buffer is split across the thread pool: a stride-4 map is hundreds
/// of thousands, and as one pass on the calling thread the other cores waited (`perf`).
const CHUNK: usize = 1 << 14;

/// Replaces every value in `v` by its SiLU.
pub fn silu_in_place(v: &mut [f32]) {
    v.par_chunks_mut(CHUNK).for_each(silu_chunk);
}

fn silu_chunk(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA.
        unsafe { silu_avx2(v) };
        return;
    }
    silu_body(v);
}

/// Turns `∂L/∂y` in `grad` into `∂L/∂x` for `y = SiLU(x)`, given x.
pub fn silu_grad_in_place(grad: &mut [f32], x: &[f32]) {
    assert_eq!(grad.len(), x.len(), "one input per gradient");
    grad.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(g, x)| grad_chunk(g, x));
}

fn grad_chunk(grad: &mut [f32], x: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA.
        unsafe { grad_avx2(grad, x) };
        return;
    }
    grad_body(grad, x);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn silu_and_its_derivative_match_f64_over_the_whole_range() {
        let xs: Vec<f32> = (-3000..=3000)
            .map(|i| i as f32 * 0.01)
            .chain([-200.0, -88.0, -87.5, 88.0, 200.0, 0.0, -0.0])
            .collect();
        let mut y = xs.clone();
        silu_in_place(&mut y);
        let mut g = vec![1.0f32; xs.len()];
        silu_grad_in_place(&mut g, &xs);
        for ((&x, &y), &g) in xs.iter().zip(&y).zip(&g) {
            let x64 = f64::from(x);
            let s = 1.0 / (1.0 + (-x64).exp());
            let (want_y, want_g) = (x64 * s, s * (1.0 + x64 * (1.0 - s)));
            // Relative, plus a few f32 ulps of 1 absolute: σ'·x cancels where silu' crosses 0.
            assert!(
                (f64::from(y) - want_y).abs() <= 1e-6 * want_y.abs() + 1e-7,
                "silu({x}) = {y}, want {want_y}"
            );
            assert!(
                (f64::from(g) - want_g).abs() <= 2e-6 * want_g.abs() + 1e-7,
                "silu'({x}) = {g}, want {want_g}"
            );
        }
    }

    #[test]
    fn the_portable_body_equals_the_dispatched_one() {
        // Three chunks and a remainder, so the split across the pool is covered too.
        let n = 3 * CHUNK + 1003;
        let xs: Vec<f32> = (0..n)
            .map(|i| ((i % 1003) as f32 - 500.0) * 0.037)
            .collect();
        let (mut a, mut b) = (xs.clone(), xs.clone());
        silu_in_place(&mut a);
        silu_body(&mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-6), "{x} vs {y}");
        }
        let (mut ga, mut gb) = (vec![1.0f32; n], vec![1.0f32; n]);
        silu_grad_in_place(&mut ga, &xs);
        grad_body(&mut gb, &xs);
        for (x, y) in ga.iter().zip(&gb) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-6), "{x} vs {y}");
        }
    }
}
