//! Evaluating a model over a `genmapping sim` dataset: per-class IoU and mIoU, vector AP, frames
//! per second, optionally under a corruption applied on the fly, and the generalization ratio.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::{ApEvaluator, ApReport, CLASS_NAMES, IouAccumulator, IouReport};
use crate::geometry::{Rig, RigCamera};
use crate::model::{MapModel, ModelError};
use crate::osm::{EgoPose, OsmPrior, OsmPriorConfig};
use crate::sim::dataset::Dataset;
use crate::sim::{Corruption, CorruptionContext, ElementClass};
use crate::vectorize::{VectorElement, VectorizeConfig, vectorize};

/// What can stop an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A dataset or frame that cannot be read.
    #[error("dataset {}: {reason}", path.display())]
    Data {
        /// The dataset folder.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The model refused the frame.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// How to evaluate.
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    /// Leave the OSM prior empty.
    pub no_osm: bool,
    /// Corrupt the camera images before the model sees them.
    pub corruption: Option<Corruption>,
    /// Evaluate at most this many frames.
    pub max_frames: Option<usize>,
}

/// The result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// IoU per class and mIoU.
    pub iou: IouReport,
    /// Chamfer AP per class and mAP.
    pub ap: ApReport,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames per second of the model (preparation and network, not disk reads).
    pub fps: f64,
}

/// The `--json` form of a report: fractions in [0, 1].
#[derive(Debug, Clone, Serialize)]
pub struct EvalJson {
    /// Mean IoU over the three classes.
    pub miou: f64,
    /// IoU per class name.
    pub iou: std::collections::BTreeMap<String, f64>,
    /// Mean AP over classes and thresholds.
    pub map: f64,
    /// AP per class name.
    pub ap: std::collections::BTreeMap<String, f64>,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
}

impl EvalReport {
    /// The JSON form.
    pub fn to_json(&self) -> EvalJson {
        let map = |v: &[f64; 3]| {
            CLASS_NAMES
                .iter()
                .zip(v)
                .map(|(n, &x)| ((*n).to_owned(), if x.is_nan() { 0.0 } else { x }))
                .collect()
        };
        EvalJson {
            miou: self.iou.miou,
            iou: map(&self.iou.iou),
            map: self.ap.map,
            ap: map(&self.ap.class_ap),
            frames: self.frames,
            fps: self.fps,
        }
    }
}

/// Per-pixel distance along each ray to the ground plane z = 0 (infinite above the horizon):
/// the depth that on-the-fly fog attenuates by.
pub fn ground_depth(cam: &RigCamera) -> Vec<f32> {
    let m = &cam.model;
    let (w, h) = (m.width as usize, m.height as usize);
    let origin = cam.base_link_from_camera.translation.vector;
    let mut out = vec![f32::INFINITY; w * h];
    for v in 0..h {
        for u in 0..w {
            let Some(ray) = m.unproject(u as f64, v as f64) else {
                continue;
            };
            let d = cam.base_link_from_camera.rotation * ray;
            if d.z < -1e-6 {
                let t = -origin.z / d.z;
                out[v * w + u] = (t * d.norm()) as f32;
            }
        }
    }
    out
}

fn data_err(path: &Path) -> impl Fn(String) -> EvalError + '_ {
    move |reason| EvalError::Data {
        path: path.to_path_buf(),
        reason,
    }
}

/// Evaluates `model` on every frame of the dataset in `dir`.
pub fn evaluate(
    model: &mut MapModel,
    dir: &Path,
    opts: &EvalOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<EvalReport, EvalError> {
    let err = data_err(dir);
    let ds = Dataset::open(dir).map_err(|e| err(e.to_string()))?;
    let rig: Rig = ds.rig().clone();
    let grid = ds.grid().map_err(|e| err(e.to_string()))?;
    // The network is grid-agnostic (inputs are padded); it predicts on the dataset's grid.
    model.set_grid(grid, 0.0);
    let prior = if opts.no_osm {
        None
    } else {
        let path = ds.osm_path();
        Some(OsmPrior::load(&path, &OsmPriorConfig::default()).map_err(|e| err(e.to_string()))?)
    };
    let depths: Option<Vec<Vec<f32>>> = opts
        .corruption
        .filter(|c| c.kind == crate::sim::CorruptionKind::Fog)
        .map(|_| rig.cameras.iter().map(ground_depth).collect());
    let n = opts.max_frames.map_or(ds.len(), |m| m.min(ds.len()));
    let vcfg = VectorizeConfig::default();
    let mut iou = IouAccumulator::new();
    let mut ap = ApEvaluator::new();
    let mut model_s = 0.0;
    for k in 0..n {
        let mut frame = ds.frame(k).map_err(|e| err(e.to_string()))?;
        if let Some(c) = &opts.corruption {
            let cams = frame.images.len();
            for (ci, img) in frame.images.iter_mut().enumerate() {
                let ctx = CorruptionContext {
                    seed: ds.manifest().seed,
                    frame: k,
                    camera: ci,
                    cameras: cams,
                };
                let depth = depths.as_ref().map(|d| d[ci].as_slice());
                c.apply(&mut img.rgb, img.width, img.height, depth, &ctx);
            }
        }
        let t0 = Instant::now();
        let raster = match &prior {
            Some(p) => {
                let pose = EgoPose::new(frame.gps.lat, frame.gps.lon, frame.pose.yaw);
                Some(
                    p.rasterize(&pose, &grid)
                        .map_err(|e| err(format!("frame {k}: {e}")))?,
                )
            }
            None => None,
        };
        let views = frame.views();
        let pred = model.predict(&rig, &views, raster.as_ref())?;
        model_s += t0.elapsed().as_secs_f64();
        let classes = argmax(&pred.probs, 4, grid.len());
        iou.add(&classes, &frame.gt, None);
        let planes: [Vec<f32>; 3] = std::array::from_fn(|c| {
            pred.probs[(c + 1) * grid.len()..(c + 2) * grid.len()].to_vec()
        });
        let predicted = vectorize(&classes, Some(&planes), &grid, &vcfg);
        let truth: Vec<VectorElement> = frame
            .elements
            .iter()
            .map(|e| VectorElement {
                class: match e.class {
                    ElementClass::Divider => 1,
                    ElementClass::PedCrossing => 2,
                    ElementClass::Boundary => 3,
                },
                points: e.points.clone(),
                closed: e.closed,
                confidence: 1.0,
            })
            .collect();
        ap.add(&predicted, &truth);
        progress(k + 1, n);
    }
    Ok(EvalReport {
        iou: iou.report(),
        ap: ap.report(),
        frames: n,
        fps: if model_s > 0.0 {
            n as f64 / model_s
        } else {
            0.0
        },
    })
}

/// Per-cell argmax of [classes, n] scores (probabilities or logits); ties keep the lower class,
/// so equal inputs give equal maps everywhere.
pub fn argmax(probs: &[f32], classes: usize, n: usize) -> Vec<u8> {
    (0..n)
        .map(|i| {
            let mut best = 0usize;
            for c in 1..classes {
                if probs[c * n + i] > probs[best * n + i] {
                    best = c;
                }
            }
            best as u8
        })
        .collect()
}

/// The paper's generalization ratio `M_A→B / M_A` of one model (mIoU), and both values.
pub fn generalization_ratio(
    model: &mut MapModel,
    train_data: &Path,
    data: &Path,
    opts: &EvalOptions,
) -> Result<(f64, EvalReport, EvalReport), EvalError> {
    let a = evaluate(model, train_data, opts, |_, _| {})?;
    let b = evaluate(model, data, opts, |_, _| {})?;
    let ratio = if a.iou.miou > 0.0 {
        b.iou.miou / a.iou.miou
    } else {
        f64::NAN
    };
    Ok((ratio, a, b))
}
