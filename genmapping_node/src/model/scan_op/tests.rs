use super::*;
use burn::tensor::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random inputs in the ranges a lite block sees (Δ after softplus ≈ 0.001–0.2, A < 0).
struct Case {
    shape: ScanShape,
    u: Vec<f32>,
    delta: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    d: Vec<f32>,
    /// Weights of the loss `Σ w ⊙ y`, so that ∂loss/∂y is random rather than all ones.
    w: Vec<f32>,
}

impl Case {
    fn random(shape: ScanShape, seed: u64) -> Self {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let mut v = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
            (0..n).map(|_| r.random_range(lo..hi)).collect()
        };
        Self {
            shape,
            u: v(shape.seq_len(), -1.0, 1.0),
            delta: v(shape.seq_len(), 0.001, 0.2),
            a: v(shape.a_len(), -8.0, -0.5),
            b: v(shape.bc_len(), -1.0, 1.0),
            c: v(shape.bc_len(), -1.0, 1.0),
            d: v(shape.total_channels(), -1.0, 1.0),
            w: v(shape.seq_len(), -1.0, 1.0),
        }
    }

    fn tensors(&self, device: &Device, grad: bool) -> ScanTensors {
        let s = self.shape;
        let ke = s.total_channels();
        let bkln = [s.batch, s.groups, s.len, s.state];
        let seq = [s.batch, ke, s.len];
        ScanTensors {
            u: leaf(&self.u, seq, device, grad),
            delta: leaf(&self.delta, seq, device, grad),
            a: leaf(&self.a, [ke, s.state], device, grad),
            b: leaf(&self.b, bkln, device, grad),
            c: leaf(&self.c, bkln, device, grad),
            d: leaf(&self.d, [ke], device, grad),
            delta_softplus: false,
        }
    }

    fn weights(&self, device: &Device) -> Tensor<3> {
        let s = self.shape;
        let dims = [s.batch, s.total_channels(), s.len];
        Tensor::from_data(TensorData::new(self.w.clone(), dims), device)
    }
}

fn leaf<const D: usize>(v: &[f32], dims: [usize; D], device: &Device, grad: bool) -> Tensor<D> {
    let t = Tensor::from_data(TensorData::new(v.to_vec(), dims), device);
    if grad { t.require_grad() } else { t }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap()
}

fn grad_values<const D: usize>(name: &str, g: Option<Tensor<D>>) -> Vec<f32> {
    values(g.unwrap_or_else(|| panic!("no gradient for {name}")))
}

/// Largest `|got − want| / max(1, |want|)`.
fn max_rel_err(got: &[f32], want: &[f32]) -> f32 {
    assert_eq!(got.len(), want.len());
    got.iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs() / w.abs().max(1.0))
        .fold(0.0, f32::max)
}

fn shape(batch: usize, groups: usize, channels: usize, len: usize, state: usize) -> ScanShape {
    ScanShape {
        batch,
        groups,
        channels,
        len,
        state,
    }
}

/// The six gradients (u, Δ, A, B, C, D) of `Σ w ⊙ scan(inputs)`.
fn grads_of(
    base: &Device,
    case: &Case,
    scan: impl Fn(&ScanTensors) -> Tensor<3>,
) -> (Vec<f32>, [Vec<f32>; 6]) {
    let device = base.clone().autodiff();
    let t = case.tensors(&device, true);
    let y = scan(&t);
    let loss = (y.clone() * case.weights(&device)).sum();
    let grads = loss.backward();
    (
        values(y.detach()),
        [
            grad_values("u", t.u.grad(&grads)),
            grad_values("delta", t.delta.grad(&grads)),
            grad_values("a", t.a.grad(&grads)),
            grad_values("b", t.b.grad(&grads)),
            grad_values("c", t.c.grad(&grads)),
            grad_values("d", t.d.grad(&grads)),
        ],
    )
}

fn check_against_reference(s: ScanShape, seed: u64) {
    check_against_reference_on(&Device::default(), s, seed);
}

fn check_against_reference_on(base: &Device, s: ScanShape, seed: u64) {
    check_case(base, &Case::random(s, seed), false);
}

/// The op against the naive reference on `case`, forward to 1e-4 and all six gradients to
/// 1e-3; with `softplus`, Δ is given as its pre-activation.
fn check_case(base: &Device, case: &Case, softplus: bool) {
    let s = case.shape;
    let with = |mut t: ScanTensors| {
        t.delta_softplus = softplus;
        t
    };
    let (y_op, g_op) = grads_of(base, case, |t| selective_scan_op(with(t.clone())).unwrap());
    let (y_ref, g_ref) = grads_of(base, case, |t| {
        selective_scan_reference(&with(t.clone())).unwrap()
    });
    let e = max_rel_err(&y_op, &y_ref);
    assert!(e <= 1e-4, "forward of {s:?}: error {e}");
    for (name, (go, gr)) in ["u", "delta", "a", "b", "c", "d"]
        .iter()
        .zip(g_op.iter().zip(&g_ref))
    {
        let e = max_rel_err(go, gr);
        assert!(e <= 1e-3, "∂/∂{name} of {s:?}: error {e}");
    }
}

#[test]
fn plain_device_forward_matches_reference() {
    let s = shape(2, 4, 3, 29, 5);
    let case = Case::random(s, 1);
    let device = Device::default();
    let t = case.tensors(&device, false);
    let y = values(selective_scan_op(t.clone()).unwrap());
    let want = values(selective_scan_reference(&t).unwrap());
    let e = max_rel_err(&y, &want);
    assert!(e <= 1e-4, "error {e}");
}

#[test]
fn gradients_match_reference_small() {
    // N = 5 leaves a tail after the kernel's 8-wide lanes; N = 16 fills two.
    check_against_reference(shape(2, 4, 3, 23, 5), 2);
    check_against_reference(shape(1, 4, 2, 17, 16), 3);
    check_against_reference(shape(3, 1, 1, 1, 1), 4);
}

#[test]
fn fused_softplus_matches_the_reference_through_burns_softplus() {
    // Pre-activations as a lite block starts (softplus⁻¹ of 0.001–0.1 ≈ −6.9 … −2.3) and well
    // beyond, on both sides of zero.
    for (s, seed, lo, hi) in [
        (shape(2, 4, 3, 23, 5), 11, -7.0f32, -2.0f32),
        (shape(1, 2, 9, 300, 8), 12, -4.0, 3.0),
    ] {
        let mut case = Case::random(s, seed);
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        case.delta = (0..s.seq_len()).map(|_| r.random_range(lo..hi)).collect();
        check_case(&Device::default(), &case, true);
    }
}

#[test]
fn gradients_match_reference_long_sequence() {
    // L = 5000 as in a lite stage-1 block; E and N small so the naive loop stays bearable.
    check_against_reference(shape(1, 2, 2, 5000, 4), 5);
}

/// The default device is flex; this reaches the op's `Autodiff<NdArray>` arm.
#[cfg(feature = "ndarray")]
// NdArray is deprecated upstream; the feature is kept (docs/DESIGN.md, Network).
#[allow(deprecated)]
#[test]
fn gradients_match_reference_on_ndarray() {
    check_against_reference_on(&Device::ndarray(), shape(2, 4, 3, 23, 5), 9);
}

#[test]
fn untracked_inputs_on_autodiff_device_give_the_same_output() {
    let s = shape(1, 2, 2, 11, 8);
    let case = Case::random(s, 6);
    let y_plain = values(selective_scan_op(case.tensors(&Device::default(), false)).unwrap());
    let ad = Device::default().autodiff();
    let y_ad = values(selective_scan_op(case.tensors(&ad, false)).unwrap());
    assert_eq!(y_plain, y_ad);
}

#[test]
fn only_tracked_inputs_receive_gradients() {
    let s = shape(1, 2, 2, 9, 3);
    let case = Case::random(s, 7);
    let ad = Device::default().autodiff();
    let mut t = case.tensors(&ad, false);
    t.a = t.a.require_grad();
    let loss = selective_scan_op(t.clone()).unwrap().sum();
    let grads = loss.backward();
    assert!(t.a.grad(&grads).is_some());
    assert!(t.u.grad(&grads).is_none());
}

#[test]
fn mismatched_shapes_are_errors() {
    let case = Case::random(shape(1, 2, 2, 9, 3), 8);
    let device = Device::default();
    let mut t = case.tensors(&device, false);
    t.d = Tensor::zeros([3], &device);
    assert!(matches!(
        selective_scan_op(t.clone()),
        Err(ScanOpError::Shape(_))
    ));
    let mut t = case.tensors(&device, false);
    t.b = Tensor::zeros([1, 3, 9, 3], &device);
    assert!(matches!(selective_scan_op(t), Err(ScanOpError::Shape(_))));
}

/// Direction `k`'s scan order of row-major `[B, C, H·W]` maps, with Burn ops (as SS2D did
/// before the op took the map itself).
fn burn_order(m: Tensor<3>, k: usize, h: usize, w: usize) -> Tensor<3> {
    let [b, c, l] = m.dims();
    let cols = |t: Tensor<3>| t.reshape([b, c, h, w]).swap_dims(2, 3).reshape([b, c, l]);
    match k {
        0 => m,
        1 => cols(m),
        2 => m.flip([2]),
        _ => cols(m).flip([2]),
    }
}

/// The inverse of [`burn_order`].
fn burn_unorder(s: Tensor<3>, k: usize, h: usize, w: usize) -> Tensor<3> {
    let [b, c, l] = s.dims();
    let uncols = |t: Tensor<3>| t.reshape([b, c, w, h]).swap_dims(2, 3).reshape([b, c, l]);
    match k {
        0 => s,
        1 => uncols(s),
        2 => s.flip([2]),
        _ => uncols(s.flip([2])),
    }
}

/// SS2D's op against its definition written with Burn ops: Δ = softplus(b_Δ + W_Δ dt) per
/// direction, each direction's sequences laid out by Burn (transpose, flip), the naive
/// reference scan, the outputs mapped back and summed. Ten channels: one AVX2 block and two
/// on the portable path.
#[test]
fn ss2d_op_equals_four_sequence_scans_laid_out_with_burn_ops() {
    use super::ss2d::{Ss2dTensors, ss2d_scan_op};
    let (bs, e, h, w, n, r, k) = (2, 10, 3, 5, 4, 2, 4);
    let (l, pd) = (h * w, r + 2 * n);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut v = |len: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..len).map(|_| rng.random_range(lo..hi)).collect()
    };
    let x = v(bs * l * e, -1.0, 1.0);
    let proj = v(bs * l * k * pd, -1.0, 1.0);
    let dt_w = v(k * e * r, -1.0, 1.0);
    let dt_b = v(k * e, -5.0, -1.0);
    let a = v(k * e * n, -8.0, -0.5);
    let d = v(k * e, -1.0, 1.0);
    let wts = v(bs * l * e, -1.0, 1.0);
    let device = Device::default().autodiff();
    let inputs = || Ss2dTensors {
        u: leaf(&x, [bs, l, e], &device, true),
        proj: leaf(&proj, [bs, l, k * pd], &device, true),
        dt_weight: leaf(&dt_w, [k, e, r], &device, true),
        dt_bias: leaf(&dt_b, [k, e], &device, true),
        a: leaf(&a, [k * e, n], &device, true),
        d: leaf(&d, [k * e], &device, true),
        height: h,
        width: w,
    };
    let weights = Tensor::<3>::from_data(TensorData::new(wts.clone(), [bs, l, e]), &device);
    let grads_of = |t: &Ss2dTensors, y: Tensor<3>| {
        let g = (y.clone() * weights.clone()).sum().backward();
        (
            values(y.detach()),
            [
                grad_values("u", t.u.grad(&g)),
                grad_values("proj", t.proj.grad(&g)),
                grad_values("dt_weight", t.dt_weight.grad(&g)),
                grad_values("dt_bias", t.dt_bias.grad(&g)),
                grad_values("a", t.a.grad(&g)),
                grad_values("d", t.d.grad(&g)),
            ],
        )
    };
    let t = inputs();
    let (y_op, g_op) = grads_of(&t, ss2d_scan_op(t.clone()).unwrap());

    let t = inputs();
    let map = t.u.clone().swap_dims(1, 2); // [B, E, L]
    let mut us = Vec::new();
    let mut deltas = Vec::new();
    let mut bs_k = Vec::new();
    let mut cs_k = Vec::new();
    for i in 0..k {
        let p = t.proj.clone().narrow(2, i * pd, pd); // [B, L, R + 2N]
        let wk = t.dt_weight.clone().narrow(0, i, 1).reshape([e, r]);
        let bias = t.dt_bias.clone().narrow(0, i, 1).reshape([1, 1, e]);
        let raw = p
            .clone()
            .narrow(2, 0, r)
            .matmul(wk.transpose().unsqueeze_dim::<3>(0))
            + bias;
        us.push(burn_order(map.clone(), i, h, w));
        deltas.push(burn_order(raw.swap_dims(1, 2), i, h, w));
        let time_major = |m: Tensor<3>| {
            burn_order(m.swap_dims(1, 2), i, h, w)
                .swap_dims(1, 2)
                .unsqueeze_dim::<4>(1)
        };
        bs_k.push(time_major(p.clone().narrow(2, r, n)));
        cs_k.push(time_major(p.narrow(2, r + n, n)));
    }
    let seq = ScanTensors {
        u: Tensor::cat(us, 1),
        delta: Tensor::cat(deltas, 1),
        a: t.a.clone(),
        b: Tensor::cat(bs_k, 1),
        c: Tensor::cat(cs_k, 1),
        d: t.d.clone(),
        delta_softplus: true,
    };
    let ys = selective_scan_reference(&seq)
        .unwrap()
        .reshape([bs, k, e, l]);
    let y_ref = (0..k)
        .map(|i| burn_unorder(ys.clone().narrow(1, i, 1).reshape([bs, e, l]), i, h, w))
        .reduce(|p, q| p + q)
        .unwrap()
        .swap_dims(1, 2);
    let (y_want, g_want) = grads_of(&t, y_ref);

    let err = max_rel_err(&y_op, &y_want);
    assert!(err <= 1e-4, "forward: error {err}");
    for (name, (go, gw)) in ["u", "proj", "dt_weight", "dt_bias", "a", "d"]
        .iter()
        .zip(g_op.iter().zip(&g_want))
    {
        let err = max_rel_err(go, gw);
        assert!(err <= 1e-3, "∂/∂{name}: error {err}");
    }
    // A map that does not fit the positions is refused by name.
    let mut bad = inputs();
    bad.height = 4;
    assert!(matches!(ss2d_scan_op(bad), Err(ScanOpError::Shape(_))));
}

/// The SiLU op against Burn's `silu`: values and the gradient, on an autodiff device and a
/// plain one, over a range with saturated tails, on a 4-D tensor that comes back in its shape.
#[test]
fn silu_op_matches_burns_silu_and_its_gradient() {
    use super::silu::silu_op;
    use burn::tensor::activation::silu;
    let dims = [2, 3, 4, 5];
    let n: usize = dims.iter().product();
    let xs: Vec<f32> = (0..n).map(|i| (i as f32 - 60.0) * 0.45).collect();
    let ws: Vec<f32> = (0..n).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
    let device = Device::default().autodiff();
    let run = |f: &dyn Fn(Tensor<4>) -> Tensor<4>| {
        let x = leaf(&xs, dims, &device, true);
        let y = f(x.clone());
        assert_eq!(y.dims(), dims);
        let w = Tensor::<4>::from_data(TensorData::new(ws.clone(), dims), &device);
        let g = (y.clone() * w).sum().backward();
        (values(y.detach()), grad_values("x", x.grad(&g)))
    };
    let (y_op, g_op) = run(&|x| silu_op(x).unwrap());
    let (y_ref, g_ref) = run(&|x| silu(x));
    let e = max_rel_err(&y_op, &y_ref);
    assert!(e <= 1e-6, "forward: error {e}");
    let e = max_rel_err(&g_op, &g_ref);
    assert!(e <= 1e-5, "gradient: error {e}");
    let plain = Device::default();
    let x = Tensor::<4>::from_data(TensorData::new(xs.clone(), dims), &plain);
    assert_eq!(values(silu_op(x).unwrap()), y_op);
}
