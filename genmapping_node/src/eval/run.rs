//! Evaluating a model over a `genmapping sim` dataset: per-class IoU and mIoU, vector AP, frames
//! per second, optionally under a corruption applied on the fly, and the generalization ratio.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{ApEvaluator, ApReport, IouAccumulator, IouReport};
use crate::classes::ELEMENT_CLASS_NAMES;
use crate::geometry::{Rig, RigCamera};
use crate::model::ModelError;
use crate::osm::{LatLon, OsmPrior, OsmPriorConfig};
use crate::pipeline::{Frame, Pipeline};
use crate::sim::dataset::{Dataset, LoadedFrame};
use crate::sim::{Corruption, CorruptionContext};
use crate::vectorize::VectorElement;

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
    /// The model could not be loaded.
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
    /// Evaluate only these frame indices (clipped to the dataset), before `max_frames`.
    pub frames: Option<std::ops::Range<usize>>,
}

/// The result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// IoU per class and mIoU.
    pub iou: IouReport,
    /// Chamfer AP per class and mAP.
    pub ap: ApReport,
    /// Drivable-area cells in the intersection and the union (predicted probability > 0.5
    /// against the dataset's `drivable.png`, seen cells of known drivability), when both the
    /// network and the dataset have them.
    pub drivable: Option<[u64; 2]>,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames per second of the model (preparation and network, not disk reads).
    pub fps: f64,
}

/// The `--json` form of a report: fractions in [0, 1], `null` for a class the ground truth
/// does not label (or that neither truth nor prediction has).
#[derive(Debug, Clone, Serialize)]
pub struct EvalJson {
    /// Mean IoU over the labelled classes.
    pub miou: f64,
    /// IoU per class name.
    pub iou: std::collections::BTreeMap<String, Option<f64>>,
    /// Mean AP over the labelled classes and the thresholds.
    pub map: Option<f64>,
    /// AP per class name.
    pub ap: std::collections::BTreeMap<String, Option<f64>>,
    /// Names of the classes the ground truth labels.
    pub labelled: Vec<String>,
    /// Cells in the intersection and the union per labelled class, summed over the frames,
    /// as `[intersection, union]`: what pools several datasets' IoU.
    pub cells: std::collections::BTreeMap<String, [u64; 2]>,
    /// Drivable-area IoU, when the network and the dataset both have a drivable area.
    pub drivable_iou: Option<f64>,
    /// Its `[intersection, union]` cells.
    pub drivable_cells: Option<[u64; 2]>,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
}

impl EvalReport {
    /// The JSON form.
    pub fn to_json(&self) -> EvalJson {
        let map = |v: &[f64; 3]| {
            ELEMENT_CLASS_NAMES
                .iter()
                .zip(v)
                .map(|(n, &x)| ((*n).to_owned(), (!x.is_nan()).then_some(x)))
                .collect()
        };
        EvalJson {
            miou: self.iou.miou,
            iou: map(&self.iou.iou),
            map: (!self.ap.map.is_nan()).then_some(self.ap.map),
            ap: map(&self.ap.class_ap),
            labelled: ELEMENT_CLASS_NAMES
                .iter()
                .zip(self.iou.labelled)
                .filter(|(_, l)| *l)
                .map(|(n, _)| (*n).to_owned())
                .collect(),
            cells: ELEMENT_CLASS_NAMES
                .iter()
                .zip(self.iou.labelled.iter().zip(self.iou.cells))
                .filter(|(_, (l, _))| **l)
                .map(|(n, (_, (i, u)))| ((*n).to_owned(), [i, u]))
                .collect(),
            drivable_iou: self.drivable_iou(),
            drivable_cells: self.drivable,
            frames: self.frames,
            fps: self.fps,
        }
    }

    /// Drivable-area IoU, when measured (and the union is not empty).
    pub fn drivable_iou(&self) -> Option<f64> {
        self.drivable
            .filter(|[_, u]| *u > 0)
            .map(|[i, u]| i as f64 / u as f64)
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

/// Evaluates `pipeline` (the node's own frame → map path) on every frame of the dataset in
/// `dir`: every labelled cell is scored, a cell no camera sees counts as predicted background,
/// and classes the dataset does not label are `n/a`.
pub fn evaluate(
    pipeline: &mut Pipeline,
    dir: &Path,
    opts: &EvalOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<EvalReport, EvalError> {
    let err = data_err(dir);
    let ds = Dataset::open(dir).map_err(|e| err(e.to_string()))?;
    let grid = ds.grid().map_err(|e| err(e.to_string()))?;
    // The network is grid-agnostic (inputs are padded); it predicts on the dataset's grid.
    pipeline.set_grid(grid, 0.0);
    let prior = match ds.osm_path() {
        Some(path) if !opts.no_osm => Some(
            OsmPrior::load(&path, &OsmPriorConfig::default()).map_err(|e| err(e.to_string()))?,
        ),
        _ => None,
    };
    pipeline.set_osm(prior.map(Into::into));
    let fog = opts
        .corruption
        .is_some_and(|c| c.kind == crate::sim::CorruptionKind::Fog);
    let mut depths: Option<(Rig, Vec<Vec<f32>>)> = None;
    let range = opts.frames.clone().unwrap_or(0..ds.len());
    let first = range.start.min(ds.len());
    let end = range.end.clamp(first, ds.len());
    let n = opts.max_frames.map_or(end - first, |m| m.min(end - first));
    let labelled = ds.labelled();
    let mut iou = IouAccumulator::with_labelled(labelled);
    let mut ap = ApEvaluator::with_labelled(labelled);
    let mut model_s = 0.0;
    let mut drivable: Option<[u64; 2]> = None;
    for (i, k) in (first..first + n).enumerate() {
        let LoadedFrame {
            frame: mut f,
            rig,
            meta,
        } = ds.load(k).map_err(|e| err(e.to_string()))?;
        if let Some(c) = &opts.corruption {
            if fog && depths.as_ref().is_none_or(|(r, _)| *r != rig) {
                depths = Some((rig.clone(), rig.cameras.iter().map(ground_depth).collect()));
            }
            let cams = f.images.len();
            for (ci, img) in f.images.iter_mut().enumerate() {
                let ctx = CorruptionContext {
                    seed: ds.manifest().seed,
                    frame: k,
                    camera: ci,
                    cameras: cams,
                };
                let depth = depths.as_ref().map(|(_, d)| d[ci].as_slice());
                c.apply(&mut img.rgb, img.width, img.height, depth, &ctx);
            }
        }
        let frame = Frame {
            stamp_ns: meta
                .stamp_ns
                .unwrap_or_else(|| (meta.stamp_s * 1e9).round() as i64),
            rig: &rig,
            images: f.views(),
            fix: Some(LatLon::new(f.gps.lat, f.gps.lon)),
            yaw: Some(f.pose.yaw),
        };
        let out = pipeline
            .run(&frame)
            .map_err(|e| err(format!("frame {k}: {e}")))?;
        model_s += out.times.total_ms * 1e-3;
        iou.add(&out.classes, &f.gt, None);
        if let Some(p) = &out.drivable
            && f.drivable.len() == p.len()
        {
            let acc = drivable.get_or_insert([0, 0]);
            for ((&truth, &prob), &count) in f.drivable.iter().zip(p).zip(&out.ipm.count) {
                if count == 0 || truth > 1 {
                    continue;
                }
                let (t, q) = (truth == 1, prob > 0.5);
                acc[0] += u64::from(t && q);
                acc[1] += u64::from(t || q);
            }
        }
        let truth: Vec<VectorElement> = f
            .elements
            .iter()
            .map(|e| VectorElement {
                class: e.class,
                points: e.points.clone(),
                closed: e.closed,
                confidence: 1.0,
            })
            .collect();
        ap.add(&out.elements, &truth);
        progress(i + 1, n);
    }
    Ok(EvalReport {
        iou: iou.report(),
        ap: ap.report(),
        drivable,
        frames: n,
        fps: if model_s > 0.0 {
            n as f64 / model_s
        } else {
            0.0
        },
    })
}

/// The paper's generalization ratio `M_A→B / M_A` of one model (mIoU), and both values.
pub fn generalization_ratio(
    model: &mut Pipeline,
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
