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

use super::ModelError;
use super::conv::{Epilogue, HostConv, conv2d, maps_tensor, read_batch_norm, read_maps};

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

    /// [`Self::forward`] on host buffers, for inference: `osm` [B, C_osm, h, w] unpadded,
    /// `padded` the rows and columns `Pad` would give it (zeros below and to the right, which
    /// the first convolution's padding supplies).
    ///
    /// # Errors
    /// A raster larger than `padded`, or a failed read-back.
    pub fn forward_host(
        &self,
        osm: Tensor<4>,
        padded: [usize; 2],
    ) -> Result<Tensor<4>, ModelError> {
        let device = osm.device();
        let [_, _, h, w] = osm.dims();
        let mut x = read_maps(osm, "OSM raster")?;
        let norm8 = read_batch_norm(&self.d8_norm, "prior L_d8 norm")?;
        let norm4 = read_batch_norm(&self.d4_norm, "prior L_d4 norm")?;
        let last8 = self.d8_convs.len().saturating_sub(1);
        let last4 = self.d8_convs.len() + self.d4_convs.len().saturating_sub(1);
        for (i, conv) in self.d8_convs.iter().chain(&self.d4_convs).enumerate() {
            let mut hc = HostConv::read(conv, "prior conv")?;
            if i == 0 {
                hc.pad_input_to([h, w], padded, "OSM raster")?;
            }
            // Each unit's BatchNorm follows its last conv's ReLU.
            let affine = if i == last8 {
                Some(&norm8)
            } else if i == last4 {
                Some(&norm4)
            } else {
                None
            };
            let epi = Epilogue {
                relu_first: affine.is_some(),
                affine,
                residual: None,
                relu: affine.is_none(),
            };
            x = conv2d(&x, &hc.weights(), &epi);
        }
        Ok(maps_tensor(&x, &device))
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

    #[test]
    fn host_forward_is_the_burn_forward_of_the_padded_raster() {
        let device = Device::default();
        let mut branch = PriorBranchConfig::new()
            .with_d8([3, 6, 8])
            .with_d4([9, 12, 10])
            .init(&device);
        // Norms away from their initial statistics, as in trained weights.
        for bn in [&mut branch.d8_norm, &mut branch.d4_norm] {
            crate::model::conv::tests::trained_like(bn);
        }
        let osm = Tensor::<4>::random([2, 1, 50, 90], Distribution::Bernoulli(0.2), &device);
        let padded = osm
            .clone()
            .pad((0, 6, 0, 14), burn::tensor::ops::PadMode::Constant(0.0));
        let want = branch.forward(padded);
        let got = branch.forward_host(osm.clone(), [64, 96]).unwrap();
        assert_eq!(got.dims(), [2, 10, 2, 3]);
        let diff = (got - want).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-4, "host and Burn prior differ by {diff}");
        assert!(branch.forward_host(osm, [48, 96]).is_err());
    }
}
