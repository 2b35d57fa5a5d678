//! `Frame → MapOutput`: the one path from synced camera images to a map, used alike by the node,
//! replay, the demo and evaluation (docs/DESIGN.md, Architecture), so that what a test computes
//! offline is what the node publishes.
//!
//! One frame: the OSM prior around the fix (when a source, a fix and a heading are there), the
//! network's prediction (its IPM included), per-cell argmax over the four classes (background
//! where no camera sees), and the vectorized elements with their confidences.

use std::time::Instant;

use thiserror::Error;

use crate::classes::{NUM_CLASSES, argmax};
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::ipm::{IpmImage, RgbView};
use crate::model::{MapModel, Prediction};
use crate::osm::{Coverage, EgoPose, LatLon, OsmRaster, PriorSource};
use crate::params::ModelParams;
use crate::vectorize::{VectorElement, VectorizeConfig, vectorize};

/// Why a frame could not be turned into a map.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// The frame's images do not match its rig.
    #[error("frame has {images} images for {cameras} rig cameras")]
    CameraCount {
        /// Images in the frame.
        images: usize,
        /// Cameras in the rig.
        cameras: usize,
    },
    /// The frame has no image at all.
    #[error("frame has no camera image")]
    NoImages,
    /// The model failed on the frame.
    #[error("model: {0}")]
    Model(String),
    /// The model's prediction does not have the shape of the grid.
    #[error(
        "model returned {got} probabilities and {count} coverage cells for a {rows}×{cols} grid"
    )]
    PredictionShape {
        /// Probabilities returned.
        got: usize,
        /// Coverage cells returned.
        count: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
}

/// The network as the pipeline uses it: rig + images + prior in, class probabilities out.
pub trait MapPredictor: Send {
    /// The grid the predictions cover.
    fn grid(&self) -> BevGrid;
    /// Predicts on `grid` from now on, with the ground plane at `plane_height` in `base_link`.
    fn set_grid(&mut self, grid: BevGrid, plane_height: f64);
    /// Predicts one frame; `images` holds one entry per rig camera (`None`: missing).
    fn predict(
        &mut self,
        rig: &Rig,
        images: &[Option<RgbView<'_>>],
        osm: Option<&OsmRaster>,
    ) -> Result<Prediction, PipelineError>;
}

/// One synced frame: everything the map of one instant is made from.
#[derive(Debug, Clone)]
pub struct Frame<'a> {
    /// Stamp of the synced images, nanoseconds.
    pub stamp_ns: i64,
    /// The cameras with their calibration and pose at this stamp.
    pub rig: &'a Rig,
    /// One image per rig camera, in rig order; `None` for a camera missing from this frame.
    pub images: Vec<Option<RgbView<'a>>>,
    /// GPS fix, if there is a usable one.
    pub fix: Option<LatLon>,
    /// Heading of `base_link` in ENU (radians, counter-clockwise from east), if known.
    pub yaw: Option<f64>,
}

/// Whether the OSM prior went into a frame, and if not, why.
#[derive(Debug, Clone, PartialEq)]
pub enum PriorState {
    /// Drawn around the fix.
    Used {
        /// Road cells in the raster.
        road_cells: usize,
        /// Ways found near the fix.
        ways_near: usize,
        /// Whether every tile of the patch was there.
        coverage: Coverage,
    },
    /// No OSM source is configured.
    NoMap,
    /// No usable GPS fix.
    NoFix,
    /// A fix but no heading yet (no TF heading frame, not moved far enough).
    NoHeading,
    /// Rasterizing failed (bad fix numbers).
    Failed(String),
}

impl PriorState {
    /// Whether the prior was drawn.
    pub fn is_used(&self) -> bool {
        matches!(self, PriorState::Used { .. })
    }

    /// `complete`, `partial` or `absent`: what the frame's diagnostics say of its prior.
    pub fn completeness(&self) -> &'static str {
        match self {
            PriorState::Used {
                coverage: Coverage::Complete,
                ..
            } => "complete",
            PriorState::Used { .. } => "partial",
            _ => "absent",
        }
    }

    /// A short description for diagnostics.
    pub fn describe(&self) -> String {
        match self {
            PriorState::Used {
                road_cells,
                ways_near,
                coverage: Coverage::Complete,
            } => format!("prior drawn: {road_cells} road cells from {ways_near} ways"),
            PriorState::Used {
                road_cells,
                ways_near,
                coverage:
                    Coverage::Partial {
                        missing_tiles,
                        tiles,
                    },
            } => format!(
                "partial prior: {road_cells} road cells from {ways_near} ways, \
                 {missing_tiles} of {tiles} tiles not there yet"
            ),
            PriorState::NoMap => "no OSM source configured (osm.map_file, osm.tiles_dir, \
                 osm.overpass_url): empty prior"
                .into(),
            PriorState::NoFix => "no GPS fix: empty prior".into(),
            PriorState::NoHeading => {
                "no heading yet (no heading-frame TF, GPS has not moved far enough): empty prior"
                    .into()
            }
            PriorState::Failed(e) => format!("prior failed: {e}"),
        }
    }
}

/// Time spent per stage of one frame, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Drawing the OSM prior.
    pub osm_ms: f64,
    /// The model call, its IPM included.
    pub model_ms: f64,
    /// The forward pass alone (part of `model_ms`).
    pub forward_ms: f64,
    /// Argmax and vectorization.
    pub vectorize_ms: f64,
    /// The whole of [`Pipeline::run`].
    pub total_ms: f64,
}

/// The map of one frame.
#[derive(Debug, Clone)]
pub struct MapOutput {
    /// Stamp of the frame's images, nanoseconds.
    pub stamp_ns: i64,
    /// The grid every per-cell field uses.
    pub grid: BevGrid,
    /// Class probabilities, shape [4, rows, cols]; with the drivable head, the boundary plane
    /// raised to [`drivable_edge`] (the planes then need not sum to 1).
    pub probs: Vec<f32>,
    /// Argmax class per cell (0 where no camera sees).
    pub classes: Vec<u8>,
    /// Drivable-area probability per cell [rows, cols], from a network with the drivable head.
    pub drivable: Option<Vec<f32>>,
    /// Vectorized elements in `base_link`.
    pub elements: Vec<VectorElement>,
    /// The IPM image of the frame, with the cameras seeing each cell (`ipm.count`; 0: no
    /// camera sees it, the map is unknown there).
    pub ipm: IpmImage,
    /// Whether the OSM prior was used.
    pub prior: PriorState,
    /// The OSM raster the network saw (grid layout, 0–255), when the prior was used.
    pub prior_raster: Option<Vec<u8>>,
    /// Cells of the prior in tiles that were not there (grid layout), when it was partial.
    pub prior_unknown: Option<Vec<bool>>,
    /// Cameras of the rig with no image in this frame, by name.
    pub missing_cameras: Vec<String>,
    /// Per-stage times.
    pub times: StageTimes,
}

impl MapOutput {
    /// The probability plane of class `class` (0..4), grid layout.
    pub fn class_probs(&self, class: usize) -> &[f32] {
        let n = self.grid.len();
        self.probs
            .get(class * n..(class + 1) * n)
            .unwrap_or_default()
    }

    /// Whether any camera sees cell `i`.
    pub fn is_seen(&self, i: usize) -> bool {
        self.ipm.count.get(i).is_some_and(|&c| c > 0)
    }
}

/// Settings of the pipeline besides the model.
#[derive(Debug, Clone, Default)]
pub struct PipelineConfig {
    /// Where the OSM prior comes from; `None`: no prior.
    pub osm: Option<PriorSource>,
    /// The vectorizer's settings.
    pub vectorize: VectorizeConfig,
}

/// The frame → map path with its model and prior.
pub struct Pipeline {
    model: Box<dyn MapPredictor>,
    config: PipelineConfig,
    frames: u64,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline")
            .field("grid", &self.model.grid())
            .field("osm", &self.config.osm.is_some())
            .field("frames", &self.frames)
            .finish()
    }
}

impl MapPredictor for MapModel {
    fn grid(&self) -> BevGrid {
        *MapModel::grid(self)
    }

    fn set_grid(&mut self, grid: BevGrid, plane_height: f64) {
        MapModel::set_grid(self, grid, plane_height);
    }

    fn predict(
        &mut self,
        rig: &Rig,
        images: &[Option<RgbView<'_>>],
        osm: Option<&OsmRaster>,
    ) -> Result<Prediction, PipelineError> {
        MapModel::predict(self, rig, images, osm).map_err(|e| PipelineError::Model(e.to_string()))
    }
}

/// Per-cell argmax over the class planes; cells no camera sees are background.
pub fn argmax_classes(probs: &[f32], count: &[u8], cells: usize) -> Vec<u8> {
    let mut classes = argmax(probs, NUM_CLASSES, cells);
    for (i, c) in classes.iter_mut().enumerate() {
        if count.get(i).copied().unwrap_or(0) == 0 {
            *c = 0;
        }
    }
    classes
}

/// Half-width in cells of the drawn drivable outline: the ground truth draws boundaries
/// [`crate::sim::GT_THICKNESS_CELLS`] (5) cells wide.
const OUTLINE_RADIUS: i64 = 2;

/// The probability that the drivable area's edge passes within [`OUTLINE_RADIUS`] cells of each
/// cell, drawn as the ground truth draws a boundary: for two seen 4-neighbours with drivable
/// probabilities p and q, p(1 − q) + q(1 − p) (one is drivable and the other not), the largest
/// such value within the radius. Pairs with an unseen cell count for nothing (no edge against
/// unseen cells or beyond the grid); unseen cells get 0.
pub fn drivable_edge(drivable: &[f32], count: &[u8], rows: usize, cols: usize) -> Vec<f32> {
    let n = rows * cols;
    let seen = |i: usize| count.get(i).copied().unwrap_or(0) > 0;
    let p = |i: usize| drivable.get(i).copied().unwrap_or(0.0).clamp(0.0, 1.0);
    let pair = |i: usize, j: usize| {
        if seen(i) && seen(j) {
            p(i) * (1.0 - p(j)) + p(j) * (1.0 - p(i))
        } else {
            0.0
        }
    };
    // The edge between a cell and its right or lower neighbour is drawn from the cell itself:
    // half a cell off the true edge, and the line as wide as a ground-truth one.
    let mut edge = vec![0f32; n];
    for r in 0..rows {
        for c in 0..cols {
            let i = r * cols + c;
            let right = if c + 1 < cols { pair(i, i + 1) } else { 0.0 };
            let down = if r + 1 < rows { pair(i, i + cols) } else { 0.0 };
            edge[i] = right.max(down);
        }
    }
    let mut out = vec![0f32; n];
    let rad = OUTLINE_RADIUS;
    let (ri, ci) = (rows as i64, cols as i64);
    for r in 0..ri {
        for c in 0..ci {
            let i = (r * ci + c) as usize;
            if !seen(i) {
                continue;
            }
            let mut best = 0f32;
            for dr in -rad..=rad {
                for dc in -rad..=rad {
                    let (rr, cc) = (r + dr, c + dc);
                    if dr * dr + dc * dc <= rad * rad + 1
                        && rr >= 0
                        && cc >= 0
                        && rr < ri
                        && cc < ci
                    {
                        best = best.max(edge[(rr * ci + cc) as usize]);
                    }
                }
            }
            out[i] = best;
        }
    }
    out
}

impl Pipeline {
    /// The pipeline of the node's model parameters: `model.config` with `model.weights`
    /// (or the embedded weights), predicting on `grid` with the ground plane at
    /// `plane_height`.
    pub fn load(
        model: &ModelParams,
        grid: BevGrid,
        plane_height: f64,
        config: PipelineConfig,
    ) -> Result<Self, PipelineError> {
        let mut m = MapModel::load(model.config.as_str(), model.weights.as_deref())
            .map_err(|e| PipelineError::Model(e.to_string()))?;
        m.set_grid(grid, plane_height);
        Ok(Self::with_model(Box::new(m), config))
    }

    /// A pipeline around a model.
    pub fn with_model(model: Box<dyn MapPredictor>, config: PipelineConfig) -> Self {
        Self {
            model,
            config,
            frames: 0,
        }
    }

    /// The grid of the maps.
    pub fn grid(&self) -> BevGrid {
        self.model.grid()
    }

    /// Maps on `grid` from now on (evaluation follows each dataset's grid).
    pub fn set_grid(&mut self, grid: BevGrid, plane_height: f64) {
        self.model.set_grid(grid, plane_height);
    }

    /// Replaces the OSM prior's source (`None`: no prior).
    pub fn set_osm(&mut self, osm: Option<PriorSource>) {
        self.config.osm = osm;
    }

    /// Whether an OSM source is set up.
    pub fn has_osm(&self) -> bool {
        self.config.osm.is_some()
    }

    /// The OSM prior's source, if any.
    pub fn osm(&self) -> Option<&PriorSource> {
        self.config.osm.as_ref()
    }

    /// Frames run so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The OSM raster for a frame, the cells it could not know, and what became of it.
    fn prior(
        &self,
        frame: &Frame<'_>,
        grid: &BevGrid,
    ) -> (Option<OsmRaster>, Option<Vec<bool>>, PriorState) {
        let Some(osm) = &self.config.osm else {
            return (None, None, PriorState::NoMap);
        };
        let Some(fix) = frame.fix else {
            return (None, None, PriorState::NoFix);
        };
        let Some(yaw) = frame.yaw else {
            return (None, None, PriorState::NoHeading);
        };
        let pose = EgoPose::new(fix.lat_deg, fix.lon_deg, yaw);
        match osm.rasterize(&pose, grid) {
            Ok(r) => {
                let state = PriorState::Used {
                    road_cells: r.raster.road_cells(),
                    ways_near: r.raster.ways_near,
                    coverage: r.coverage,
                };
                (Some(r.raster), r.unknown, state)
            }
            Err(e) => (None, None, PriorState::Failed(e.to_string())),
        }
    }

    /// Runs one frame.
    pub fn run(&mut self, frame: &Frame<'_>) -> Result<MapOutput, PipelineError> {
        let start = Instant::now();
        if frame.images.len() != frame.rig.cameras.len() {
            return Err(PipelineError::CameraCount {
                images: frame.images.len(),
                cameras: frame.rig.cameras.len(),
            });
        }
        if frame.images.iter().all(Option::is_none) {
            return Err(PipelineError::NoImages);
        }
        let grid = self.model.grid();
        let t = Instant::now();
        let (raster, prior_unknown, prior) = self.prior(frame, &grid);
        let osm_ms = ms(t);

        let t = Instant::now();
        let mut pred = self
            .model
            .predict(frame.rig, &frame.images, raster.as_ref())?;
        let model_ms = ms(t);
        let n = grid.len();
        if pred.probs.len() != NUM_CLASSES * n || pred.ipm.count.len() != n {
            return Err(PipelineError::PredictionShape {
                got: pred.probs.len(),
                count: pred.ipm.count.len(),
                rows: grid.rows,
                cols: grid.cols,
            });
        }

        let t = Instant::now();
        if let Some(d) = &pred.drivable {
            // The drivable area's edge is a second estimate of the boundary: the boundary
            // plane takes the larger of the two before the argmax.
            let edge = drivable_edge(d, &pred.ipm.count, grid.rows, grid.cols);
            for (p, &e) in pred.probs[3 * n..4 * n].iter_mut().zip(&edge) {
                *p = p.max(e);
            }
        }
        let classes = argmax_classes(&pred.probs, &pred.ipm.count, n);
        let planes = [1, 2, 3].map(|c| pred.probs[c * n..(c + 1) * n].to_vec());
        let elements = vectorize(&classes, Some(&planes), &grid, &self.config.vectorize);
        let vectorize_ms = ms(t);

        let missing_cameras = frame
            .rig
            .cameras
            .iter()
            .zip(&frame.images)
            .filter(|(_, img)| img.is_none())
            .map(|(c, _)| c.model.name.clone())
            .collect();
        self.frames += 1;
        Ok(MapOutput {
            stamp_ns: frame.stamp_ns,
            grid,
            probs: pred.probs,
            classes,
            drivable: pred.drivable,
            elements,
            ipm: pred.ipm,
            prior,
            prior_raster: raster.map(|r| r.data),
            prior_unknown,
            missing_cameras,
            times: StageTimes {
                osm_ms,
                model_ms,
                forward_ms: pred.forward_ms,
                vectorize_ms,
                total_ms: ms(start),
            },
        })
    }
}

/// Milliseconds since `t`.
fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests;
