//! SiLU ([`crate::model::scan::silu`]) as a Burn op on host buffers, forward and backward.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::{Backend, DispatchKindConversion, DispatchTensor};
use burn::tensor::{Tensor, TensorData};

use crate::model::scan::silu::{silu_grad_in_place, silu_in_place};

use super::{ScanOpError, host, incoming, parent, parents, record, register_grads};

/// `x·σ(x)` elementwise, differentiable, any shape.
pub fn silu_op<const D: usize>(x: Tensor<D>) -> Result<Tensor<D>, ScanOpError> {
    let dims = x.dims();
    let n = dims.iter().product::<usize>();
    // One flat run: the op is elementwise, and a contiguous reshape costs nothing.
    let flat = x.reshape([1, 1, n]);
    let y = if flat.device().is_autodiff() {
        silu_dispatch(&flat)?
    } else {
        let device = flat.device();
        let mut v = host("x", flat)?;
        silu_in_place(&mut v);
        Tensor::from_data(TensorData::new(v, [1, 1, n]), &device)
    };
    Ok(y.reshape(dims))
}

fn silu_dispatch(flat: &Tensor<3>) -> Result<Tensor<3>, ScanOpError> {
    autodiff_dispatch!(silu_autodiff(flat), flat)
}

/// The op on `Autodiff<B, C>`; `Ok(None)` when the input is not on that backend.
fn silu_autodiff<B, C>(x: &Tensor<3>) -> Result<Option<Tensor<3>>, ScanOpError>
where
    B: Backend,
    C: CheckpointStrategy,
    DispatchTensor:
        DispatchKindConversion<B> + DispatchKindConversion<burn::backend::Autodiff<B, C>>,
{
    let Some(p) = parents::<B, 1>([parent::<B, C, 3>("x", x)], ["x"])? else {
        return Ok(None);
    };
    let [values] = p.values;
    let mut y = values.clone();
    silu_in_place(&mut y);
    let dims = x.dims();
    Ok(Some(record::<B, C, _, 1>(
        SiluBackward,
        p.guards,
        values,
        y,
        dims,
        &p.device,
    )))
}

/// The backward node of SiLU; its state is the input.
#[derive(Debug)]
struct SiluBackward;

impl<B> Backward<B, 1> for SiluBackward
where
    B: Backend,
    DispatchTensor: DispatchKindConversion<B>,
{
    type State = Vec<f32>;

    fn backward(self, ops: Ops<Vec<f32>, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (mut g, device) = incoming::<B, _, 1>(&ops, grads, "SiLU");
        let dims = vec![1, 1, ops.state.len()];
        silu_grad_in_place(&mut g, &ops.state);
        register_grads::<B, 1>(
            ops.parents.map(|p| p.map(|n| n.id)),
            [(g, dims)],
            &device,
            grads,
        );
    }
}
