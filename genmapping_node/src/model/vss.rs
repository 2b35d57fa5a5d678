//! SS2D (the 2-D selective scan of VMamba) and the VSS block of the principal branch
//! (docs/DESIGN.md, Network; paper §III-B1).
//!
//! VSS: `x + Linear(LN(SS2D(SiLU(DWConv(Linear(LN x))))) ⊙ SiLU(Linear(LN x)))`.
//! SS2D flattens the map in four orders (row-major, column-major, both reversed), runs one S6
//! scan per order with its own parameters, maps each output back to row-major and sums them.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Distribution, Tensor};

use super::scan_op::ScanOpError;
use super::scan_op::silu::silu_op;
use super::scan_op::ss2d::{Ss2dTensors, ss2d_scan_op};

pub use super::scan_op::ss2d::DIRECTIONS;

/// Configuration of an [`Ss2d`] layer.
#[derive(Config, Debug)]
pub struct Ss2dConfig {
    /// Channels E of the scanned feature map.
    pub channels: usize,
    /// State size N of the S6 recurrence.
    #[config(default = 16)]
    pub d_state: usize,
    /// Rank R of the projection that Δ comes from; 0 picks `ceil(E / 16)` as Mamba does.
    #[config(default = 0)]
    pub dt_rank: usize,
    /// Smallest initial step size Δ.
    #[config(default = 0.001)]
    pub dt_min: f64,
    /// Largest initial step size Δ.
    #[config(default = 0.1)]
    pub dt_max: f64,
}

/// The 2-D selective scan over four directions.
#[derive(Module, Debug)]
pub struct Ss2d {
    /// Projection of u_t to (dt, B_t, C_t) per direction: shape [K, R + 2N, E].
    pub x_proj: Param<Tensor<3>>,
    /// Low-rank up-projection W_Δ of dt per direction: shape [K, E, R].
    pub dt_weight: Param<Tensor<3>>,
    /// Bias b_Δ per direction: shape [K, E].
    pub dt_bias: Param<Tensor<2>>,
    /// `A = −exp(A_log)` per direction and channel: shape [K·E, N].
    pub a_log: Param<Tensor<2>>,
    /// Skip D per direction and channel: shape [K·E].
    pub d: Param<Tensor<1>>,
    /// Channels E.
    pub channels: usize,
    /// State size N.
    pub d_state: usize,
    /// Rank R of the Δ projection.
    pub dt_rank: usize,
}

impl Ss2dConfig {
    /// The Δ rank this config resolves to.
    pub fn resolved_dt_rank(&self) -> usize {
        if self.dt_rank == 0 {
            self.channels.div_ceil(16)
        } else {
            self.dt_rank
        }
    }

    /// A new layer with Mamba's initialisation.
    ///
    /// # Panics
    /// If `channels` or `d_state` is 0, or the Δ range is not `0 < dt_min ≤ dt_max`.
    pub fn init(&self, device: &Device) -> Ss2d {
        assert!(
            self.channels > 0 && self.d_state > 0,
            "Ss2d needs channels and d_state > 0, got {} and {}",
            self.channels,
            self.d_state
        );
        assert!(
            0.0 < self.dt_min && self.dt_min <= self.dt_max,
            "Ss2d needs 0 < dt_min <= dt_max, got {} and {}",
            self.dt_min,
            self.dt_max
        );
        let (k, e, n, r) = (
            DIRECTIONS,
            self.channels,
            self.d_state,
            self.resolved_dt_rank(),
        );
        let bound = |fan_in: usize| 1.0 / (fan_in as f64).sqrt();
        let uniform = |b: f64| Distribution::Uniform(-b, b);
        let x_proj = Tensor::random([k, r + 2 * n, e], uniform(bound(e)), device);
        let dt_weight = Tensor::random([k, e, r], uniform(bound(r)), device);
        // Δ = softplus(b_Δ) starts log-uniform in [dt_min, dt_max]: b_Δ = softplus⁻¹(Δ₀)
        // = Δ₀ + ln(1 − exp(−Δ₀)).
        let (lo, hi) = (self.dt_min.ln(), self.dt_max.ln());
        let dt0 = Tensor::<2>::random([k, e], Distribution::Uniform(lo, hi), device).exp();
        let dt_bias = dt0.clone() + (-(dt0.neg().exp()) + 1.0).log();
        // S4D-real: A_n = −(n + 1) for every channel, so states decay at spread rates.
        let a = Tensor::<1, burn::tensor::Int>::arange(1..n as i64 + 1, device)
            .float()
            .unsqueeze_dim::<2>(0)
            .repeat_dim(0, k * e);
        Ss2d {
            x_proj: Param::from_tensor(x_proj),
            dt_weight: Param::from_tensor(dt_weight),
            dt_bias: Param::from_tensor(dt_bias),
            a_log: Param::from_tensor(a.log()),
            d: Param::from_tensor(Tensor::ones([k * e], device)),
            channels: e,
            d_state: n,
            dt_rank: r,
        }
    }
}

impl Ss2d {
    /// Scans the map in four directions and sums the outputs, channels last.
    ///
    /// - input `x`: [B, H, W, E]
    /// - output: [B, H, W, E]
    pub fn forward(&self, x: Tensor<4>) -> Result<Tensor<4>, ScanOpError> {
        let [bs, h, w, e] = x.dims();
        let (k, n, r) = (DIRECTIONS, self.d_state, self.dt_rank);
        // The projections are per position, so they commute with the scan orders, which the
        // op applies on its host buffers; channels last, each position's (dt, B, C) of all
        // four directions are contiguous, as the op reads them.
        let map = x.reshape([bs, h * w, e]);
        let weight = self.x_proj.val().reshape([k * (r + 2 * n), e]).transpose();
        let proj = map.clone().matmul(weight.unsqueeze_dim::<3>(0));
        let y = ss2d_scan_op(Ss2dTensors {
            u: map,
            proj,
            dt_weight: self.dt_weight.val(),
            dt_bias: self.dt_bias.val(),
            a: self.a_log.val().exp().neg(),
            d: self.d.val(),
            height: h,
            width: w,
        })?;
        Ok(y.reshape([bs, h, w, e]))
    }
}

/// Configuration of a [`VssBlock`].
#[derive(Config, Debug)]
pub struct VssBlockConfig {
    /// Channels C of the block's input and output.
    pub dim: usize,
    /// State size N of the scans.
    #[config(default = 16)]
    pub d_state: usize,
    /// Inner width E as a multiple of C.
    #[config(default = 2)]
    pub expand: usize,
    /// Kernel size of the depthwise convolution.
    #[config(default = 3)]
    pub d_conv: usize,
    /// Rank of the Δ projection; 0 picks `ceil(E / 16)`.
    #[config(default = 0)]
    pub dt_rank: usize,
}

/// The visual state-space block: gated SS2D with a residual connection.
#[derive(Module, Debug)]
pub struct VssBlock {
    /// LayerNorm over C of the input.
    pub norm: LayerNorm,
    /// C → E, the branch that is scanned.
    pub in_proj: Linear,
    /// C → E, the gate.
    pub gate_proj: Linear,
    /// Depthwise conv over E before the scan.
    pub conv: Conv2d,
    /// The four-direction scan.
    pub ss2d: Ss2d,
    /// LayerNorm over E of the scan output.
    pub out_norm: LayerNorm,
    /// E → C.
    pub out_proj: Linear,
}

impl VssBlockConfig {
    /// A new block.
    ///
    /// # Panics
    /// If `dim`, `expand` or `d_state` is 0, or `d_conv` is even (the map would shift).
    pub fn init(&self, device: &Device) -> VssBlock {
        assert!(
            self.dim > 0 && self.expand > 0,
            "VssBlock needs dim and expand > 0, got {} and {}",
            self.dim,
            self.expand
        );
        assert!(
            self.d_conv % 2 == 1,
            "VssBlock needs an odd d_conv, got {}",
            self.d_conv
        );
        let (c, e) = (self.dim, self.dim * self.expand);
        VssBlock {
            norm: LayerNormConfig::new(c).init(device),
            in_proj: LinearConfig::new(c, e).with_bias(false).init(device),
            gate_proj: LinearConfig::new(c, e).with_bias(false).init(device),
            conv: Conv2dConfig::new([e, e], [self.d_conv, self.d_conv])
                .with_groups(e)
                .with_padding(PaddingConfig2d::Same)
                .init(device),
            ss2d: Ss2dConfig::new(e)
                .with_d_state(self.d_state)
                .with_dt_rank(self.dt_rank)
                .init(device),
            out_norm: LayerNormConfig::new(e).init(device),
            out_proj: LinearConfig::new(e, c).with_bias(false).init(device),
        }
    }
}

impl VssBlock {
    /// One block, channels last.
    ///
    /// - input `x`: [B, H, W, C]
    /// - output: [B, H, W, C]
    pub fn forward(&self, x: Tensor<4>) -> Result<Tensor<4>, ScanOpError> {
        let xn = self.norm.forward(x.clone());
        let gate = silu_op(self.gate_proj.forward(xn.clone()))?; // [B, H, W, E]
        let inner = self.in_proj.forward(xn).permute([0, 3, 1, 2]); // [B, E, H, W]
        let inner = silu_op(self.conv.forward(inner))?.permute([0, 2, 3, 1]); // [B, H, W, E]
        let scanned = self.ss2d.forward(inner)?;
        let y = self.out_norm.forward(scanned) * gate;
        Ok(x + self.out_proj.forward(y))
    }
}

#[cfg(test)]
mod tests;
