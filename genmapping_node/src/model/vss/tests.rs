use super::*;

fn max_abs_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

#[test]
fn ss2d_keeps_the_shape() {
    let device = Device::default();
    let ss2d = Ss2dConfig::new(8).with_d_state(4).init(&device);
    let x = Tensor::<4>::random([2, 5, 7, 8], Distribution::Normal(0.0, 1.0), &device);
    assert_eq!(ss2d.forward(x).unwrap().dims(), [2, 5, 7, 8]);
}

/// With the same parameters in all four directions, the row-major scans of xᵀ are the
/// column-major scans of x: SS2D(xᵀ) = SS2D(x)ᵀ exactly when every output is mapped back to
/// its own position. A wrong reshape or flip in the mapping breaks this on a non-square map.
#[test]
fn ss2d_commutes_with_transpose_when_directions_share_parameters() {
    let device = Device::default();
    let mut ss2d = Ss2dConfig::new(4).with_d_state(3).init(&device);
    let (k, e) = (DIRECTIONS, 4);
    let first3 = |p: &Param<Tensor<3>>| {
        let v = p.val();
        let [_, a, b] = v.dims();
        Param::from_tensor(v.narrow(0, 0, 1).repeat_dim(0, k).reshape([k, a, b]))
    };
    ss2d.x_proj = first3(&ss2d.x_proj);
    ss2d.dt_weight = first3(&ss2d.dt_weight);
    let bias = ss2d.dt_bias.val().narrow(0, 0, 1).repeat_dim(0, k);
    ss2d.dt_bias = Param::from_tensor(bias);
    let a = ss2d.a_log.val().narrow(0, 0, e).repeat_dim(0, k);
    ss2d.a_log = Param::from_tensor(a);
    // Different D per channel, the same in every direction.
    let d = Tensor::<1>::random([e], Distribution::Uniform(-1.0, 1.0), &device).repeat_dim(0, k);
    ss2d.d = Param::from_tensor(d);

    let x = Tensor::<4>::random([1, 3, 5, e], Distribution::Normal(0.0, 1.0), &device);
    let y = ss2d.forward(x.clone()).unwrap();
    let yt = ss2d.forward(x.swap_dims(1, 2)).unwrap();
    let diff = max_abs_diff(yt, y.swap_dims(1, 2));
    assert!(diff < 1e-4, "max difference {diff}");
}

#[test]
fn vss_block_keeps_the_shape() {
    let device = Device::default();
    let block = VssBlockConfig::new(6).with_d_state(4).init(&device);
    let x = Tensor::<4>::random([2, 5, 9, 6], Distribution::Normal(0.0, 1.0), &device);
    assert_eq!(block.forward(x).unwrap().dims(), [2, 5, 9, 6]);
}

#[test]
fn vss_block_trains_every_scan_parameter() {
    let device = Device::default().autodiff();
    let block = VssBlockConfig::new(4).with_d_state(4).init(&device);
    let x = Tensor::<4>::random([1, 3, 4, 4], Distribution::Normal(0.0, 1.0), &device);
    let loss = block.forward(x).unwrap().powf_scalar(2.0).sum();
    let grads = loss.backward();
    let s = &block.ss2d;
    let nonzero = |g: Option<f32>| g.is_some_and(|v| v > 0.0);
    let norm = |t: Option<Tensor<1>>| t.map(|t| t.abs().sum().into_scalar::<f32>());
    assert!(nonzero(norm(
        s.x_proj.val().grad(&grads).map(|g| g.flatten(0, 2))
    )));
    assert!(nonzero(norm(
        s.dt_weight.val().grad(&grads).map(|g| g.flatten(0, 2))
    )));
    assert!(nonzero(norm(
        s.dt_bias.val().grad(&grads).map(|g| g.flatten(0, 1))
    )));
    assert!(nonzero(norm(
        s.a_log.val().grad(&grads).map(|g| g.flatten(0, 1))
    )));
    assert!(nonzero(norm(s.d.val().grad(&grads))));
    assert!(nonzero(norm(
        block
            .conv
            .weight
            .val()
            .grad(&grads)
            .map(|g| g.flatten(0, 3))
    )));
}

#[test]
fn bad_configs_are_refused() {
    let device = Device::default();
    assert!(
        std::panic::catch_unwind(|| VssBlockConfig::new(4).with_d_conv(2).init(&device)).is_err()
    );
    assert!(std::panic::catch_unwind(|| Ss2dConfig::new(0).init(&device)).is_err());
}
