//! The selective scan of [`super::scan`] as Burn operations: forward and backward both run the
//! plain-Rust kernel on host buffers, so inference and training share one implementation.
//! [`selective_scan_op`] scans sequences; [`ss2d::ss2d_scan_op`] is SS2D's four-direction scan
//! over a channels-last map, which the network uses.
//!
//! On a plain device the op reads its inputs back (`into_data`), scans and uploads `y`. On an
//! autodiff device it unwraps the inner backend's primitives, records one graph node with six
//! parents whose state is the host copy of the inputs, and its backward calls
//! [`selective_scan_backward`] on the incoming gradient. One node instead of `~10 · L` tensor ops
//! keeps both the graph and the dispatch cost flat in L (docs/DESIGN.md, Facts for contributors).

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, DispatchKindConversion, DispatchTensor, TensorMetadata};
use burn::tensor::{Tensor, TensorData};
use thiserror::Error;

use super::scan::softplus::{softplus_grad_in_place, softplus_in_place};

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

/// The six inputs of a selective scan as tensors, in the layouts of
/// [`super::scan::ScanInputs`].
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
}

impl ScanTensors {
    /// The scan sizes these tensors describe, checked against each other.
    pub fn shape(&self) -> Result<ScanShape, ScanOpError> {
        let [batch, ke, len] = self.delta.dims();
        let [bb, groups, bl, state] = self.b.dims();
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
        for (name, got, want) in [
            ("u", self.u.dims().to_vec(), vec![batch, ke, len]),
            ("a", self.a.dims().to_vec(), vec![ke, state]),
            ("c", self.c.dims().to_vec(), vec![batch, groups, len, state]),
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

/// The kernel's buffers from the op's inputs read back as `raw` (u, Δ, A, B, C, D).
fn scan_buffers(shape: ScanShape, softplus: bool, raw: [Vec<f32>; 6]) -> ScanBuffers {
    let [u, mut delta, a, b, c, d] = raw;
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

/// Runs `$op::<B, C>(args…)` for each compiled-in inner backend B and checkpointing strategy
/// C until one accepts the inputs: the autodiff primitive is typed by both, and the dispatch
/// tensor only says which at run time. `$first` names the input whose device is reported when
/// none does.
macro_rules! autodiff_dispatch {
    ($op:ident($($arg:expr),*), $first:expr) => {{
        macro_rules! try_backend {
            ($b:ty) => {
                if let Some(y) = $op::<$b, NoCheckpointing>($($arg),*)? {
                    return Ok(y);
                }
                if let Some(y) = $op::<$b, BalancedCheckpointing>($($arg),*)? {
                    return Ok(y);
                }
            };
        }
        // Not gated on this crate's `flex` feature: the workspace dependency enables burn's
        // flex unconditionally, so flex tensors exist in every build (the default device
        // among them).
        try_backend!(burn::backend::Flex);
        // NdArray is deprecated upstream; the feature is kept for compatibility (docs/DESIGN.md,
        // Network).
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        {
            try_backend!(burn::backend::NdArray);
        }
        #[cfg(any(feature = "wgpu", feature = "cuda"))]
        try_backend!(burn::backend::Cube);
        Err(ScanOpError::Backend(format!("{:?}", $first.device())))
    }};
}

pub mod silu;
pub mod ss2d;

/// The selective scan `y_t = C_tᵀ h_t + D u_t`, `h_t = exp(Δ_t A) ⊙ h_{t−1} + Δ_t B_t u_t`, as a
/// differentiable Burn op on any device.
///
/// Input shapes as in [`ScanTensors`]; output `y` of shape [B, K·E, L] on the inputs' device.
/// Under autodiff, gradients reach all six inputs.
pub fn selective_scan_op(t: ScanTensors) -> Result<Tensor<3>, ScanOpError> {
    let shape = t.shape()?;
    if !t.u.device().is_autodiff() {
        let device = t.u.device();
        let raw = [
            host("u", t.u)?,
            host("delta", t.delta)?,
            host("a", t.a)?,
            host("b", t.b)?,
            host("c", t.c)?,
            host("d", t.d)?,
        ];
        let host = scan_buffers(shape, t.delta_softplus, raw);
        let y = selective_scan(&host.view())?;
        let dims = [shape.batch, shape.total_channels(), shape.len];
        return Ok(Tensor::from_data(TensorData::new(y, dims), &device));
    }
    autodiff_dispatch!(scan_autodiff(&t, shape), t.u)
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

/// One parent of a host op on `Autodiff<B, C>`, read back.
pub(crate) struct Parent<B: Backend> {
    /// Its place in the graph.
    guard: NodeGuard,
    /// Its values on the host.
    values: Vec<f32>,
    /// Its inner device.
    device: B::Device,
}

/// Unwraps and reads one parent; `Ok(None)` when it is not on `Autodiff<B, C>`.
pub(crate) fn parent<B, C, const D: usize>(
    name: &'static str,
    t: &Tensor<D>,
) -> Result<Option<Parent<B>>, ScanOpError>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor: DispatchKindConversion<B> + DispatchKindConversion<Autodiff<B, C>>,
{
    let Some(ad) = unwrap_ad::<B, C, D>(t) else {
        return Ok(None);
    };
    let (inner, guard) = ad.into_parts();
    let device = inner.device();
    // The inner primitive as a plain tensor, only to read it back synchronously.
    let values = host(name, Tensor::<D>::from_primitive::<B>(inner))?;
    Ok(Some(Parent {
        guard,
        values,
        device,
    }))
}

/// A host op's parents read back, all on the backend of the first.
pub(crate) struct Parents<B: Backend, const N: usize> {
    /// Their places in the graph, in order.
    guards: [NodeGuard; N],
    /// Their values, in order.
    values: [Vec<f32>; N],
    /// The first parent's inner device.
    device: B::Device,
}

/// Reads every parent: `Ok(None)` when the first is not on this backend, an error naming the
/// parent when a later one is not where the first is.
pub(crate) fn parents<B: Backend, const N: usize>(
    read: [Result<Option<Parent<B>>, ScanOpError>; N],
    names: [&'static str; N],
) -> Result<Option<Parents<B, N>>, ScanOpError> {
    let mut guards = Vec::with_capacity(N);
    let mut values = Vec::with_capacity(N);
    let mut device = None;
    for (i, (p, name)) in read.into_iter().zip(names).enumerate() {
        match p? {
            Some(p) => {
                guards.push(p.guard);
                values.push(p.values);
                device.get_or_insert(p.device);
            }
            None if i == 0 => return Ok(None),
            None => {
                return Err(ScanOpError::Backend(format!(
                    "{name} is not on the backend of {}",
                    names[0]
                )));
            }
        }
    }
    let count = || ScanOpError::Backend(format!("expected {N} parents"));
    Ok(Some(Parents {
        guards: guards.try_into().map_err(|_| count())?,
        values: values.try_into().map_err(|_| count())?,
        device: device.ok_or_else(count)?,
    }))
}

/// Records a host op's output `y` as a graph node whose backward is `backward`, keeping
/// `state` for it when any parent is tracked.
pub(crate) fn record<B, C, BO, const N: usize>(
    backward: BO,
    guards: [NodeGuard; N],
    state: BO::State,
    y: Vec<f32>,
    dims: [usize; 3],
    device: &B::Device,
) -> Tensor<3>
where
    B: Backend,
    C: CheckpointStrategy,
    BO: Backward<B, N>,
    DispatchTensor: DispatchKindConversion<Autodiff<B, C>>,
{
    let y = B::float_from_data(TensorData::new(y, dims), device);
    let out = match backward
        .prepare::<C>(guards)
        // The kernel is the expensive part: keep its output, never recompute it.
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state, y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    };
    Tensor::<3>::from_primitive::<Autodiff<B, C>>(out)
}

/// The op on `Autodiff<B, C>`; `Ok(None)` when the inputs are not on that backend.
fn scan_autodiff<B, C>(t: &ScanTensors, shape: ScanShape) -> Result<Option<Tensor<3>>, ScanOpError>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor: DispatchKindConversion<B> + DispatchKindConversion<Autodiff<B, C>>,
{
    let Some(p) = parents::<B, 6>(
        [
            parent::<B, C, 3>("u", &t.u),
            parent::<B, C, 3>("delta", &t.delta),
            parent::<B, C, 2>("a", &t.a),
            parent::<B, C, 4>("b", &t.b),
            parent::<B, C, 4>("c", &t.c),
            parent::<B, C, 1>("d", &t.d),
        ],
        ["u", "delta", "a", "b", "c", "d"],
    )?
    else {
        return Ok(None);
    };
    let host = scan_buffers(shape, t.delta_softplus, p.values);
    let y = selective_scan(&host.view())?;
    let dims = [shape.batch, shape.total_channels(), shape.len];
    let backward = ScanBackward {
        softplus: t.delta_softplus,
    };
    Ok(Some(record::<B, C, _, 6>(
        backward, p.guards, host, y, dims, &p.device,
    )))
}

/// The same scan written naively, one Burn op per time step: the reference the op is tested
/// and benchmarked against (slow: ~12 ops and a graph node each per step).
///
/// Input shapes as in [`ScanTensors`] (checked); output `y` of shape [B, K·E, L].
pub fn selective_scan_reference(t: &ScanTensors) -> Result<Tensor<3>, ScanOpError> {
    let s = t.shape()?;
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
}

impl<B> Backward<B, 6> for ScanBackward
where
    B: Backend,
    DispatchTensor: DispatchKindConversion<B>,
{
    type State = ScanBuffers;

    fn backward(self, ops: Ops<ScanBuffers, 6>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (dy, device) = incoming::<B, _, 6>(&ops, grads, "selective scan");
        let host_in = &ops.state;
        let s = host_in.shape;
        let mut g = match selective_scan_backward(&host_in.view(), &dy) {
            Ok(g) => g,
            Err(e) => panic!("selective scan backward: {e}"),
        };
        if self.softplus {
            softplus_grad_in_place(&mut g.delta, &host_in.delta);
        }
        let ke = s.total_channels();
        let seq = vec![s.batch, ke, s.len];
        let bkln = vec![s.batch, s.groups, s.len, s.state];
        let parts = [
            (g.u, seq.clone()),
            (g.delta, seq),
            (g.a, vec![ke, s.state]),
            (g.b, bkln.clone()),
            (g.c, bkln),
            (g.d, vec![ke]),
        ];
        register_grads::<B, 6>(ops.parents.map(|p| p.map(|n| n.id)), parts, &device, grads);
    }
}

/// The gradient reaching a host op's node, read back, and the device it lives on.
///
/// # Panics
/// If it cannot be read back: the forward checked every shape and the gradient has the
/// output's, so that is a broken invariant of the op (`what`), and the Backward trait cannot
/// return an error.
pub(crate) fn incoming<B, S, const N: usize>(
    ops: &Ops<S, N>,
    grads: &mut Gradients,
    what: &str,
) -> (Vec<f32>, B::Device)
where
    B: Backend,
    DispatchTensor: DispatchKindConversion<B>,
{
    let dy = grads.consume::<B>(&ops.node);
    let device = dy.device();
    match host("dy", Tensor::<3>::from_primitive::<B>(dy)) {
        Ok(v) => (v, device),
        Err(e) => panic!("{what} backward: {e}"),
    }
}

/// Registers each tracked parent's gradient (host values and dims) on `device`.
pub(crate) fn register_grads<B, const N: usize>(
    parents: [Option<NodeId>; N],
    parts: [(Vec<f32>, Vec<usize>); N],
    device: &B::Device,
    grads: &mut Gradients,
) where
    B: Backend,
{
    for (parent, (values, dims)) in parents.into_iter().zip(parts) {
        if let Some(id) = parent {
            let grad = B::float_from_data(TensorData::new(values, dims), device);
            grads.register::<B>(id, grad);
        }
    }
}

#[cfg(test)]
mod tests;
