//! Synthetic road worlds rendered through real camera rigs, with exact ground truth.
//!
//! A [`World`] (procedural from a seed, or from a Lanelet2 map) holds map elements (the ground
//! truth) and render geometry. A [`Simulator`] drives the ego along its lane and makes one
//! [`SimFrame`] per period: camera images ray cast through a [`Rig`], the BEV ground truth grid
//! and polylines in `base_link`, the ground truth projected into every camera, the pose and a
//! GPS fix. [`DatasetWriter`] and [`Dataset`] store and read frames (format in `FORMAT.md`).

pub mod appearance;
pub mod bag_out;
pub mod corrupt;
pub mod dataset;
pub mod edges;
pub mod gt;
pub mod lanelet2;
pub mod osm_out;
pub mod procedural;
pub mod render;
pub mod traffic;
pub mod world;

pub use appearance::Appearance;
pub use bag_out::SimBagWriter;
pub use corrupt::{Corruption, CorruptionContext, CorruptionKind, Severity};
pub use dataset::{Dataset, DatasetWriter, FORMAT_VERSION, Manifest};
pub use gt::{GT_THICKNESS_CELLS, elements_in_base_link, rasterize_elements};
pub use render::{CameraRender, Conditions, Exposure, PlacedBox, Renderer};
pub use world::{BoxKind, MapElement, World};

use std::path::PathBuf;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::{GeometryError, Rig};
use crate::grid::BevGrid;
use crate::osm::geodesy::{EnuFrame, ego_to_enu};

/// Default frame period, seconds.
pub const DEFAULT_FRAME_PERIOD_S: f64 = 0.5;

/// What went wrong making, writing or reading simulated data (naming the input and reason).
#[derive(Debug, Error)]
pub enum SimError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file's content is not what the dataset format says.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A PNG could not be encoded or decoded.
    #[error("{path}: image: {reason}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A Lanelet2 map could not be used.
    #[error("lanelet2 map {path}: {reason}")]
    Lanelet {
        /// The map file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A rig or calibration problem.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// An argument that cannot be used (name and reason in the text).
    #[error("{0}")]
    BadArgument(String),
    /// Writing the frames as a rosbag2 bag failed.
    #[error(transparent)]
    Bag(#[from] crate::bag::BagError),
}

/// The ego pose in the world `map` frame (ENU).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Heading of `base_link` x, radians CCW from east.
    pub yaw: f64,
}

/// A GPS fix (WGS84) with its simulated error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsFix {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Ellipsoidal height, metres.
    pub alt: f64,
    /// Standard deviation of the horizontal noise added, metres.
    pub sigma_m: f64,
}

/// One camera's image of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraImage {
    /// Camera name (as in the rig).
    pub name: String,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB8 row-major.
    pub rgb: Vec<u8>,
    /// Whether a corruption blacked this image out (CameraCrash / FrameLost).
    pub dropped: bool,
}

/// Everything one simulated frame holds: what a dataset or a bag writer needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// Frame index from 0.
    pub index: usize,
    /// Time since the first frame, seconds.
    pub stamp_s: f64,
    /// Exact ego pose in `map`.
    pub pose: Pose2,
    /// Noisy GPS fix.
    pub gps: GpsFix,
    /// Camera images in rig order.
    pub images: Vec<CameraImage>,
    /// The BEV grid of the ground truth.
    pub grid: BevGrid,
    /// BEV ground truth, class ids 0–3, grid layout.
    pub gt: Vec<u8>,
    /// Map elements in `base_link`, clipped to the grid.
    pub elements: Vec<MapElement>,
    /// The ground truth projected into each camera (class ids, image size), rig order.
    pub perspective_gt: Vec<Vec<u8>>,
    /// Drivable area per cell, grid layout: 1 on asphalt, 0 off it, [`DRIVABLE_UNKNOWN`] where
    /// it is not known; empty when the frame has none (real datasets).
    pub drivable: Vec<u8>,
}

/// A cell of [`SimFrame::drivable`] whose drivability is not known.
pub const DRIVABLE_UNKNOWN: u8 = 255;

impl SimFrame {
    /// The camera images as borrowed views, rig order, every camera present.
    pub fn views(&self) -> Vec<Option<crate::ipm::RgbView<'_>>> {
        self.images
            .iter()
            .map(|img| {
                Some(crate::ipm::RgbView {
                    width: img.width,
                    height: img.height,
                    data: &img.rgb,
                })
            })
            .collect()
    }
}

/// Standard deviation of the simulated GPS noise, metres.
pub const GPS_SIGMA_M: f64 = 0.5;

/// Makes frames of one world through one rig.
#[derive(Debug, Clone)]
pub struct Simulator {
    world: World,
    renderer: Renderer,
    grid: BevGrid,
    period: f64,
    seed: u64,
    corruption: Option<Corruption>,
    sun: [f64; 3],
    appearance: Appearance,
    yaw_jitter: f64,
}

impl Simulator {
    /// A simulator of `world` through `rig` (at the image sizes it should render).
    pub fn new(
        world: World,
        rig: &Rig,
        grid: BevGrid,
        frame_period_s: f64,
        seed: u64,
        corruption: Option<Corruption>,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a11);
        let az: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let el: f64 = rng.random_range(0.5..1.1);
        Self {
            world,
            renderer: Renderer::new(rig),
            grid,
            period: frame_period_s,
            seed,
            corruption,
            sun: [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()],
            appearance: Appearance::PLAIN,
            yaw_jitter: 0.0,
        }
    }

    /// The same simulator with the ego turned off its route's heading by a seeded offset
    /// drawn per frame, uniform in ±`max_rad`.
    ///
    /// Training data for real roads: the route always runs along the lane, so without it
    /// every road in the grid runs up the grid, and a network learns that lines are vertical
    /// at fixed offsets rather than what paint and curbs look like. Turned off its heading,
    /// the cameras see the same world crossing the grid at any angle, as roundabouts,
    /// junctions and lane changes show it on real drives. Frames are independent draws, so
    /// this is for datasets, not for drives replayed as bags.
    pub fn with_yaw_jitter(mut self, max_rad: f64) -> Self {
        self.yaw_jitter = max_rad.abs();
        self
    }

    /// The same simulator rendering with `look` (domain randomisation) instead of the plain
    /// look; a low sun comes with it when the look's light is not overcast.
    pub fn with_appearance(mut self, look: Appearance) -> Self {
        self.appearance = look;
        if look != Appearance::PLAIN {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x5a12);
            let az = self.sun[1].atan2(self.sun[0]);
            let el: f64 = rng.random_range(0.2..1.2);
            self.sun = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        }
        self
    }

    /// The drive's look.
    pub fn appearance(&self) -> &Appearance {
        &self.appearance
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The rig rendered through.
    pub fn rig(&self) -> &Rig {
        self.renderer.rig()
    }

    /// The renderer (for rendering single cameras).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// How many frames the ego's route allows.
    pub fn max_frames(&self) -> usize {
        self.world.max_frames(self.period)
    }

    /// The exact ego pose at frame `index`.
    pub fn pose(&self, index: usize) -> Pose2 {
        let (x, y, mut yaw) = self.world.ego_pose_at(index as f64 * self.period);
        if self.yaw_jitter > 0.0 {
            let mut rng =
                ChaCha8Rng::seed_from_u64(self.seed ^ 0x7a3_0000 ^ ((index as u64) << 32));
            yaw += rng.random_range(-self.yaw_jitter..=self.yaw_jitter);
        }
        Pose2 { x, y, yaw }
    }

    /// Ground truth grid and `base_link` elements at frame `index`.
    pub fn ground_truth(&self, index: usize) -> (Vec<u8>, Vec<MapElement>) {
        let p = self.pose(index);
        let els = elements_in_base_link(&self.world.elements, (p.x, p.y, p.yaw), &self.grid, 0.0);
        let gt = rasterize_elements(&els, &self.grid, GT_THICKNESS_CELLS);
        (gt, els)
    }

    /// Drivable area at frame `index`: per grid cell, 1 where its centre is on the road surface
    /// (asphalt, not an island or a sidewalk), else 0. In procedural worlds the road boundary
    /// class is exactly this area's outline, so a network can learn the edge from the regions
    /// on both sides of it.
    pub fn drivable(&self, index: usize) -> Vec<u8> {
        let p = self.pose(index);
        let g = &self.grid;
        let mut out = vec![0u8; g.len()];
        out.par_chunks_mut(g.cols)
            .enumerate()
            .for_each(|(row, line)| {
                for (col, v) in line.iter_mut().enumerate() {
                    let (x, y) = g.cell_center(row, col);
                    let (e, n) = ego_to_enu(x, y, p.yaw);
                    *v = u8::from(self.world.surface_at(p.x + e, p.y + n) == world::Surface::Road);
                }
            });
        out
    }

    /// Exposure of camera `cam` in frame `index` (seeded variation of gain and white balance).
    pub fn exposure(&self, index: usize, cam: usize) -> Exposure {
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.seed ^ ((index as u64) << 20) ^ (cam as u64) ^ 0xE4F0);
        let mut frame_rng = ChaCha8Rng::seed_from_u64(self.seed ^ ((index as u64) << 20));
        let mut frame_gain: f32 = frame_rng.random_range(0.92..1.08);
        let (lo, hi) = self.appearance.frame_gain;
        if hi > lo {
            frame_gain *= frame_rng.random_range(lo..hi);
        }
        Exposure {
            gain: frame_gain * rng.random_range(0.85..1.15),
            white_balance: [
                rng.random_range(0.94..1.06),
                1.0,
                rng.random_range(0.94..1.06),
            ],
        }
    }

    /// Renders frame `index` completely.
    pub fn frame(&self, index: usize) -> SimFrame {
        let t = index as f64 * self.period;
        let pose = self.pose(index);
        let boxes: Vec<PlacedBox> = self
            .world
            .boxes
            .iter()
            .map(|b| PlacedBox::at(b, t))
            .collect();
        let (gt, elements) = self.ground_truth(index);
        let rig = self.renderer.rig();
        let mut images = Vec::with_capacity(rig.cameras.len());
        let mut pv = Vec::with_capacity(rig.cameras.len());
        for (k, cam) in rig.cameras.iter().enumerate() {
            let conditions = Conditions {
                sun: self.sun,
                noise_seed: self.seed ^ ((index as u64) << 8) ^ k as u64,
                appearance: self.appearance,
                body: self.appearance.body_jitter(index),
            };
            let mut r = self.renderer.render_camera(
                &self.world,
                &boxes,
                (pose.x, pose.y, pose.yaw),
                k,
                &conditions,
                self.exposure(index, k),
            );
            let mut dropped = false;
            if let Some(c) = &self.corruption {
                let ctx = CorruptionContext {
                    seed: self.seed,
                    frame: index,
                    camera: k,
                    cameras: rig.cameras.len(),
                };
                dropped = c.drops(&ctx);
                c.apply(&mut r.rgb, r.width, r.height, Some(&r.depth), &ctx);
            }
            images.push(CameraImage {
                name: cam.model.name.clone(),
                width: r.width,
                height: r.height,
                rgb: r.rgb,
                dropped,
            });
            pv.push(self.renderer.perspective_gt(k, &gt, &self.grid));
        }
        SimFrame {
            index,
            stamp_s: t,
            pose,
            gps: self.gps(index, pose),
            images,
            grid: self.grid,
            gt,
            elements,
            perspective_gt: pv,
            drivable: self.drivable(index),
        }
    }

    /// The noisy GPS fix at frame `index`.
    fn gps(&self, index: usize, pose: Pose2) -> GpsFix {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x6905 ^ ((index as u64) << 24));
        let mut normal = || {
            let u1: f64 = rng.random_range(1e-12..1.0);
            let u2: f64 = rng.random_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * GPS_SIGMA_M
        };
        let (e, n) = (pose.x + normal(), pose.y + normal());
        let (lat, lon, alt) =
            EnuFrame::at(self.world.geo_origin).to_geodetic(&Vector3::new(e, n, 0.0));
        GpsFix {
            lat,
            lon,
            alt,
            sigma_m: GPS_SIGMA_M,
        }
    }
}
