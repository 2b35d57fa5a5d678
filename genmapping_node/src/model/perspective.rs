//! The dense perspective branch (paper §III-B2): ERFNet over every camera image with weights
//! shared across cameras, giving the deep features `F_pv` (encoder output, stride 8) and the
//! per-camera road map `M_pv` (decoder logits, full input resolution).
//!
//! ERFNet (Romera et al., 2017): downsampler blocks (a strided 3×3 conv concatenated with a
//! 2×2 max-pool), non-bottleneck-1D blocks (factorised 3×1 / 1×3 convs, the second pair
//! dilated, residual), and a decoder of transposed convs.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Dropout, DropoutConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use super::ModelError;
use super::conv::{
    Epilogue, HostConv, RowMaps, conv2d, conv2d_into, maps_tensor, max_pool2_into, read_batch_norm,
    read_maps,
};

/// Configuration of a [`NonBottleneck1d`] block.
#[derive(Config, Debug)]
pub struct NonBottleneck1dConfig {
    /// Channels in and out.
    pub channels: usize,
    /// Dilation of the second pair of factorised convs.
    #[config(default = 1)]
    pub dilation: usize,
    /// Dropout probability before the residual sum.
    #[config(default = 0.0)]
    pub dropout: f64,
}

/// ERFNet's residual block of factorised (3×1, 1×3) convolutions.
#[derive(Module, Debug)]
pub struct NonBottleneck1d {
    /// 3×1 conv.
    pub conv1_v: Conv2d,
    /// 1×3 conv.
    pub conv1_h: Conv2d,
    /// Norm after the first pair.
    pub bn1: BatchNorm,
    /// Dilated 3×1 conv.
    pub conv2_v: Conv2d,
    /// Dilated 1×3 conv.
    pub conv2_h: Conv2d,
    /// Norm after the second pair.
    pub bn2: BatchNorm,
    /// Dropout before the residual sum.
    pub dropout: Dropout,
}

/// A `k×1` (vertical) or `1×k` conv with the padding that keeps the map size.
fn factorised(c: usize, vertical: bool, dilation: usize, device: &Device) -> Conv2d {
    let (kernel, dil, pad) = if vertical {
        (
            [3, 1],
            [dilation, 1],
            PaddingConfig2d::Explicit(dilation, 0, dilation, 0),
        )
    } else {
        (
            [1, 3],
            [1, dilation],
            PaddingConfig2d::Explicit(0, dilation, 0, dilation),
        )
    };
    Conv2dConfig::new([c, c], kernel)
        .with_dilation(dil)
        .with_padding(pad)
        .init(device)
}

impl NonBottleneck1dConfig {
    /// A new block.
    pub fn init(&self, device: &Device) -> NonBottleneck1d {
        let c = self.channels;
        NonBottleneck1d {
            conv1_v: factorised(c, true, 1, device),
            conv1_h: factorised(c, false, 1, device),
            bn1: BatchNormConfig::new(c).init(device),
            conv2_v: factorised(c, true, self.dilation, device),
            conv2_h: factorised(c, false, self.dilation, device),
            bn2: BatchNormConfig::new(c).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

impl NonBottleneck1d {
    /// - input: [N, C, H, W]
    /// - output: [N, C, H, W]
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = relu(self.conv1_v.forward(x.clone()));
        let y = relu(self.bn1.forward(self.conv1_h.forward(y)));
        let y = relu(self.conv2_v.forward(y));
        let y = self.bn2.forward(self.conv2_h.forward(y));
        relu(self.dropout.forward(y) + x)
    }

    /// [`Self::forward`] at inference on host maps (dropout is the identity there).
    ///
    /// # Errors
    /// A failed read-back of the weights.
    pub fn forward_host(&self, x: &RowMaps) -> Result<RowMaps, ModelError> {
        let name = "ERFNet non-bottleneck-1D";
        let [c1v, c1h, c2v, c2h] = [&self.conv1_v, &self.conv1_h, &self.conv2_v, &self.conv2_h]
            .map(|c| HostConv::read(c, name));
        let (bn1, bn2) = (
            read_batch_norm(&self.bn1, name)?,
            read_batch_norm(&self.bn2, name)?,
        );
        let relu = Epilogue {
            relu: true,
            ..Epilogue::default()
        };
        let y = conv2d(x, &c1v?.weights(), &relu);
        let norm1 = Epilogue {
            affine: Some(&bn1),
            ..relu
        };
        let y = conv2d(&y, &c1h?.weights(), &norm1);
        let y = conv2d(&y, &c2v?.weights(), &relu);
        let last = Epilogue {
            affine: Some(&bn2),
            residual: Some(x),
            ..relu
        };
        Ok(conv2d(&y, &c2h?.weights(), &last))
    }
}

/// Configuration of a [`Downsampler`].
#[derive(Config, Debug)]
pub struct DownsamplerConfig {
    /// Channels in and out; out must exceed in (the pooled input is part of the output).
    pub channels: [usize; 2],
}

/// ERFNet's downsampler: `[conv3×3/2 (in → out − in), maxpool2×2(in)]`, BN, ReLU.
#[derive(Module, Debug)]
pub struct Downsampler {
    /// Strided conv giving the new channels.
    pub conv: Conv2d,
    /// Pool keeping the input channels.
    pub pool: MaxPool2d,
    /// Norm over the concatenation.
    pub bn: BatchNorm,
}

impl DownsamplerConfig {
    /// A new downsampler.
    ///
    /// # Panics
    /// If the output has no more channels than the input.
    pub fn init(&self, device: &Device) -> Downsampler {
        let [cin, cout] = self.channels;
        assert!(
            cout > cin,
            "Downsampler needs more output than input channels, got {cin} → {cout}"
        );
        Downsampler {
            conv: Conv2dConfig::new([cin, cout - cin], [3, 3])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(device),
            pool: MaxPool2dConfig::new([2, 2]).init(),
            bn: BatchNormConfig::new(cout).init(device),
        }
    }
}

impl Downsampler {
    /// - input: [N, C_in, H, W], H and W even
    /// - output: [N, C_out, H/2, W/2]
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = Tensor::cat(vec![self.conv.forward(x.clone()), self.pool.forward(x)], 1);
        relu(self.bn.forward(y))
    }

    /// [`Self::forward`] at inference on host maps: the conv and the pool write their
    /// channels of one output, each with its part of the norm and the ReLU.
    ///
    /// # Errors
    /// An odd-sized input or a failed read-back of the weights.
    pub fn forward_host(&self, x: &RowMaps) -> Result<RowMaps, ModelError> {
        if !x.h.is_multiple_of(2) || !x.w.is_multiple_of(2) {
            return Err(ModelError::Input(format!(
                "ERFNet downsampler needs an even-sized input, got {}×{}",
                x.h, x.w
            )));
        }
        let name = "ERFNet downsampler";
        let conv = HostConv::read(&self.conv, name)?;
        let bn = read_batch_norm(&self.bn, name)?;
        let (made, kept) = (conv.cout, x.c);
        let mut out = RowMaps::zeros(x.n, made + kept, x.h / 2, x.w / 2);
        let (bn_conv, bn_pool) = (bn.slice(0, made), bn.slice(made, kept));
        let epi = |affine| Epilogue {
            affine: Some(affine),
            relu: true,
            ..Epilogue::default()
        };
        conv2d_into(x, &conv.weights(), &epi(&bn_conv), &mut out, 0);
        max_pool2_into(x, &epi(&bn_pool), &mut out, made);
        Ok(out)
    }
}

/// Configuration of an [`Upsampler`].
#[derive(Config, Debug)]
pub struct UpsamplerConfig {
    /// Channels in and out.
    pub channels: [usize; 2],
}

/// ERFNet's upsampler: transposed conv 3×3/2 (output padding 1, so exactly ×2), BN, ReLU.
#[derive(Module, Debug)]
pub struct Upsampler {
    /// The transposed conv.
    pub conv: ConvTranspose2d,
    /// Its norm.
    pub bn: BatchNorm,
}

impl UpsamplerConfig {
    /// A new upsampler.
    pub fn init(&self, device: &Device) -> Upsampler {
        Upsampler {
            conv: ConvTranspose2dConfig::new(self.channels, [3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1])
                .with_padding_out([1, 1])
                .init(device),
            bn: BatchNormConfig::new(self.channels[1]).init(device),
        }
    }
}

impl Upsampler {
    /// - input: [N, C_in, H, W]
    /// - output: [N, C_out, 2H, 2W]
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        relu(self.bn.forward(self.conv.forward(x)))
    }
}

/// Configuration of the [`PerspectiveBranch`].
#[derive(Config, Debug)]
pub struct PerspectiveBranchConfig {
    /// Widths of the three encoder stages (ERFNet: 16, 64, 128).
    #[config(default = "[16, 64, 128]")]
    pub widths: [usize; 3],
    /// Non-bottleneck-1D blocks at stride 4 (ERFNet: 5).
    #[config(default = 5)]
    pub stage2_blocks: usize,
    /// Dilations of the stride-8 blocks; ERFNet runs this cycle twice.
    #[config(default = "vec![2, 4, 8, 16, 2, 4, 8, 16]")]
    pub stage3_dilations: Vec<usize>,
    /// Dropout of the stride-4 blocks.
    #[config(default = 0.03)]
    pub dropout2: f64,
    /// Dropout of the stride-8 blocks.
    #[config(default = 0.3)]
    pub dropout3: f64,
    /// Classes of `M_pv` (road marking vs background).
    #[config(default = 2)]
    pub classes: usize,
}

/// ERFNet encoder and decoder, shared by all cameras.
#[derive(Module, Debug)]
pub struct PerspectiveBranch {
    /// Encoder: downsamplers and non-bottleneck-1D blocks, stride 8 at the end.
    pub down: Vec<Downsampler>,
    /// Blocks at stride 4.
    pub stage2: Vec<NonBottleneck1d>,
    /// Dilated blocks at stride 8.
    pub stage3: Vec<NonBottleneck1d>,
    /// Decoder upsamplers, stride 8 → 4 → 2.
    pub up: Vec<Upsampler>,
    /// Two blocks after each upsampler.
    pub decoder_blocks: Vec<NonBottleneck1d>,
    /// Last transposed conv 2×2/2 to full resolution and the class logits.
    pub output: ConvTranspose2d,
}

/// What the perspective branch gives per camera.
#[derive(Debug, Clone)]
pub struct PerspectiveOutput {
    /// Deep features `F_pv`: [B, cams, widths[2], H/8, W/8].
    pub features: Tensor<5>,
    /// Road-map logits `M_pv`: [B, cams, classes, H, W].
    pub logits: Tensor<5>,
}

impl PerspectiveBranchConfig {
    /// A new branch.
    ///
    /// # Panics
    /// If the widths do not grow strictly from the 3 input channels.
    pub fn init(&self, device: &Device) -> PerspectiveBranch {
        let [w1, w2, w3] = self.widths;
        assert!(
            3 < w1 && w1 < w2 && w2 < w3,
            "PerspectiveBranch needs widths growing from 3, got {:?}",
            self.widths
        );
        let nb = |c: usize, d: usize, p: f64| {
            NonBottleneck1dConfig::new(c)
                .with_dilation(d)
                .with_dropout(p)
                .init(device)
        };
        PerspectiveBranch {
            down: [[3, w1], [w1, w2], [w2, w3]]
                .into_iter()
                .map(|c| DownsamplerConfig::new(c).init(device))
                .collect(),
            stage2: (0..self.stage2_blocks)
                .map(|_| nb(w2, 1, self.dropout2))
                .collect(),
            stage3: self
                .stage3_dilations
                .iter()
                .map(|&d| nb(w3, d, self.dropout3))
                .collect(),
            up: [[w3, w2], [w2, w1]]
                .into_iter()
                .map(|c| UpsamplerConfig::new(c).init(device))
                .collect(),
            decoder_blocks: [w2, w2, w1, w1]
                .into_iter()
                .map(|c| nb(c, 1, 0.0))
                .collect(),
            output: ConvTranspose2dConfig::new([w1, self.classes], [2, 2])
                .with_stride([2, 2])
                .init(device),
        }
    }
}

impl PerspectiveBranch {
    /// Runs every camera through the same network.
    ///
    /// - input `images`: [B, cams, 3, H, W], H and W multiples of 8, any number of cameras
    /// - output: features [B, cams, C₃, H/8, W/8] and logits [B, cams, classes, H, W]
    ///
    /// # Errors
    /// On a plain device, as [`Self::encode_host`].
    pub fn forward(&self, images: Tensor<5>) -> Result<PerspectiveOutput, ModelError> {
        let features = self.encode(images)?;
        let logits = self.decode(features.clone());
        Ok(PerspectiveOutput { features, logits })
    }

    /// The deep features `F_pv` alone, [B, cams, widths[2], H/8, W/8]: inference needs no
    /// `M_pv`, so the decoder is skipped. On a plain device the encoder runs on the host
    /// ([`Self::encode_host`]), under autodiff as Burn ops ([`Self::encode_ops`]).
    ///
    /// # Errors
    /// On a plain device, as [`Self::encode_host`].
    pub fn encode(&self, images: Tensor<5>) -> Result<Tensor<5>, ModelError> {
        if images.device().is_autodiff() {
            Ok(self.encode_ops(images))
        } else {
            self.encode_host(images)
        }
    }

    /// [`Self::encode`] as Burn ops.
    pub fn encode_ops(&self, images: Tensor<5>) -> Tensor<5> {
        let [b, cams, c, h, w] = images.dims();
        // Cameras become batch entries: one pass, the same weights for all.
        let x = self.encode_batch(images.reshape([b * cams, c, h, w]));
        let [_, cf, hf, wf] = x.dims();
        x.reshape([b, cams, cf, hf, wf])
    }

    /// The road-map logits `M_pv` [B, cams, classes, H, W] of the features `F_pv`.
    pub fn decode(&self, features: Tensor<5>) -> Tensor<5> {
        let [b, cams, cf, hf, wf] = features.dims();
        let mut x = features.reshape([b * cams, cf, hf, wf]);
        for (i, up) in self.up.iter().enumerate() {
            x = up.forward(x);
            for blk in &self.decoder_blocks[2 * i..2 * i + 2] {
                x = blk.forward(x);
            }
        }
        let logits = self.output.forward(x);
        let [_, cl, hl, wl] = logits.dims();
        logits.reshape([b, cams, cl, hl, wl])
    }

    /// [`Self::encode`] at inference on host buffers: the same values without Burn's
    /// convolutions (see [`super::conv`]).
    ///
    /// # Errors
    /// Image sizes that are not multiples of 8, or a failed read-back.
    pub fn encode_host(&self, images: Tensor<5>) -> Result<Tensor<5>, ModelError> {
        let [b, cams, c, h, w] = images.dims();
        let device = images.device();
        let mut x = read_maps(images.reshape([b * cams, c, h, w]), "camera images")?;
        let [d0, d1, d2] = [0, 1, 2].map(|i| self.down.get(i));
        let (Some(d0), Some(d1), Some(d2)) = (d0, d1, d2) else {
            return Err(ModelError::Input("ERFNet needs three downsamplers".into()));
        };
        x = d1.forward_host(&d0.forward_host(&x)?)?;
        for blk in &self.stage2 {
            x = blk.forward_host(&x)?;
        }
        x = d2.forward_host(&x)?;
        for blk in &self.stage3 {
            x = blk.forward_host(&x)?;
        }
        let (cf, hf, wf) = (x.c, x.h, x.w);
        Ok(maps_tensor(&x, &device).reshape([b, cams, cf, hf, wf]))
    }

    /// The encoder over [B·cams, 3, H, W].
    fn encode_batch(&self, mut x: Tensor<4>) -> Tensor<4> {
        x = self.down[0].forward(x);
        x = self.down[1].forward(x);
        for blk in &self.stage2 {
            x = blk.forward(x);
        }
        x = self.down[2].forward(x);
        for blk in &self.stage3 {
            x = blk.forward(x);
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn small() -> PerspectiveBranchConfig {
        PerspectiveBranchConfig::new()
            .with_widths([4, 8, 16])
            .with_stage2_blocks(1)
            .with_stage3_dilations(vec![2, 4])
    }

    #[test]
    fn shapes_for_six_and_seven_cameras() {
        let device = Device::default();
        let branch = small().init(&device);
        for cams in [6, 7] {
            let x = Tensor::<5>::random([1, cams, 3, 16, 40], Distribution::Default, &device);
            let out = branch.forward(x).unwrap();
            assert_eq!(out.features.dims(), [1, cams, 16, 2, 5]);
            assert_eq!(out.logits.dims(), [1, cams, 2, 16, 40]);
        }
    }

    #[test]
    fn cameras_are_independent_and_share_weights() {
        // The same image in two camera slots gives the same output in both, and what one camera
        // sees does not leak into another's output (BatchNorm runs on inference statistics).
        let device = Device::default();
        let branch = small().init(&device);
        let img = Tensor::<5>::random([1, 1, 3, 16, 16], Distribution::Default, &device);
        let other = Tensor::<5>::random([1, 1, 3, 16, 16], Distribution::Default, &device);
        let out = branch
            .forward(Tensor::cat(vec![img.clone(), other, img], 1))
            .unwrap();
        let diff = (out.logits.clone().narrow(1, 0, 1) - out.logits.narrow(1, 2, 1))
            .abs()
            .max()
            .into_scalar::<f32>();
        assert!(diff == 0.0, "camera 0 and 2 differ by {diff}");
    }

    #[test]
    fn host_encoder_is_the_burn_encoder() {
        let device = Device::default();
        let mut branch = PerspectiveBranchConfig::new()
            .with_widths([5, 9, 14])
            .with_stage2_blocks(2)
            .with_stage3_dilations(vec![2, 4])
            .init(&device);
        // Norms away from their initial statistics, as in trained weights.
        let mut norms: Vec<&mut BatchNorm> = branch.down.iter_mut().map(|d| &mut d.bn).collect();
        for blk in branch.stage2.iter_mut().chain(branch.stage3.iter_mut()) {
            norms.push(&mut blk.bn1);
            norms.push(&mut blk.bn2);
        }
        for bn in norms {
            crate::model::conv::tests::trained_like(bn);
        }
        let x = Tensor::<5>::random([2, 3, 3, 16, 40], Distribution::Default, &device);
        let want = branch.encode_ops(x.clone());
        let got = branch.encode(x).unwrap();
        assert_eq!(got.dims(), [2, 3, 14, 2, 5]);
        let diff = (got - want).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-4, "host and Burn encoder differ by {diff}");
        let odd = Tensor::<5>::random([1, 1, 3, 12, 20], Distribution::Default, &device);
        assert!(branch.encode(odd).is_err());
    }

    #[test]
    fn the_default_config_is_erfnet() {
        let branch = PerspectiveBranchConfig::new().init(&Device::default());
        assert_eq!(branch.stage2.len(), 5);
        assert_eq!(branch.stage3.len(), 8);
        assert_eq!(branch.decoder_blocks.len(), 4);
    }
}
