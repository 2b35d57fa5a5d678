//! The selective scan of [`super::scan`] as a Burn operation: forward and backward both run the
//! plain-Rust kernel on host buffers, so inference and training share one implementation.
//!
//! On a plain device the op reads its inputs back (`into_data`), scans and uploads `y`. On an
//! autodiff device it unwraps the inner backend's primitives, records one graph node with six
//! parents whose state is the host copy of the inputs, and its backward calls
//! [`selective_scan_backward`] on the incoming gradient. One node instead of `~10 · L` tensor
//! ops keeps both the graph and the dispatch cost flat in L (NOTES.md, "Selective scan").

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, DispatchKindConversion, DispatchTensor, TensorMetadata};
use burn::tensor::{Tensor, TensorData};
use thiserror::Error;

use super::scan::softplus::{softplus_grad_in_place, softplus_in_place};
use ss2d::Ss2dOrders;

pub mod ss2d;
use super::scan::{ScanBuffers, ScanError, ScanShape, selective_scan, selective_scan_backward};

/// Why the scan op could not run.
#[derive(Debug, Error)]
pub enum ScanOpError {
    /// Input shapes that do not fit together.
    #[error("selective scan op: {0}")]
    Shape(String),
    /// The kernel refused its buffers.
    #[error(transparent)]
    Kernel(#[from] ScanError),
    /// A tensor could not be read back to the host as f32.
    #[error("selective scan op: reading {name}: {msg}")]
    Read {
        /// Which input.
        name: &'static str,
        /// The backend's message.
        msg: String,
    },
    /// An autodiff tensor on a backend this op was not compiled for.
    #[error("selective scan op: no autodiff support for this backend: {0}")]
    Backend(String),
}

/// How the op's tensors are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanLayout {
    /// K·E independent sequences, as the kernel reads them (the shapes below).
    Sequences,
    /// SS2D over a `height` × `width` map: `u` is the map itself, [B, E, H·W] row-major, and
    /// Δ, B and C are given at row-major positions, Δ [B, 4·E, L] and B, C [B, 4, N, L]
    /// (channel-major, as the projection gives them). The op scans each of the four orders of
    /// [`ss2d::Ss2dOrders`] and returns the sum of their outputs at row-major positions,
    /// [B, E, L].
    Map {
        /// H.
        height: usize,
        /// W.
        width: usize,
    },
}

impl ScanLayout {
    /// The SS2D scan orders of a map layout; `None` for sequences.
    fn orders(self) -> Option<Ss2dOrders> {
        match self {
            Self::Sequences => None,
            Self::Map { height, width } => Some(Ss2dOrders::new(height, width)),
        }
    }
}

/// The six inputs of a selective scan as tensors, in the layouts of [`ScanInputs`] (or of
/// [`ScanLayout::Map`]).
#[derive(Debug, Clone)]
pub struct ScanTensors {
    /// Input sequence, shape [B, K·E, L].
    pub u: Tensor<3>,
    /// Step sizes Δ (> 0), shape [B, K·E, L]; with `delta_softplus`, their pre-activation x
    /// (Δ = softplus(x)).
    pub delta: Tensor<3>,
    /// State matrix A (negative), shape [K·E, N].
    pub a: Tensor<2>,
    /// Input projections B_t, time-major, shape [B, K, L, N].
    pub b: Tensor<4>,
    /// Output projections C_t, time-major, shape [B, K, L, N].
    pub c: Tensor<4>,
    /// Skip D, shape [K·E].
    pub d: Tensor<1>,
    /// Whether the op applies softplus to `delta` itself (and its derivative in the
    /// backward), which saves Burn's two elementwise passes and their libm calls.
    pub delta_softplus: bool,
    /// The layout of the tensors.
    pub layout: ScanLayout,
}

impl ScanTensors {
    /// The scan sizes these tensors describe, checked against each other.
    pub fn shape(&self) -> Result<ScanShape, ScanOpError> {
        let [batch, ke, len] = self.delta.dims();
        let [bb, groups, b2, b3] = self.b.dims();
        let (bl, state) = match self.layout {
            ScanLayout::Sequences => (b2, b3),
            ScanLayout::Map { .. } => (b3, b2),
        };
        let bad = |what: String| Err(ScanOpError::Shape(what));
        if groups == 0 || ke % groups != 0 {
            return bad(format!("{ke} channels do not split into {groups} groups"));
        }
        let shape = ScanShape {
            batch,
            groups,
            channels: ke / groups,
            len,
            state,
        };
        if (bb, bl) != (batch, len) {
            return bad(format!(
                "b is {:?}, delta is {:?}",
                self.b.dims(),
                self.delta.dims()
            ));
        }
        let (u_dims, bc_dims) = match self.layout {
            ScanLayout::Sequences => (vec![batch, ke, len], vec![batch, groups, len, state]),
            ScanLayout::Map { height, width } => {
                if groups != ss2d::DIRECTIONS || height * width != len {
                    return bad(format!(
                        "an SS2D map of {height}×{width} needs {} groups and L = {}, got {groups} and {len}",
                        ss2d::DIRECTIONS,
                        height * width
                    ));
                }
                (
                    vec![batch, shape.channels, len],
                    vec![batch, groups, state, len],
                )
            }
        };
        for (name, got, want) in [
            ("u", self.u.dims().to_vec(), u_dims),
            ("a", self.a.dims().to_vec(), vec![ke, state]),
            ("c", self.c.dims().to_vec(), bc_dims),
            ("d", self.d.dims().to_vec(), vec![ke]),
        ] {
            if got != want {
                return bad(format!("{name} is {got:?}, expected {want:?}"));
            }
        }
        Ok(shape)
    }
}

/// Reads a tensor back as f32 values in row-major order.
fn host<const D: usize>(name: &'static str, t: Tensor<D>) -> Result<Vec<f32>, ScanOpError> {
    let read = |msg: String| ScanOpError::Read { name, msg };
    let data = t.try_into_data().map_err(|e| read(format!("{e:?}")))?;
    data.try_into_vec_as::<f32>()
        .map_err(|e| read(format!("{e:?}")))
}

/// The kernel's buffers, in scan order, from the op's inputs read back as `raw` (u, Δ, A, B, C,
/// D in the op's layout).
fn scan_buffers(
    shape: ScanShape,
    orders: Option<&Ss2dOrders>,
    softplus: bool,
    raw: [Vec<f32>; 6],
) -> ScanBuffers {
    let [mut u, mut delta, a, mut b, mut c, d] = raw;
    if let Some(orders) = orders {
        let (bs, e, n) = (shape.batch, shape.channels, shape.state);
        u = orders.gather_map(&u, bs, e);
        delta = orders.gather_seq(&delta, bs, e);
        b = orders.gather_bc(&b, bs, n);
        c = orders.gather_bc(&c, bs, n);
    }
    if softplus {
        softplus_in_place(&mut delta);
    }
    ScanBuffers {
        shape,
        u,
        delta,
        a,
        b,
        c,
        d,
    }
}

/// The kernel's `y` (scan order) in the op's layout, with its dims.
fn output(shape: ScanShape, orders: Option<&Ss2dOrders>, y: Vec<f32>) -> (Vec<f32>, [usize; 3]) {
    match orders {
        None => (y, [shape.batch, shape.total_channels(), shape.len]),
        Some(orders) => {
            let y = orders.scatter_sum(&y, shape.batch, shape.channels);
            (y, [shape.batch, shape.channels, shape.len])
        }
    }
}

fn read_all(
    t: ScanTensors,
    shape: ScanShape,
    orders: Option<&Ss2dOrders>,
) -> Result<ScanBuffers, ScanOpError> {
    let raw = [
        host("u", t.u)?,
        host("delta", t.delta)?,
        host("a", t.a)?,
        host("b", t.b)?,
        host("c", t.c)?,
        host("d", t.d)?,
    ];
    Ok(scan_buffers(shape, orders, t.delta_softplus, raw))
}

/// The selective scan `y_t = C_tᵀ h_t + D u_t`, `h_t = exp(Δ_t A) ⊙ h_{t−1} + Δ_t B_t u_t`, as a
/// differentiable Burn op on any device.
///
/// Input shapes as in [`ScanTensors`]; output `y` of shape [B, K·E, L] on the inputs' device.
/// Under autodiff, gradients reach all six inputs.
pub fn selective_scan_op(t: ScanTensors) -> Result<Tensor<3>, ScanOpError> {
    let shape = t.shape()?;
    if !t.u.device().is_autodiff() {
        let device = t.u.device();
        let orders = t.layout.orders();
        let host = read_all(t, shape, orders.as_ref())?;
        let (y, dims) = output(shape, orders.as_ref(), selective_scan(&host.view())?);
        return Ok(Tensor::from_data(TensorData::new(y, dims), &device));
    }
    autodiff_dispatch(t, shape)
}

/// Tries each compiled-in inner backend and checkpointing strategy in turn: the autodiff
/// primitive is typed by both, and the dispatch tensor only says which at run time.
// NdArray is deprecated upstream; DESIGN.md keeps its feature for compatibility.
#[cfg_attr(feature = "ndarray", allow(deprecated))]
fn autodiff_dispatch(t: ScanTensors, shape: ScanShape) -> Result<Tensor<3>, ScanOpError> {
    macro_rules! try_backend {
        ($b:ty) => {
            if let Some(y) = scan_autodiff::<$b, NoCheckpointing>(&t, shape)? {
                return Ok(y);
            }
            if let Some(y) = scan_autodiff::<$b, BalancedCheckpointing>(&t, shape)? {
                return Ok(y);
            }
        };
    }
    // Not gated on this crate's `flex` feature: the workspace dependency enables burn's flex
    // unconditionally, so flex tensors exist in every build (the default device among them).
    try_backend!(burn::backend::Flex);
    #[cfg(feature = "ndarray")]
    try_backend!(burn::backend::NdArray);
    #[cfg(any(feature = "wgpu", feature = "cuda"))]
    try_backend!(burn::backend::Cube);
    Err(ScanOpError::Backend(format!("{:?}", t.u.device())))
}

/// Unwraps one autodiff input: `None` when it lives on another backend or strategy.
fn unwrap_ad<B, C, const D: usize>(t: &Tensor<D>) -> Option<FloatTensor<Autodiff<B, C>>>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor: DispatchKindConversion<Autodiff<B, C>>,
{
    // The clone is a handle copy; a failed downcast must not consume the caller's tensor.
    t.clone().try_into_primitive::<Autodiff<B, C>>().ok()
}

/// The op on `Autodiff<B, C>`; `Ok(None)` when the inputs are not on that backend.
fn scan_autodiff<B, C>(t: &ScanTensors, shape: ScanShape) -> Result<Option<Tensor<3>>, ScanOpError>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor: DispatchKindConversion<B> + DispatchKindConversion<Autodiff<B, C>>,
{
    let Some(u) = unwrap_ad::<B, C, 3>(&t.u) else {
        return Ok(None);
    };
    let missing = |name| ScanOpError::Backend(format!("{name} is not on the backend of u"));
    let delta = unwrap_ad::<B, C, 3>(&t.delta).ok_or_else(|| missing("delta"))?;
    let a = unwrap_ad::<B, C, 2>(&t.a).ok_or_else(|| missing("a"))?;
    let b = unwrap_ad::<B, C, 4>(&t.b).ok_or_else(|| missing("b"))?;
    let c = unwrap_ad::<B, C, 4>(&t.c).ok_or_else(|| missing("c"))?;
    let d = unwrap_ad::<B, C, 1>(&t.d).ok_or_else(|| missing("d"))?;
    let (u, gu) = u.into_parts();
    let (delta, gdelta) = delta.into_parts();
    let (a, ga) = a.into_parts();
    let (b, gb) = b.into_parts();
    let (c, gc) = c.into_parts();
    let (d, gd) = d.into_parts();
    let device = u.device();
    // The inner primitives as plain tensors, only to read them back synchronously.
    let raw = [
        host("u", Tensor::<3>::from_primitive::<B>(u))?,
        host("delta", Tensor::<3>::from_primitive::<B>(delta))?,
        host("a", Tensor::<2>::from_primitive::<B>(a))?,
        host("b", Tensor::<4>::from_primitive::<B>(b))?,
        host("c", Tensor::<4>::from_primitive::<B>(c))?,
        host("d", Tensor::<1>::from_primitive::<B>(d))?,
    ];
    // Built once here; the backward scatters its gradients through the same orders.
    let orders = t.layout.orders();
    let host = scan_buffers(shape, orders.as_ref(), t.delta_softplus, raw);
    let (y, dims) = output(shape, orders.as_ref(), selective_scan(&host.view())?);
    let y = B::float_from_data(TensorData::new(y, dims), &device);
    let backward = ScanBackward {
        softplus: t.delta_softplus,
        orders,
    };
    let out = match backward
        .prepare::<C>([gu, gdelta, ga, gb, gc, gd])
        // The kernel is the expensive part: keep its output, never recompute it.
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(host, y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    };
    Ok(Some(Tensor::<3>::from_primitive::<Autodiff<B, C>>(out)))
}

/// The same scan written naively, one Burn op per time step: the reference the op is tested
/// and benchmarked against (slow: ~12 ops and a graph node each per step).
///
/// Input shapes as in [`ScanTensors`] (checked); output `y` of shape [B, K·E, L].
pub fn selective_scan_reference(t: &ScanTensors) -> Result<Tensor<3>, ScanOpError> {
    let s = t.shape()?;
    if t.layout != ScanLayout::Sequences {
        return Err(ScanOpError::Shape(
            "the reference scans sequences; lay an SS2D map out as sequences first".into(),
        ));
    }
    let (bs, k, e, l, n, ke) = (
        s.batch,
        s.groups,
        s.channels,
        s.len,
        s.state,
        s.total_channels(),
    );
    let device = t.u.device();
    let delta = if t.delta_softplus {
        burn::tensor::activation::softplus(t.delta.clone(), 1.0)
    } else {
        t.delta.clone()
    };
    let a = t.a.clone().unsqueeze_dim::<3>(0); // [1, KE, N]
    let d = t.d.clone().reshape([1, ke, 1]);
    // B_t, C_t of a group, shared by its E channels: [B, K, 1, N] → [B, K·E, N].
    let per_channel = |x: &Tensor<4>, step: usize| {
        x.clone()
            .slice([0..bs, 0..k, step..step + 1, 0..n])
            .expand([bs, k, e, n])
            .reshape([bs, ke, n])
    };
    if l == 0 {
        return Ok(Tensor::zeros([bs, ke, 0], &device));
    }
    let mut h = Tensor::<3>::zeros([bs, ke, n], &device);
    let mut ys = Vec::with_capacity(l);
    for step in 0..l {
        let dt = delta.clone().slice([0..bs, 0..ke, step..step + 1]); // [B, KE, 1]
        let ut = t.u.clone().slice([0..bs, 0..ke, step..step + 1]);
        let bt = per_channel(&t.b, step);
        let ct = per_channel(&t.c, step);
        h = (dt.clone() * a.clone()).exp() * h + (dt * ut.clone()) * bt;
        ys.push((ct * h.clone()).sum_dim(2) + ut * d.clone());
    }
    Ok(Tensor::cat(ys, 2))
}

/// The backward node of the scan: parents u, Δ, A, B, C, D in that order.
#[derive(Debug)]
struct ScanBackward {
    /// Whether the Δ parent is softplus's pre-activation.
    softplus: bool,
    /// The parents' SS2D scan orders, for a map layout.
    orders: Option<Ss2dOrders>,
}

impl<B> Backward<B, 6> for ScanBackward
where
    B: Backend,
    DispatchTensor: DispatchKindConversion<B>,
{
    type State = ScanBuffers;

    fn backward(self, ops: Ops<ScanBuffers, 6>, grads: &mut Gradients, _: &mut Checkpointer) {
        let dy = grads.consume::<B>(&ops.node);
        let device = dy.device();
        let host_in = ops.state;
        // The forward checked every shape and the gradient has y's shape, so failures here are
        // broken invariants of this module, not bad input; the Backward trait cannot return them.
        let dy = match host("dy", Tensor::<3>::from_primitive::<B>(dy)) {
            Ok(v) => v,
            Err(e) => panic!("selective scan backward: {e}"),
        };
        let s = host_in.shape;
        let orders = self.orders;
        // The map's gradient reaches every direction, each in its own order.
        let dy = match &orders {
            Some(o) => o.gather_map(&dy, s.batch, s.channels),
            None => dy,
        };
        let mut g = match selective_scan_backward(&host_in.view(), &dy) {
            Ok(g) => g,
            Err(e) => panic!("selective scan backward: {e}"),
        };
        if self.softplus {
            softplus_grad_in_place(&mut g.delta, &host_in.delta);
        }
        let ke = s.total_channels();
        let seq = vec![s.batch, ke, s.len];
        let parts: [(Vec<f32>, Vec<usize>); 6] = match &orders {
            None => {
                let bkln = vec![s.batch, s.groups, s.len, s.state];
                [
                    (g.u, seq.clone()),
                    (g.delta, seq),
                    (g.a, vec![ke, s.state]),
                    (g.b, bkln.clone()),
                    (g.c, bkln),
                    (g.d, vec![ke]),
                ]
            }
            Some(o) => {
                let bknl = vec![s.batch, s.groups, s.state, s.len];
                let (bs, e, n) = (s.batch, s.channels, s.state);
                [
                    (o.scatter_sum(&g.u, bs, e), vec![bs, e, s.len]),
                    (o.scatter_seq(&g.delta, bs, e), seq),
                    (g.a, vec![ke, s.state]),
                    (o.scatter_bc(&g.b, bs, n), bknl.clone()),
                    (o.scatter_bc(&g.c, bs, n), bknl),
                    (g.d, vec![ke]),
                ]
            }
        };
        for (parent, (values, dims)) in ops.parents.into_iter().zip(parts) {
            if let Some(node) = parent {
                let grad = B::float_from_data(TensorData::new(values, dims), &device);
                grads.register::<B>(node.id, grad);
            }
        }
    }
}

#[cfg(test)]
mod tests;
