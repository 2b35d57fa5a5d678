//! The whole GenMapping network (paper §III-B, docs/DESIGN.md, Network): a VM-UNet over the IPM
//! image, the ERFNet perspective branch and the OSM prior branch, joined by Triple-Enhanced
//! Merging between the encoder and the decoder.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::{AvgPoolOptions, PadMode};
use burn::tensor::{Device, Tensor, TensorData};

use super::ModelError;
use super::config::{DEEPEST_STRIDE, FEATURE_STRIDE, NetworkConfig};
use super::conv::{Epilogue, HostConv, conv2d, read_maps, read_vec};
use super::gather::BevGather;
use super::head::{HeadWeights, head_forward};
use super::perspective::{PerspectiveBranch, PerspectiveBranchConfig};
use super::prior::{PriorBranch, PriorBranchConfig};
use super::view::MlpView;
use super::vss::{VssBlock, VssBlockConfig};
use crate::classes::NUM_CLASSES;

/// ε of the final expansion's LayerNorm (Burn's default, named because the fused inference
/// head needs it and Burn keeps it private).
const LAYER_NORM_EPSILON: f64 = 1e-5;

/// Classes of the perspective road map `M_pv`: background, marking.
pub const PV_CLASSES: usize = 2;

/// `CB`: a 1×1 convolution, ReLU and BatchNorm (paper Eq. 8–10).
#[derive(Module, Debug)]
pub struct ConvBlock {
    /// The 1×1 convolution.
    pub conv: Conv2d,
    /// Normalization after the activation.
    pub norm: BatchNorm,
}

/// The shape of a [`ConvBlock`].
#[derive(Config, Debug)]
pub struct ConvBlockConfig {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
}

impl ConvBlockConfig {
    /// A block with fresh weights.
    pub fn init(&self, device: &Device) -> ConvBlock {
        ConvBlock {
            conv: Conv2dConfig::new([self.cin, self.cout], [1, 1]).init(device),
            norm: BatchNormConfig::new(self.cout).init(device),
        }
    }
}

impl ConvBlock {
    /// [B, cin, H, W] → [B, cout, H, W].
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.norm.forward(relu(self.conv.forward(x)))
    }
}

/// 2×2 patch merging: [B, H, W, C] → [B, H/2, W/2, 2C].
#[derive(Module, Debug)]
pub struct PatchMerging {
    /// LayerNorm over the 4C concatenated channels.
    pub norm: LayerNorm,
    /// 4C → 2C.
    pub reduce: Linear,
}

/// The shape of a [`PatchMerging`].
#[derive(Config, Debug)]
pub struct PatchMergingConfig {
    /// Input channels C (the output has 2C).
    pub channels: usize,
}

impl PatchMergingConfig {
    /// A merging with fresh weights.
    pub fn init(&self, device: &Device) -> PatchMerging {
        let c = self.channels;
        PatchMerging {
            norm: LayerNormConfig::new(4 * c).init(device),
            reduce: LinearConfig::new(4 * c, 2 * c)
                .with_bias(false)
                .init(device),
        }
    }
}

impl PatchMerging {
    /// Halves the resolution, doubles the channels.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, h, w, c] = x.dims();
        let x = x
            .reshape([b, h / 2, 2, w / 2, 2, c])
            .permute([0, 1, 3, 2, 4, 5])
            .reshape([b, h / 2, w / 2, 4 * c]);
        self.reduce.forward(self.norm.forward(x))
    }
}

/// Patch expanding by `p`: [B, H, W, C] → [B, pH, pW, C·2/p²·…] (see `out`).
#[derive(Module, Debug)]
pub struct PatchExpand {
    /// C → p²·out.
    pub expand: Linear,
    /// LayerNorm over the output channels.
    pub norm: LayerNorm,
    /// Upsampling factor p.
    pub factor: usize,
    /// Output channels.
    pub out: usize,
}

/// The shape of a [`PatchExpand`].
#[derive(Config, Debug)]
pub struct PatchExpandConfig {
    /// Input channels.
    pub channels: usize,
    /// Upsampling factor p.
    pub factor: usize,
    /// Output channels.
    pub out: usize,
}

impl PatchExpandConfig {
    /// An expanding with fresh weights.
    pub fn init(&self, device: &Device) -> PatchExpand {
        let (p, out) = (self.factor, self.out);
        PatchExpand {
            expand: LinearConfig::new(self.channels, p * p * out)
                .with_bias(false)
                .init(device),
            norm: LayerNormConfig::new(out)
                .with_epsilon(LAYER_NORM_EPSILON)
                .init(device),
            factor: p,
            out,
        }
    }
}

impl PatchExpand {
    /// Multiplies the resolution by the factor.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, h, w, _] = x.dims();
        let p = self.factor;
        let x = self
            .expand
            .forward(x)
            .reshape([b, h, w, p, p, self.out])
            .permute([0, 1, 3, 2, 4, 5])
            .reshape([b, h * p, w * p, self.out]);
        self.norm.forward(x)
    }
}

/// One stage of VSS blocks (channels last).
#[derive(Module, Debug)]
pub struct VssStage {
    /// The blocks, in order.
    pub blocks: Vec<VssBlock>,
}

/// The shape of a [`VssStage`].
#[derive(Config, Debug)]
pub struct VssStageConfig {
    /// Channels.
    pub dim: usize,
    /// Blocks in the stage.
    pub depth: usize,
    /// SSM state size N of each block.
    pub d_state: usize,
    /// Expansion of each block's inner width.
    pub expand: usize,
}

impl VssStageConfig {
    /// A stage with fresh weights.
    pub fn init(&self, device: &Device) -> VssStage {
        VssStage {
            blocks: (0..self.depth)
                .map(|_| {
                    VssBlockConfig::new(self.dim)
                        .with_d_state(self.d_state)
                        .with_expand(self.expand)
                        .init(device)
                })
                .collect(),
        }
    }
}

impl VssStage {
    fn forward(&self, mut x: Tensor<4>) -> Result<Tensor<4>, ModelError> {
        for b in &self.blocks {
            x = b.forward(x)?;
        }
        Ok(x)
    }
}

/// The perspective branch with the `L_d` that brings its IPM'd features to the deepest scale.
#[derive(Module, Debug)]
pub struct PerspectiveFusion {
    /// ERFNet over every camera.
    pub branch: PerspectiveBranch,
    /// The convolution of `L_d` (after 4×4 average pooling): C_pv → 8·dim.
    pub reduce: Conv2d,
    /// `CB([F_ms, Pad(L_d(IPM(F_pv)))])`.
    pub merge: ConvBlock,
}

/// The GenMapping network (or, with an MLP view transform, the camera-baked baseline).
#[derive(Module, Debug)]
pub struct GenMapping {
    /// Patch embedding of the IPM image: 4×4 conv, stride 4, 3 → dim (absent in the baseline).
    pub patch_embed: Option<Conv2d>,
    /// The baseline's view transform, which replaces the IPM image as the principal input.
    pub view: Option<MlpView>,
    /// LayerNorm after the embedding.
    pub embed_norm: LayerNorm,
    /// Encoder stages at strides 4, 8, 16, 32.
    pub encoder: Vec<VssStage>,
    /// Merging between encoder stages.
    pub merges: Vec<PatchMerging>,
    /// Sparse prior branch and `CB(F_en + F_o)`.
    pub prior: Option<PriorBranch>,
    /// `CB` of the shallow merge.
    pub prior_merge: Option<ConvBlock>,
    /// Dense perspective branch and its merge.
    pub perspective: Option<PerspectiveFusion>,
    /// Decoder stages at strides 32, 16, 8, 4.
    pub decoder: Vec<VssStage>,
    /// Expanding between decoder stages.
    pub expands: Vec<PatchExpand>,
    /// ×4 expanding back to the IPM resolution.
    pub final_expand: PatchExpand,
    /// Class logits.
    pub head: Linear,
    /// Drivable-area logit, beside the class logits (with `drivable_head`).
    pub drivable: Option<Linear>,
}

/// The network's inputs for a batch.
#[derive(Debug, Clone)]
pub struct NetworkInput {
    /// IPM image [B, 3, rows, cols], normalized.
    pub ipm: Tensor<4>,
    /// OSM raster [B, 1, rows, cols], 0 or 1.
    pub osm: Tensor<4>,
    /// Camera images [B, cams, 3, h, w] at the config's size, normalized.
    pub images: Tensor<5>,
    /// Feature IPM onto the grid at 1/8 of the IPM resolution (the baseline: the placement
    /// of its camera-frame patches at 1/4).
    pub feature_ipm: BevGather,
}

/// The network's outputs.
#[derive(Debug, Clone)]
pub struct NetworkOutput {
    /// BEV class logits `M_bev` [B, 4, rows, cols].
    pub logits: Tensor<4>,
    /// Perspective road-map logits `M_pv` [B, cams, 2, h, w], when the branch is on.
    pub pv_logits: Option<Tensor<5>>,
    /// Drivable-area logits [B, 1, rows, cols], when the network has the head.
    pub drivable_logits: Option<Tensor<4>>,
}

impl NetworkConfig {
    /// A network of this shape with fresh weights.
    pub fn init(&self, device: &Device) -> GenMapping {
        let cfg = self;
        let c = cfg.dim;
        let widths = [c, 2 * c, 4 * c, 8 * c];
        let deep = cfg.deep_channels();
        let prior = cfg.use_prior.then(|| {
            let [a, b, cc] = cfg.prior_d8;
            let [d, e] = cfg.prior_d4;
            PriorBranchConfig::new()
                .with_d8([a, b, cc])
                .with_d4([d, e, deep])
                .init(device)
        });
        let cpv = cfg.perspective_widths[2];
        let erfnet = || {
            PerspectiveBranchConfig::new()
                .with_widths(cfg.perspective_widths)
                .with_stage2_blocks(cfg.perspective_stage2_blocks)
                .with_stage3_dilations(cfg.perspective_stage3_dilations.clone())
                .with_dropout2(cfg.perspective_dropout[0])
                .with_dropout3(cfg.perspective_dropout[1])
                .with_classes(PV_CLASSES)
                .init(device)
        };
        let perspective = cfg.use_perspective.then(|| PerspectiveFusion {
            branch: erfnet(),
            reduce: Conv2dConfig::new([cpv, deep], [1, 1]).init(device),
            merge: ConvBlockConfig::new(2 * deep, deep).init(device),
        });
        let view = cfg.mlp_view.as_ref().map(|m| {
            let feature_len =
                (cfg.camera_width / FEATURE_STRIDE) * (cfg.camera_height / FEATURE_STRIDE);
            m.init(erfnet(), feature_len, cpv, c, device)
        });
        let stage =
            |dim, depth| VssStageConfig::new(dim, depth, cfg.d_state, cfg.expand).init(device);
        GenMapping {
            patch_embed: view.is_none().then(|| {
                Conv2dConfig::new([3, c], [4, 4])
                    .with_stride([4, 4])
                    .init(device)
            }),
            view,
            embed_norm: LayerNormConfig::new(c).init(device),
            encoder: (0..4)
                .map(|i| stage(widths[i], cfg.encoder_depths[i]))
                .collect(),
            merges: (0..3)
                .map(|i| PatchMergingConfig::new(widths[i]).init(device))
                .collect(),
            prior_merge: prior
                .is_some()
                .then(|| ConvBlockConfig::new(deep, deep).init(device)),
            prior,
            perspective,
            decoder: (0..4)
                .map(|i| stage(widths[3 - i], cfg.decoder_depths[i]))
                .collect(),
            expands: (0..3)
                .map(|i| PatchExpandConfig::new(widths[3 - i], 2, widths[2 - i]).init(device))
                .collect(),
            final_expand: PatchExpandConfig::new(c, 4, c).init(device),
            head: LinearConfig::new(c, NUM_CLASSES).init(device),
            drivable: cfg
                .drivable_head
                .then(|| LinearConfig::new(c, 1).init(device)),
        }
    }
}

impl GenMapping {
    /// One forward pass, with the perspective road-map logits `M_pv` that training needs.
    pub fn forward(&self, input: NetworkInput) -> Result<NetworkOutput, ModelError> {
        self.run(input, true)
    }

    /// The BEV class logits alone, [B, 4, rows, cols]: the same values as
    /// [`Self::forward`]'s, without decoding `M_pv` (inference).
    pub fn forward_bev(&self, input: NetworkInput) -> Result<Tensor<4>, ModelError> {
        Ok(self.run(input, false)?.logits)
    }

    /// The BEV class logits and, with the head, the drivable-area logits, without decoding
    /// `M_pv` (inference).
    pub fn forward_bev_drivable(
        &self,
        input: NetworkInput,
    ) -> Result<(Tensor<4>, Option<Tensor<4>>), ModelError> {
        let out = self.run(input, false)?;
        Ok((out.logits, out.drivable_logits))
    }

    fn run(&self, input: NetworkInput, with_pv: bool) -> Result<NetworkOutput, ModelError> {
        let [b, _, rows, cols] = input.ipm.dims();
        let pad_to = |v: usize| v.div_ceil(DEEPEST_STRIDE) * DEEPEST_STRIDE;
        let (pr, pc) = (pad_to(rows), pad_to(cols));
        let pad = |t: Tensor<4>| t.pad((0, pc - cols, 0, pr - rows), PadMode::Constant(0.0));

        // Principal encoder, channels last, over the IPM image or the baseline's placed patches.
        let mut pv_logits = None;
        // On a plain device the convolutions of the embedding and the two auxiliary branches
        // run on the host (`super::conv`); under autodiff, as Burn ops.
        let host = !input.ipm.device().is_autodiff();
        let x = match (&self.patch_embed, &self.view) {
            (Some(embed), _) if host => embed_host(embed, input.ipm, [pr, pc])?,
            (Some(embed), _) => embed.forward(pad(input.ipm)).permute([0, 2, 3, 1]),
            (None, Some(view)) => {
                let (bev, logits) =
                    view.forward(input.images.clone(), &input.feature_ipm, with_pv)?;
                pv_logits = logits;
                // The placement grid is at stride 4 like the embedding; pad it likewise.
                let [_, _, r, c] = bev.dims();
                let bev = bev.pad(
                    (0, (pc / 4).saturating_sub(c), 0, (pr / 4).saturating_sub(r)),
                    PadMode::Constant(0.0),
                );
                view.embed.forward(bev.permute([0, 2, 3, 1]))
            }
            (None, None) => {
                return Err(ModelError::Input(
                    "the network has neither an IPM embedding nor a view transform".into(),
                ));
            }
        };
        let mut x = self.embed_norm.forward(x);
        let mut skips = Vec::with_capacity(3);
        for (i, stage) in self.encoder.iter().enumerate() {
            x = stage.forward(x)?;
            if i < 3 {
                skips.push(x.clone());
                x = self.merges[i].forward(x);
            }
        }
        // Triple-Enhanced Merging at the deepest scale, channels first.
        let mut deep = x.permute([0, 3, 1, 2]);
        let [_, _, dh, dw] = deep.dims();
        if let (Some(prior), Some(cb)) = (&self.prior, &self.prior_merge) {
            let f_o = if host {
                prior.forward_host(input.osm, [pr, pc])?
            } else {
                prior.forward(pad(input.osm))
            };
            deep = cb.forward(deep + f_o);
        }
        if let Some(pv) = &self.perspective {
            let features = pv.branch.encode(input.images)?;
            if with_pv {
                pv_logits = Some(pv.branch.decode(features.clone()));
            }
            let f_pv = input.feature_ipm.apply(features); // [B, C_pv, rows/8, cols/8]
            let pool = DEEPEST_STRIDE / FEATURE_STRIDE;
            let pooled = avg_pool2d(f_pv, AvgPoolOptions::new([pool, pool]));
            let reduced = pv.reduce.forward(pooled);
            let [_, _, rh, rw] = reduced.dims();
            let padded = reduced.pad(
                (0, dw.saturating_sub(rw), 0, dh.saturating_sub(rh)),
                PadMode::Constant(0.0),
            );
            let padded = padded.narrow(2, 0, dh).narrow(3, 0, dw);
            deep = pv.merge.forward(Tensor::cat(vec![deep, padded], 1));
        }
        // Decoder with skips.
        let mut x = deep.permute([0, 2, 3, 1]);
        for (i, stage) in self.decoder.iter().enumerate() {
            x = stage.forward(x)?;
            if i < 3 {
                x = self.expands[i].forward(x) + skips[2 - i].clone();
            }
        }
        let all = self.head_logits(x)?.narrow(2, 0, rows).narrow(3, 0, cols);
        debug_assert_eq!(all.dims()[0], b);
        let (logits, drivable_logits) = match self.drivable {
            Some(_) => (
                all.clone().narrow(1, 0, NUM_CLASSES),
                Some(all.narrow(1, NUM_CLASSES, 1)),
            ),
            None => (all, None),
        };
        Ok(NetworkOutput {
            logits,
            pv_logits,
            drivable_logits,
        })
    }
}

impl GenMapping {
    /// The ×4 expansion, its LayerNorm and the class head: [B, H, W, C] → [B, K, 4H, 4W], K
    /// the 4 classes and, with the head, the drivable logit last. On a plain device one fused
    /// host pass ([`super::head`]); under autodiff Burn ops, whose values are the same.
    fn head_logits(&self, x: Tensor<4>) -> Result<Tensor<4>, ModelError> {
        if x.device().is_autodiff() {
            return Ok(self.head_logits_ops(x));
        }
        self.head_logits_host(x)
    }

    /// [`Self::head_logits`] as Burn ops. All three act per output pixel, so they run before
    /// the pixel shuffle, which then moves 4 channels instead of C (the same values as
    /// `head(final_expand(x))`).
    fn head_logits_ops(&self, x: Tensor<4>) -> Tensor<4> {
        let fe = &self.final_expand;
        let [b, h, w, _] = x.dims();
        let p = fe.factor;
        let y = fe.expand.forward(x).reshape([b, h, w, p * p, fe.out]);
        let y = fe.norm.forward(y);
        let (y, k) = match &self.drivable {
            // [B, H, W, p², classes + 1]
            Some(d) => (
                Tensor::cat(vec![self.head.forward(y.clone()), d.forward(y)], 4),
                NUM_CLASSES + 1,
            ),
            None => (self.head.forward(y), NUM_CLASSES), // [B, H, W, p², classes]
        };
        y.reshape([b, h, w, p, p, k])
            .permute([0, 5, 1, 3, 2, 4])
            .reshape([b, k, h * p, w * p])
    }

    /// [`Self::head_logits`] in one host pass.
    fn head_logits_host(&self, x: Tensor<4>) -> Result<Tensor<4>, ModelError> {
        let fe = &self.final_expand;
        let [b, h, w, c] = x.dims();
        let device = x.device();
        let flat = |t: Tensor<2>| t.flatten::<1>(0, 1);
        let expand = read_vec(flat(fe.expand.weight.val()), "final expand")?;
        let gamma = read_vec(fe.norm.gamma.val(), "final norm scale")?;
        let beta = match &fe.norm.beta {
            Some(p) => read_vec(p.val(), "final norm shift")?,
            None => vec![0.0; fe.out],
        };
        let read_head = |l: &Linear, k: usize, what: &str| -> Result<_, ModelError> {
            let w = read_vec(flat(l.weight.val()), what)?;
            let b = match &l.bias {
                Some(p) => read_vec(p.val(), what)?,
                None => vec![0.0; k],
            };
            Ok((w, b))
        };
        let (mut head, mut bias) = read_head(&self.head, NUM_CLASSES, "head")?;
        let mut k = NUM_CLASSES;
        if let Some(d) = &self.drivable {
            // The drivable logit as a fifth column of the `[C, classes]` head.
            let (dw, db) = read_head(d, 1, "drivable head")?;
            head = head
                .chunks_exact(NUM_CLASSES)
                .zip(&dw)
                .flat_map(|(row, &extra)| row.iter().copied().chain(std::iter::once(extra)))
                .collect();
            bias.extend(db);
            k += 1;
        }
        let xs = read_vec(x, "head input")?;
        let weights = HeadWeights {
            channels: c,
            factor: fe.factor,
            classes: k,
            expand: &expand,
            gamma: &gamma,
            beta: &beta,
            epsilon: LAYER_NORM_EPSILON as f32,
            head: &head,
            bias: &bias,
        };
        let logits = head_forward(&xs, b, h, w, &weights);
        let p = fe.factor;
        Ok(Tensor::from_data(
            TensorData::new(logits, [b, k, h * p, w * p]),
            &device,
        ))
    }
}

/// The patch embedding of the IPM image on the host, channels last [B, H/4, W/4, dim]: the
/// padding to `padded` rows and columns (zeros below and to the right) is the convolution's.
fn embed_host(embed: &Conv2d, ipm: Tensor<4>, padded: [usize; 2]) -> Result<Tensor<4>, ModelError> {
    let device = ipm.device();
    let [_, _, h, w] = ipm.dims();
    let mut hc = HostConv::read(embed, "patch embedding")?;
    hc.pad_input_to([h, w], padded, "IPM image")?;
    let x = read_maps(ipm, "IPM image")?;
    if hc.shape.output(x.h, x.w).is_none() {
        return Err(ModelError::Input(format!(
            "IPM image {h}×{w} is smaller than a patch"
        )));
    }
    let y = conv2d(&x, &hc.weights(), &Epilogue::default());
    Ok(Tensor::from_data(
        TensorData::new(y.to_nhwc(), [y.n, y.h, y.w, y.c]),
        &device,
    ))
}

/// Parameter counts of the network and of each branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamCounts {
    /// Principal branch (embedding, encoder, decoder, head).
    pub principal: usize,
    /// Dense perspective branch including its `L_d` and merge (the baseline: ERFNet and the
    /// view MLP).
    pub perspective: usize,
    /// Sparse prior branch including its merge.
    pub prior: usize,
}

impl ParamCounts {
    /// Sum over branches.
    pub fn total(&self) -> usize {
        self.principal + self.perspective + self.prior
    }
}

impl GenMapping {
    /// Parameters per branch.
    pub fn param_counts(&self) -> ParamCounts {
        let total = self.num_params();
        let perspective = self.perspective.as_ref().map_or(0, |p| p.num_params())
            + self.view.as_ref().map_or(0, |v| v.num_params());
        let prior = self.prior.as_ref().map_or(0, |p| p.num_params())
            + self.prior_merge.as_ref().map_or(0, |p| p.num_params());
        ParamCounts {
            principal: total - perspective - prior,
            perspective,
            prior,
        }
    }
}

#[cfg(test)]
mod tests;
