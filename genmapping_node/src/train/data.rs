//! Training samples from `genmapping sim` datasets: the network's inputs, the BEV and
//! perspective ground truth, with Bidirectional Data Augmentation's forward half applied, and
//! a loader that prepares them on its own threads.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::TrainError;
use super::photometric::Photometric;
use crate::grid::BevGrid;
use crate::model::config::NetworkConfig;
use crate::model::input::{FrameInputs, InputTables, flip_plane_rows, prepare, rotate_rig};
use crate::osm::{EgoPose, OsmPrior, OsmPriorConfig};
use crate::sim::dataset::{Dataset, GT_UNLABELLED};
use crate::sim::{DRIVABLE_UNKNOWN, SimFrame};

/// Largest rotation of BiDA's forward augmentation (paper: ±10°).
pub const MAX_ROTATION_DEG: f64 = 10.0;

/// One training sample.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The network's inputs (with their CVML table).
    pub inputs: FrameInputs,
    /// BEV class ids [rows, cols], augmented like the inputs.
    pub gt: Vec<u8>,
    /// Drivable area [rows, cols] (0, 1, [`DRIVABLE_UNKNOWN`]), augmented like the inputs, when
    /// the dataset stores one.
    pub drivable: Option<Vec<u8>>,
    /// Perspective marking (1) vs background (0) per camera [cams, h, w] at the config size.
    pub pv_gt: Vec<u8>,
    /// Which cameras delivered an image.
    pub present: Vec<bool>,
    /// Which of divider, ped_crossing, boundary the ground truth labels; a background cell of
    /// a dataset that leaves a class out may be that class, so the loss allows both there.
    pub labelled: [bool; 3],
}

/// The augmentation of one sample: BiDA's forward half and the photometric draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augment {
    /// Rotation of the BEV plane about the ego origin, radians.
    pub rotation: f64,
    /// Mirror y → −y.
    pub flip: bool,
    /// Seed of the per-camera [`Photometric`] draws; `None`: images as rendered.
    pub photometric: Option<u64>,
    /// Leave the OSM prior empty for this sample, as for a user without an extract.
    pub drop_osm: bool,
}

impl Augment {
    /// No augmentation.
    pub const NONE: Self = Self {
        rotation: 0.0,
        flip: false,
        photometric: None,
        drop_osm: false,
    };

    /// A random draw: rotation uniform in ±10° and a flip with probability ½, each applied
    /// with probability ½ ("rotation and/or flip").
    pub fn random(rng: &mut impl Rng) -> Self {
        let max = MAX_ROTATION_DEG.to_radians();
        Self {
            rotation: if rng.random_bool(0.5) {
                rng.random_range(-max..=max)
            } else {
                0.0
            },
            flip: rng.random_bool(0.5),
            photometric: None,
            drop_osm: false,
        }
    }
}

/// Which augmentations the loader draws for each sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AugmentPolicy {
    /// BiDA's forward rotation and flip.
    pub bida: bool,
    /// A photometric draw per camera.
    pub photometric: bool,
    /// Probability of training a sample without its OSM prior.
    pub osm_dropout: f64,
}

impl AugmentPolicy {
    /// No augmentation (validation).
    pub const NONE: Self = Self {
        bida: false,
        photometric: false,
        osm_dropout: 0.0,
    };
}

/// One dataset opened for training, with its OSM prior.
#[derive(Debug)]
pub struct Source {
    /// The dataset.
    pub dataset: Dataset,
    /// Its prior, unless training without OSM.
    pub osm: Option<OsmPrior>,
    /// The folder.
    pub dir: PathBuf,
}

impl Source {
    /// Opens `dir` and, unless `no_osm`, loads its `osm.osm`.
    pub fn open(dir: &Path, no_osm: bool) -> Result<Self, TrainError> {
        let dataset = Dataset::open(dir).map_err(|e| TrainError::Data {
            path: dir.to_path_buf(),
            reason: e.to_string(),
        })?;
        let osm = match dataset.osm_path() {
            Some(path) if !no_osm => {
                let cfg = OsmPriorConfig::default();
                Some(OsmPrior::load(&path, &cfg).map_err(|e| TrainError::Data {
                    path,
                    reason: e.to_string(),
                })?)
            }
            _ => None,
        };
        Ok(Self {
            dataset,
            osm,
            dir: dir.to_path_buf(),
        })
    }
}

/// Builds one sample from frame `k` of `src` with augmentation `aug`.
pub fn make_sample(
    cfg: &NetworkConfig,
    src: &Source,
    k: usize,
    aug: Augment,
    tables: &mut InputTables,
) -> Result<Sample, TrainError> {
    let err = |reason: String| TrainError::Data {
        path: src.dir.clone(),
        reason: format!("frame {k}: {reason}"),
    };
    let loaded = src.dataset.load(k).map_err(|e| err(e.to_string()))?;
    let mut frame = loaded.frame;
    let grid = frame.grid;
    if frame.perspective_gt.is_empty() {
        frame.perspective_gt = project_ground_truth(&loaded.rig, &grid, &frame.gt);
    }
    if let Some(seed) = aug.photometric {
        for (c, img) in frame.images.iter_mut().enumerate() {
            let cam_seed = seed ^ (c as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
            Photometric::random(&mut ChaCha8Rng::seed_from_u64(cam_seed)).apply(
                &mut img.rgb,
                img.width,
                img.height,
                cam_seed,
            );
        }
    }
    let rig = rotate_rig(&loaded.rig, aug.rotation);
    // A camera blacked out by CameraCrash/FrameLost still delivers an (all-black) image, and
    // the network sees it as the live node would: every camera is present.
    let views = frame.views();
    // The augmented grid shows the original ground turned by +rotation, so the prior is
    // rasterized at heading yaw − rotation (cell c ↔ ENU t + R(yaw) R(−rotation) c).
    let raster = match &src.osm {
        Some(prior) if !aug.drop_osm => {
            let pose = EgoPose::new(frame.gps.lat, frame.gps.lon, frame.pose.yaw - aug.rotation);
            Some(
                prior
                    .rasterize(&pose, &grid)
                    .map_err(|e| err(e.to_string()))?,
            )
        }
        _ => None,
    };
    let (mut inputs, _) = prepare(cfg, &grid, 0.0, &rig, &views, raster.as_ref(), tables, true)
        .map_err(|e| err(e.to_string()))?;
    let mut gt = rotate_labels(&frame.gt, &grid, aug.rotation);
    // Cells turned in from beyond the grid have no known drivability.
    let mut drivable = (frame.drivable.len() == grid.len())
        .then(|| rotate_plane(&frame.drivable, &grid, aug.rotation, DRIVABLE_UNKNOWN));
    let pv_gt = perspective_targets(cfg, &frame);
    if aug.flip {
        inputs.flip_rows();
        flip_plane_rows(&mut gt, grid.rows, grid.cols);
        if let Some(d) = drivable.as_mut() {
            flip_plane_rows(d, grid.rows, grid.cols);
        }
    }
    Ok(Sample {
        inputs,
        gt,
        drivable,
        pv_gt,
        present: vec![true; frame.images.len()],
        labelled: src.dataset.labelled(),
    })
}

/// The BEV ground truth as each camera sees it through IPM, exactly as `genmapping sim` makes
/// `pv_gt/` (for datasets that store none): per pixel whose ray meets the ground plane z = 0
/// inside the grid, that cell's value; 0 elsewhere.
pub fn project_ground_truth(rig: &crate::geometry::Rig, grid: &BevGrid, gt: &[u8]) -> Vec<Vec<u8>> {
    let rays = crate::sim::Renderer::new(rig);
    (0..rig.cameras.len())
        .map(|k| rays.perspective_gt(k, gt, grid))
        .collect()
}

/// The label grid turned by `theta` about the ego origin, nearest neighbour:
/// out(c) = in(R(−θ) c); cells that come from outside the grid are background.
pub fn rotate_labels(gt: &[u8], grid: &BevGrid, theta: f64) -> Vec<u8> {
    rotate_plane(gt, grid, theta, 0)
}

/// A grid plane turned like [`rotate_labels`], cells from outside the grid set to `fill`.
fn rotate_plane(gt: &[u8], grid: &BevGrid, theta: f64, fill: u8) -> Vec<u8> {
    if theta == 0.0 {
        return gt.to_vec();
    }
    let (s, c) = (-theta).sin_cos();
    let mut out = vec![fill; gt.len()];
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let (x, y) = grid.cell_center(row, col);
            let (xs, ys) = (c * x - s * y, s * x + c * y);
            if let Some((r, cc)) = grid.cell_of(xs, ys) {
                out[row * grid.cols + col] = gt[r * grid.cols + cc];
            }
        }
    }
    out
}

/// Perspective targets at the config size: a pixel is marking (1) when any class id 1–3 lies in
/// the source block under it (thin far-away lines survive the shrink), unknown
/// ([`GT_UNLABELLED`]) when it has none but an unlabelled cell, else background (0).
fn perspective_targets(cfg: &NetworkConfig, frame: &SimFrame) -> Vec<u8> {
    let (w, h) = (cfg.camera_width, cfg.camera_height);
    let mut out = vec![0u8; frame.images.len() * w * h];
    for (k, (img, pv)) in frame.images.iter().zip(&frame.perspective_gt).enumerate() {
        let dst = &mut out[k * w * h..(k + 1) * w * h];
        for (oy, row) in dst.chunks_mut(w).enumerate() {
            let y0 = oy * img.height / h;
            let y1 = ((oy + 1) * img.height)
                .div_ceil(h)
                .clamp(y0 + 1, img.height);
            for (ox, v) in row.iter_mut().enumerate() {
                let x0 = ox * img.width / w;
                let x1 = ((ox + 1) * img.width).div_ceil(w).clamp(x0 + 1, img.width);
                let mut unknown = false;
                let marking = (y0..y1).any(|y| {
                    pv[y * img.width + x0..y * img.width + x1].iter().any(|&c| {
                        unknown |= c == GT_UNLABELLED;
                        (1..=3).contains(&c)
                    })
                });
                *v = if marking {
                    1
                } else if unknown {
                    GT_UNLABELLED
                } else {
                    0
                };
            }
        }
    }
    out
}

/// Identifies one frame of one source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRef {
    /// Index into the sources.
    pub source: usize,
    /// Frame index in that dataset.
    pub frame: usize,
}

/// Prepares samples on background threads, in the order given, a bounded number ahead.
pub struct Loader {
    rx: Receiver<Result<Sample, TrainError>>,
    workers: Vec<JoinHandle<()>>,
}

impl Loader {
    /// Starts `threads` workers over `order`, each sample augmented as `policy` says with
    /// draws from `seed`.
    pub fn start(
        cfg: NetworkConfig,
        sources: std::sync::Arc<Vec<Source>>,
        order: Vec<FrameRef>,
        policy: AugmentPolicy,
        seed: u64,
        threads: usize,
    ) -> Self {
        let threads = threads.max(1);
        let (tx, rx) = sync_channel(2);
        // Each worker takes every `threads`-th sample and waits for its turn, so samples come
        // out in order whatever the workers' speeds.
        let turn = std::sync::Arc::new((std::sync::Mutex::new(0usize), std::sync::Condvar::new()));
        let workers = (0..threads)
            .map(|t| {
                let (cfg, sources, order, tx, turn): (_, _, Vec<FrameRef>, SyncSender<_>, _) = (
                    cfg.clone(),
                    sources.clone(),
                    order.clone(),
                    tx.clone(),
                    turn.clone(),
                );
                std::thread::spawn(move || {
                    let mut tables = InputTables::new();
                    for i in (t..order.len()).step_by(threads) {
                        let fr = order[i];
                        let mut rng = ChaCha8Rng::seed_from_u64(
                            seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                        );
                        let mut aug = if policy.bida {
                            Augment::random(&mut rng)
                        } else {
                            Augment::NONE
                        };
                        if policy.photometric {
                            aug.photometric = Some(rng.random());
                        }
                        if policy.osm_dropout > 0.0 {
                            aug.drop_osm = rng.random_bool(policy.osm_dropout.min(1.0));
                        }
                        let sample =
                            make_sample(&cfg, &sources[fr.source], fr.frame, aug, &mut tables);
                        let (lock, cv) = &*turn;
                        let Ok(mut next) = lock.lock() else { return };
                        while *next != i {
                            next = match cv.wait(next) {
                                Ok(n) => n,
                                Err(_) => return,
                            };
                        }
                        let stop = tx.send(sample).is_err();
                        *next += 1;
                        cv.notify_all();
                        if stop {
                            return;
                        }
                    }
                })
            })
            .collect();
        Self { rx, workers }
    }

    /// The next sample, or `None` when the order is exhausted.
    pub fn next_sample(&self) -> Option<Result<Sample, TrainError>> {
        self.rx.recv().ok()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        // Dropping the receiver makes every pending send fail, so the workers finish.
        let (_tx, rx) = sync_channel(0);
        drop(std::mem::replace(&mut self.rx, rx));
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ground_truth_projects_into_a_camera_where_its_rays_meet_the_ground() {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../params/rigs/nuscenes.yaml");
        let rig = crate::geometry::Rig::load(&path)
            .unwrap()
            .resized(&[(160, 90); 6])
            .unwrap();
        let grid = BevGrid::default();
        // Divider everywhere ahead of x = 5 m, unlabelled 3 m and more behind the car.
        let gt: Vec<u8> = (0..grid.len())
            .map(|i| {
                let (x, _) = grid.cell_center(i / grid.cols, i % grid.cols);
                if x > 5.0 {
                    1
                } else if x < -3.0 {
                    GT_UNLABELLED
                } else {
                    0
                }
            })
            .collect();
        let pv = project_ground_truth(&rig, &grid, &gt);
        let front = rig
            .cameras
            .iter()
            .position(|c| c.model.name == "CAM_FRONT")
            .unwrap();
        let back = rig
            .cameras
            .iter()
            .position(|c| c.model.name == "CAM_BACK")
            .unwrap();
        // The lower half of the front image looks at the road ahead; the sky sees nothing.
        assert_eq!(pv[front][80 * 160 + 80], 1);
        assert_eq!(pv[front][5 * 160 + 80], 0);
        assert_eq!(pv[back][60 * 160 + 80], GT_UNLABELLED);
    }

    #[test]
    fn labels_rotate_about_the_ego_origin() {
        let grid = BevGrid::default();
        let mut gt = vec![0u8; grid.len()];
        // A 1 m disc 10 m ahead; a quarter turn puts it 10 m to the left.
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let (x, y) = grid.cell_center(r, c);
                if (x - 10.0).hypot(y) < 0.5 {
                    gt[r * grid.cols + c] = 1;
                }
            }
        }
        let out = rotate_labels(&gt, &grid, std::f64::consts::FRAC_PI_2);
        let (r2, c2) = grid.cell_of(0.0, 10.0).unwrap();
        assert_eq!(out[r2 * grid.cols + c2], 1);
        let (r3, c3) = grid.cell_of(10.0, 0.0).unwrap();
        assert_eq!(out[r3 * grid.cols + c3], 0);
        let before = gt.iter().filter(|&&v| v == 1).count() as i64;
        let after = out.iter().filter(|&&v| v == 1).count() as i64;
        assert!((before - after).abs() <= 4, "{before} vs {after}");
    }
}
