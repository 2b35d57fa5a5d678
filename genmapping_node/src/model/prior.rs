//! The sparse prior branch (paper §III-B3, Eq. 5–7): the padded OSM raster through two
//! downsampling units, `F_o = L_d4(L_d8(M_o'))`.
//!
//! `L_d8 = (3 × (C_421, ReLU), BN)` and `L_d4 = (2 × (C_421, ReLU), C_311, ReLU, BN)`, where
//! `C_kps` is a conv of kernel k, stride s, padding p; so the branch has stride 8 · 4 = 32.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Configuration of the [`PriorBranch`].
#[derive(Config, Debug)]
pub struct PriorBranchConfig {
    /// Channels of the OSM raster.
    #[config(default = 1)]
    pub in_channels: usize,
    /// Output channels of the three stride-2 convs of `L_d8`.
    #[config(default = "[16, 32, 64]")]
    pub d8: [usize; 3],
    /// Output channels of the two stride-2 convs and the 3×3 conv of `L_d4`; the last is the
    /// channel count of `F_o`, which must match the encoder features it is added to.
    #[config(default = "[128, 256, 256]")]
    pub d4: [usize; 3],
}

/// `L_d8` followed by `L_d4`.
#[derive(Module, Debug)]
pub struct PriorBranch {
    /// The three 4/2/1 convs of `L_d8`.
    pub d8_convs: Vec<Conv2d>,
    /// BN closing `L_d8`.
    pub d8_norm: BatchNorm,
    /// The two 4/2/1 convs and the 3/1/1 conv of `L_d4`.
    pub d4_convs: Vec<Conv2d>,
    /// BN closing `L_d4`.
    pub d4_norm: BatchNorm,
}

fn conv(cin: usize, cout: usize, k: usize, s: usize, p: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([cin, cout], [k, k])
        .with_stride([s, s])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .init(device)
}

impl PriorBranchConfig {
    /// A new branch.
    pub fn init(&self, device: &Device) -> PriorBranch {
        let [a, b, c] = self.d8;
        let [d, e, f] = self.d4;
        PriorBranch {
            d8_convs: vec![
                conv(self.in_channels, a, 4, 2, 1, device),
                conv(a, b, 4, 2, 1, device),
                conv(b, c, 4, 2, 1, device),
            ],
            d8_norm: BatchNormConfig::new(c).init(device),
            d4_convs: vec![
                conv(c, d, 4, 2, 1, device),
                conv(d, e, 4, 2, 1, device),
                conv(e, f, 3, 1, 1, device),
            ],
            d4_norm: BatchNormConfig::new(f).init(device),
        }
    }
}

impl PriorBranch {
    /// - input `osm`: [B, C_osm, H, W], H and W multiples of 32 (the raster padded by `Pad`)
    /// - output `F_o`: [B, d4[2], H/32, W/32]
    pub fn forward(&self, osm: Tensor<4>) -> Tensor<4> {
        let mut x = osm;
        for c in &self.d8_convs {
            x = relu(c.forward(x));
        }
        x = self.d8_norm.forward(x);
        // Every conv of L_d4 is followed by ReLU too: `Repeat_2(C_421, ReLU), C_311, ReLU`.
        for c in &self.d4_convs {
            x = relu(c.forward(x));
        }
        self.d4_norm.forward(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn stride_is_32() {
        let device = Device::default();
        let branch = PriorBranchConfig::new()
            .with_d8([2, 4, 8])
            .with_d4([8, 16, 12])
            .init(&device);
        let osm = Tensor::<4>::random([2, 1, 224, 416], Distribution::Default, &device);
        assert_eq!(branch.forward(osm).dims(), [2, 12, 7, 13]);
    }
}
