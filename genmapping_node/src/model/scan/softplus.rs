//! Δ = softplus(x) and its derivative, fused into the scan op: one pass over the host buffer it
//! already reads. Burn's `exp`/`log1p` tensor ops would cost 11 % of a `lite` forward pass in
//! libm calls alone (perf).
//!
//! Both are branch-free polynomials, so the loops vectorize (AVX2 when the CPU has it).

/// `a·b + c`, unfused: `f32::mul_add` is a libm call on CPUs without FMA.
#[inline(always)]
pub(super) fn fma(a: f32, b: f32, c: f32) -> f32 {
    a * b + c
}

/// `e^y` for `y ≤ 0` (inputs below −87 give ~0), relative error ≈ 2e-7.
#[inline(always)]
pub(super) fn exp_nonpositive(y: f32) -> f32 {
    let y = y.max(-87.0);
    // y = n·ln 2 + r, |r| ≤ ln 2 / 2; e^r by its Taylor series to r⁶ (next term < 1.3e-7).
    let n = fma(y, std::f32::consts::LOG2_E, 0.5).floor();
    // Cody–Waite: ln 2 in two parts, the first exact in n·LN2_HI for |n| < 2¹⁴.
    const LN2_HI: f32 = 355.0 / 512.0;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let r = fma(n, -LN2_LO, fma(n, -LN2_HI, y));
    let p = fma(r, 1.0 / 720.0, 1.0 / 120.0);
    let p = fma(p, r, 1.0 / 24.0);
    let p = fma(p, r, 1.0 / 6.0);
    let p = fma(p, r, 0.5);
    let p = fma(p, r, 1.0);
    let p = fma(p, r, 1.0);
    // 2ⁿ from the exponent bits; n ≥ −126 because y ≥ −87. Adding 2²³ leaves n + 127 in the
    // low mantissa bits, so no float→int cast (saturating, and not vectorized) is needed.
    let scale = f32::from_bits((n + 8_388_735.0).to_bits() << 23);
    p * scale
}

/// `ln(1 + z)` for `z ∈ [0, 1]`, absolute error < 1e-7: `2·atanh(s)`, `s = z / (2 + z) ≤ 1/3`.
#[inline(always)]
fn ln_1p_unit(z: f32) -> f32 {
    let s = z / (2.0 + z);
    let s2 = s * s;
    let p = fma(s2, 1.0 / 11.0, 1.0 / 9.0);
    let p = fma(p, s2, 1.0 / 7.0);
    let p = fma(p, s2, 1.0 / 5.0);
    let p = fma(p, s2, 1.0 / 3.0);
    let p = fma(p, s2, 1.0);
    2.0 * s * p
}

/// softplus(x) = max(x, 0) + ln(1 + e^{−|x|}).
#[inline(always)]
fn softplus(x: f32) -> f32 {
    x.max(0.0) + ln_1p_unit(exp_nonpositive(-x.abs()))
}

/// σ(x) from Δ = softplus(x): `1 − e^{−Δ}`, by its series below 0.1 where that would cancel
/// (truncation error < Δ⁶/720).
#[inline(always)]
fn sigmoid_from_softplus(delta: f32) -> f32 {
    let d = delta;
    let p = fma(d, -1.0 / 120.0, 1.0 / 24.0);
    let p = fma(p, d, -1.0 / 6.0);
    let p = fma(p, d, 0.5);
    let p = fma(p, d, -1.0);
    let series = -d * p;
    let direct = 1.0 - exp_nonpositive(-d);
    if d < 0.1 { series } else { direct }
}

#[inline(always)]
fn softplus_body(v: &mut [f32]) {
    for x in v {
        *x = softplus(*x);
    }
}

#[inline(always)]
fn grad_body(grad: &mut [f32], delta: &[f32]) {
    for (g, &d) in grad.iter_mut().zip(delta) {
        *g *= sigmoid_from_softplus(d);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn softplus_avx2(v: &mut [f32]) {
    softplus_body(v);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn grad_avx2(grad: &mut [f32], delta: &[f32]) {
    grad_body(grad, delta);
}

/// Replaces every pre-activation in `v` by its softplus.
pub fn softplus_in_place(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA.
        unsafe { softplus_avx2(v) };
        return;
    }
    softplus_body(v);
}

/// Turns `∂L/∂Δ` in `grad` into `∂L/∂x` for `Δ = softplus(x)`, given Δ.
pub fn softplus_grad_in_place(grad: &mut [f32], delta: &[f32]) {
    assert_eq!(grad.len(), delta.len(), "one Δ per gradient");
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA.
        unsafe { grad_avx2(grad, delta) };
        return;
    }
    grad_body(grad, delta);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn softplus_f64(x: f64) -> f64 {
        x.max(0.0) + (-x.abs()).exp().ln_1p()
    }

    #[test]
    fn softplus_and_its_derivative_match_f64_over_the_whole_range() {
        let xs: Vec<f32> = (-4000..=4000)
            .map(|i| i as f32 * 0.01)
            .chain([-100.0, -88.5, 60.0, 100.0])
            .collect();
        let mut v = xs.clone();
        softplus_in_place(&mut v);
        let mut g = vec![1.0f32; xs.len()];
        softplus_grad_in_place(&mut g, &v);
        for ((&x, &y), &s) in xs.iter().zip(&v).zip(&g) {
            let want = softplus_f64(f64::from(x));
            let err = (f64::from(y) - want).abs() / want.max(1e-30);
            // Relative where Δ is tiny (x ≪ 0): that is where Δ still matters to the scan.
            assert!(
                err < 2e-6 || (f64::from(y) - want).abs() < 1e-37,
                "softplus({x}) = {y}, want {want}"
            );
            let sig = 1.0 / (1.0 + (-f64::from(x)).exp());
            let err = (f64::from(s) - sig).abs() / sig.max(1e-30);
            assert!(err < 2e-5 || sig < 1e-30, "σ({x}) = {s}, want {sig}");
        }
    }

    #[test]
    fn the_portable_body_equals_the_dispatched_one() {
        let xs: Vec<f32> = (0..1003).map(|i| (i as f32 - 500.0) * 0.037).collect();
        let (mut a, mut b) = (xs.clone(), xs.clone());
        softplus_in_place(&mut a);
        softplus_body(&mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-30), "{x} vs {y}");
        }
    }
}
