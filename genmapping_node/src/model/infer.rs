//! [`MapModel`]: the network behind a plain-data face. The pipeline hands it a rig, the camera
//! images and the OSM raster, and gets class probabilities back; no Burn type crosses it.

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use rayon::prelude::*;

use super::ModelError;
use super::config::NetworkConfig;
use super::conv::read_vec;
use super::gather::BevGather;
use super::input::{FrameInputs, InputTables, prepare};
use super::network::{GenMapping, NetworkInput};
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::ipm::{IpmImage, RgbView};
use crate::osm::OsmRaster;

/// The weights built into the binaries: `params/weights/genmapping_lite.bpk`, trained by
/// `params/weights/train_default.sh`.
pub const EMBEDDED_WEIGHTS: &[u8] = include_bytes!("../../../params/weights/genmapping_lite.bpk");

/// The configuration the embedded weights belong to.
pub const EMBEDDED_CONFIG: &str = "lite";

/// What the network predicts for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Class probabilities [4, rows, cols] (softmax; background, divider, ped_crossing,
    /// boundary).
    pub probs: Vec<f32>,
    /// Probability that each cell is drivable [rows, cols], when the network has the head.
    pub drivable: Option<Vec<f32>>,
    /// The IPM image the network saw (RGB8, before normalisation), with the cameras that see
    /// each cell; its grid is the prediction's.
    pub ipm: IpmImage,
    /// Milliseconds preparing the inputs (IPM, resizing, tables).
    pub prepare_ms: f64,
    /// Milliseconds in the network.
    pub forward_ms: f64,
}

/// A GenMapping network ready to infer on a plain (non-autodiff) device.
#[derive(Debug)]
pub struct MapModel {
    net: GenMapping,
    config: NetworkConfig,
    device: Device,
    grid: BevGrid,
    plane_height: f64,
    tables: InputTables,
}

impl MapModel {
    /// A model from a network already built (e.g. by training).
    pub fn from_network(
        config: NetworkConfig,
        net: GenMapping,
        grid: BevGrid,
        device: Device,
    ) -> Self {
        Self {
            net,
            config,
            device,
            grid,
            plane_height: 0.0,
            tables: InputTables::new(),
        }
    }

    /// A model with fresh (untrained) weights, for timing and shape checks.
    pub fn untrained(config: NetworkConfig) -> Self {
        let device = Device::default();
        let net = config.init(&device);
        Self::from_network(config, net, BevGrid::default(), device)
    }

    /// Parameter counts per branch.
    pub fn param_counts(&self) -> super::network::ParamCounts {
        self.net.param_counts()
    }

    /// The module tree, one line per layer.
    pub fn describe(&self) -> String {
        self.net.to_string()
    }

    /// Loads `config` (`lite`, `paper` or a YAML path) with `weights` (a burnpack file), or the
    /// embedded default weights when `weights` is `None`.
    pub fn load(config: &str, weights: Option<&Path>) -> Result<Self, ModelError> {
        let cfg = NetworkConfig::named(config)?;
        let device = Device::default();
        let net = cfg.init(&device);
        let net = match weights {
            Some(path) => load_weights_file(net, path)?,
            None if cfg.name == EMBEDDED_CONFIG => {
                load_weights_bytes(net, EMBEDDED_WEIGHTS, "embedded")?
            }
            None => {
                return Err(ModelError::Weights {
                    source_name: "embedded".into(),
                    reason: format!(
                        "the built-in weights are {EMBEDDED_CONFIG}'s, not {}'s; pass a weights file",
                        cfg.name
                    ),
                });
            }
        };
        Ok(Self::from_network(cfg, net, BevGrid::default(), device))
    }

    /// Predicts on another grid and ground-plane height from now on.
    pub fn set_grid(&mut self, grid: BevGrid, plane_height: f64) {
        if grid != self.grid || plane_height != self.plane_height {
            self.grid = grid;
            self.plane_height = plane_height;
            self.tables = InputTables::new();
        }
    }

    /// The network configuration.
    pub fn config(&self) -> &NetworkConfig {
        &self.config
    }

    /// The grid predictions are made on.
    pub fn grid(&self) -> &BevGrid {
        &self.grid
    }

    /// The network itself.
    pub fn network(&self) -> &GenMapping {
        &self.net
    }

    /// Predicts one frame: `images` in rig order (`None`: missing), each at its camera's size in
    /// `rig`; `osm` on the model's grid or `None` for an empty prior.
    pub fn predict(
        &mut self,
        rig: &Rig,
        images: &[Option<RgbView<'_>>],
        osm: Option<&OsmRaster>,
    ) -> Result<Prediction, ModelError> {
        let t0 = Instant::now();
        let (inputs, ipm) = prepare(
            &self.config,
            &self.grid,
            self.plane_height,
            rig,
            images,
            osm,
            &mut self.tables,
            false,
        )?;
        let prepare_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let (probs, drivable) = self.forward_probs_drivable(&inputs)?;
        let forward_ms = t1.elapsed().as_secs_f64() * 1e3;
        Ok(Prediction {
            probs,
            drivable,
            ipm,
            prepare_ms,
            forward_ms,
        })
    }

    /// Class probabilities [4, rows, cols] for prepared inputs.
    pub fn forward_probs(&self, inputs: &FrameInputs) -> Result<Vec<f32>, ModelError> {
        Ok(self.forward_probs_drivable(inputs)?.0)
    }

    /// Class probabilities [4, rows, cols] and, with the head, drivable probabilities
    /// [rows, cols] for prepared inputs.
    pub fn forward_probs_drivable(
        &self,
        inputs: &FrameInputs,
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), ModelError> {
        let (logits, drivable) = self
            .net
            .forward_bev_drivable(to_network_input(&[inputs], &self.device))?;
        let [_, classes, rows, cols] = logits.dims();
        let mut v = read_vec(logits, "logits")?;
        softmax_classes(&mut v, classes, rows * cols);
        let drivable = match drivable {
            Some(d) => Some(
                read_vec(d, "drivable logits")?
                    .into_iter()
                    .map(|z| 1.0 / (1.0 + (-z).exp()))
                    .collect(),
            ),
            None => None,
        };
        Ok((v, drivable))
    }
}

/// Softmax over the class planes of `[classes, cells]` logits, in place. On the host because
/// Burn's softmax over a non-last axis walked the tensor strided on one thread (`perf`).
fn softmax_classes(v: &mut [f32], classes: usize, cells: usize) {
    if classes == 0 || cells == 0 {
        return;
    }
    let plane: &[f32] = v;
    // Per cell, the largest logit (subtracted so that exp cannot overflow) and the sum.
    let norm: Vec<(f32, f32)> = (0..cells)
        .into_par_iter()
        .map(|i| {
            let m = (0..classes)
                .map(|k| plane[k * cells + i])
                .fold(f32::NEG_INFINITY, f32::max);
            let sum = (0..classes).map(|k| (plane[k * cells + i] - m).exp()).sum();
            (m, sum)
        })
        .collect();
    v.par_chunks_mut(cells).for_each(|p| {
        for (x, &(m, sum)) in p.iter_mut().zip(&norm) {
            *x = (*x - m).exp() / sum;
        }
    });
}

/// Uploads prepared frames as one batch (all from the same rig and config).
pub fn to_network_input(frames: &[&FrameInputs], device: &Device) -> NetworkInput {
    let b = frames.len();
    let first = frames[0];
    let (rows, cols) = (first.grid.rows, first.grid.cols);
    let (w, h) = first.image_size;
    let cams = first.cameras;
    let cat = |f: &dyn Fn(&FrameInputs) -> &[f32]| -> Vec<f32> {
        frames.iter().flat_map(|fr| f(fr).iter().copied()).collect()
    };
    let ipm = Tensor::<4>::from_data(
        TensorData::new(cat(&|f| &f.ipm), [b, 3, rows, cols]),
        device,
    );
    let osm = Tensor::<4>::from_data(
        TensorData::new(cat(&|f| &f.osm), [b, 1, rows, cols]),
        device,
    );
    let images = Tensor::<5>::from_data(
        TensorData::new(cat(&|f| &f.images), [b, cams, 3, h, w]),
        device,
    );
    let fine = first.feature_grid;
    let tables: Vec<_> = frames.iter().map(|f| &f.feature_ipm).collect();
    let feature_ipm = BevGather::new(&tables, fine.rows, fine.cols, device);
    NetworkInput {
        ipm,
        osm,
        images,
        feature_ipm,
    }
}

/// Loads a burnpack file into `net`; the error names the file and why it does not fit.
pub fn load_weights_file(net: GenMapping, path: &Path) -> Result<GenMapping, ModelError> {
    // A burnpack holds each parameter once as f32 plus a header: twice that, and a megabyte of
    // slack, bounds any file of this network (a stray `/dev/zero` or a multi-gigabyte file is
    // refused before it is read).
    let max = burn::module::Module::num_params(&net) as u64 * 8 + (1 << 20);
    let bytes = crate::files::read_bounded(path, max).map_err(|e| ModelError::Weights {
        source_name: path.display().to_string(),
        reason: e.to_string(),
    })?;
    load_weights_bytes(net, &bytes, &path.display().to_string())
}

/// Longest loader message kept in a weights error, bytes.
const MAX_REASON: usize = 300;

/// Loads burnpack bytes into `net`.
pub fn load_weights_bytes(
    net: GenMapping,
    bytes: &[u8],
    source_name: &str,
) -> Result<GenMapping, ModelError> {
    let err = |reason: String| ModelError::Weights {
        source_name: source_name.to_owned(),
        reason,
    };
    // The burnpack reader trusts sizes in the header; a crafted file must not take the
    // process down.
    let record = std::panic::catch_unwind(|| {
        ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
    })
    .map_err(|_| err("the burnpack reader panicked on this file".into()))?
    .map_err(|e| err(format!("{e:?}")))?;
    net.try_load_record(record).map_err(|e| {
        // The loader lists every missing tensor: a file of another configuration would print
        // hundreds of names. The start says which part of the network it is.
        let mut text = format!("{e:?}");
        if text.len() > MAX_REASON {
            let cut = (0..=MAX_REASON)
                .rev()
                .find(|&i| text.is_char_boundary(i))
                .unwrap_or(0);
            text.truncate(cut);
            text.push_str("… (is it the weights of another --config?)");
        }
        err(format!("does not fit the network: {text}"))
    })
}

/// Saves `net` to a burnpack file, through a temporary file and a rename.
pub fn save_weights(net: &GenMapping, path: &Path) -> Result<(), ModelError> {
    let err = |reason: String| ModelError::Weights {
        source_name: path.display().to_string(),
        reason,
    };
    let bytes = net
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| err(format!("{e:?}")))?;
    crate::atomic::write_atomic(path, &bytes).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::softmax_classes;

    #[test]
    fn class_softmax_matches_its_definition_per_cell_even_for_huge_logits() {
        let (classes, cells) = (4, 37);
        let mut v: Vec<f32> = (0..classes * cells)
            .map(|i| ((i * 7919) % 101) as f32 * 0.13 - 6.0)
            .collect();
        // A cell whose logits would overflow exp unshifted.
        for k in 0..classes {
            v[k * cells + 5] = 1000.0 + k as f32;
        }
        let logits = v.clone();
        softmax_classes(&mut v, classes, cells);
        for i in 0..cells {
            let z: Vec<f64> = (0..classes)
                .map(|k| f64::from(logits[k * cells + i]))
                .collect();
            let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let sum: f64 = z.iter().map(|x| (x - m).exp()).sum();
            for k in 0..classes {
                let want = (z[k] - m).exp() / sum;
                let got = f64::from(v[k * cells + i]);
                assert!(
                    (got - want).abs() < 1e-6,
                    "cell {i} class {k}: {got} vs {want}"
                );
            }
        }
    }
}
