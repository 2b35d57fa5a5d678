//! SS2D's four-direction scan ([`crate::model::scan::map`]) as a Burn op: the map and the
//! per-position projections come in channels last, as the block's linear layers give them, and
//! Δ's low-rank projection and softplus happen inside, so Burn never materializes a
//! `[B, K·E, L]` tensor of Δ, nor the four reordered copies of the map and their inverses.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::{Backend, DispatchKindConversion, DispatchTensor};
use burn::tensor::{Tensor, TensorData};

pub use crate::model::scan::map::DIRECTIONS;
use crate::model::scan::map::{MapBuffers, MapShape, Ss2dOrders, map_backward, map_forward};

use super::{ScanOpError, host, incoming, parent, parents, record, register_grads};

/// The six inputs of SS2D's scan as tensors, in the layouts of
/// [`crate::model::scan::map::MapInputs`].
#[derive(Debug, Clone)]
pub struct Ss2dTensors {
    /// The map, channels last: [B, L, E] with L = H·W row-major.
    pub u: Tensor<3>,
    /// Per-position projections: [B, L, K·(R + 2N)], direction k's dt, B_t, C_t from k·(R + 2N).
    pub proj: Tensor<3>,
    /// W_Δ: [K, E, R].
    pub dt_weight: Tensor<3>,
    /// b_Δ: [K, E].
    pub dt_bias: Tensor<2>,
    /// State matrix A (negative): [K·E, N].
    pub a: Tensor<2>,
    /// Skip D: [K·E].
    pub d: Tensor<1>,
    /// Map height H.
    pub height: usize,
    /// Map width W.
    pub width: usize,
}

impl Ss2dTensors {
    /// The scan sizes these tensors describe, checked against each other.
    pub fn shape(&self) -> Result<MapShape, ScanOpError> {
        let [batch, len, channels] = self.u.dims();
        let [_, _, rank] = self.dt_weight.dims();
        let [_, state] = self.a.dims();
        let shape = MapShape {
            batch,
            height: self.height,
            width: self.width,
            channels,
            state,
            rank,
        };
        if shape.len() != len {
            return Err(ScanOpError::Shape(format!(
                "an SS2D map of {}×{} has {} positions, u has {len}",
                self.height,
                self.width,
                shape.len()
            )));
        }
        let ke = DIRECTIONS * channels;
        for (name, got, want) in [
            (
                "proj",
                self.proj.dims().to_vec(),
                vec![batch, len, shape.proj_width()],
            ),
            (
                "dt_weight",
                self.dt_weight.dims().to_vec(),
                vec![DIRECTIONS, channels, rank],
            ),
            (
                "dt_bias",
                self.dt_bias.dims().to_vec(),
                vec![DIRECTIONS, channels],
            ),
            ("a", self.a.dims().to_vec(), vec![ke, state]),
            ("d", self.d.dims().to_vec(), vec![ke]),
        ] {
            if got != want {
                return Err(ScanOpError::Shape(format!(
                    "{name} is {got:?}, expected {want:?}"
                )));
            }
        }
        Ok(shape)
    }
}

/// Owned host buffers from the six values read back in [`Ss2dTensors`] order.
fn buffers(shape: MapShape, raw: [Vec<f32>; 6]) -> MapBuffers {
    let [u, proj, dt_weight, dt_bias, a, d] = raw;
    MapBuffers {
        shape,
        u,
        proj,
        dt_weight,
        dt_bias,
        a,
        d,
    }
}

/// SS2D's scan: `y` [B, L, E], the sum over the four directions of the selective scan with
/// Δ = softplus(b_Δ + W_Δ dt), at row-major positions. Differentiable in all six inputs.
pub fn ss2d_scan_op(t: Ss2dTensors) -> Result<Tensor<3>, ScanOpError> {
    let shape = t.shape()?;
    if !t.u.device().is_autodiff() {
        let device = t.u.device();
        let raw = [
            host("u", t.u)?,
            host("proj", t.proj)?,
            host("dt_weight", t.dt_weight)?,
            host("dt_bias", t.dt_bias)?,
            host("a", t.a)?,
            host("d", t.d)?,
        ];
        let orders = Ss2dOrders::new(shape.height, shape.width);
        let y = map_forward(&buffers(shape, raw).view(), &orders)?;
        let dims = [shape.batch, shape.len(), shape.channels];
        return Ok(Tensor::from_data(TensorData::new(y, dims), &device));
    }
    autodiff_dispatch!(ss2d_autodiff(&t, shape), t.u)
}

/// The op on `Autodiff<B, C>`; `Ok(None)` when the inputs are not on that backend.
fn ss2d_autodiff<B, C>(t: &Ss2dTensors, shape: MapShape) -> Result<Option<Tensor<3>>, ScanOpError>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor:
        DispatchKindConversion<B> + DispatchKindConversion<burn::backend::Autodiff<B, C>>,
{
    let Some(p) = parents::<B, 6>(
        [
            parent::<B, C, 3>("u", &t.u),
            parent::<B, C, 3>("proj", &t.proj),
            parent::<B, C, 3>("dt_weight", &t.dt_weight),
            parent::<B, C, 2>("dt_bias", &t.dt_bias),
            parent::<B, C, 2>("a", &t.a),
            parent::<B, C, 1>("d", &t.d),
        ],
        ["u", "proj", "dt_weight", "dt_bias", "a", "d"],
    )?
    else {
        return Ok(None);
    };
    let host = buffers(shape, p.values);
    // Built once here; the backward reads the same orders.
    let orders = Ss2dOrders::new(shape.height, shape.width);
    let y = map_forward(&host.view(), &orders)?;
    let dims = [shape.batch, shape.len(), shape.channels];
    Ok(Some(record::<B, C, _, 6>(
        Ss2dBackward,
        p.guards,
        (host, orders),
        y,
        dims,
        &p.device,
    )))
}

/// The backward node of SS2D's scan: parents u, proj, W_Δ, b_Δ, A, D in that order.
#[derive(Debug)]
struct Ss2dBackward;

impl<B> Backward<B, 6> for Ss2dBackward
where
    B: Backend,
    DispatchTensor: DispatchKindConversion<B>,
{
    /// The inputs on the host and the map's scan orders.
    type State = (MapBuffers, Ss2dOrders);

    fn backward(
        self,
        ops: Ops<(MapBuffers, Ss2dOrders), 6>,
        grads: &mut Gradients,
        _: &mut Checkpointer,
    ) {
        let (dy, device) = incoming::<B, _, 6>(&ops, grads, "SS2D scan");
        let (host_in, orders) = &ops.state;
        // The forward checked every shape and the gradient has y's shape, so a failure here is
        // a broken invariant of this module; the Backward trait cannot return it.
        let g = match map_backward(&host_in.view(), orders, &dy) {
            Ok(g) => g,
            Err(e) => panic!("SS2D scan backward: {e}"),
        };
        let s = host_in.shape;
        let (k, e) = (DIRECTIONS, s.channels);
        let parts = [
            (g.u, vec![s.batch, s.len(), e]),
            (g.proj, vec![s.batch, s.len(), s.proj_width()]),
            (g.dt_weight, vec![k, e, s.rank]),
            (g.dt_bias, vec![k, e]),
            (g.a, vec![k * e, s.state]),
            (g.d, vec![k * e]),
        ];
        register_grads::<B, 6>(ops.parents.map(|p| p.map(|n| n.id)), parts, &device, grads);
    }
}
