//! Real datasets in: nuScenes and Argoverse 2 scenes converted into the dataset format
//! (version 2, `sim/FORMAT.md`) and, optionally, into rosbag2 bags of the topics a vehicle
//! records, with their map ground truth.
//!
//! Every converter reads its source into [`RealFrame`]s of one [`RealScene`]; [`RealWriter`]
//! stores them. Ground truth follows the synthetic conventions: the node's grid, lines 5 cells
//! thick, priority boundary > ped_crossing > divider, [`GT_UNLABELLED`] for cells the source
//! does not label, and the classes the source labels named in the manifest.

pub mod argoverse2;
pub mod bag_out;
pub mod contour;
pub mod nuscenes;
pub mod openlane;
pub mod writer;

use std::path::PathBuf;

use nalgebra::Isometry3;
use thiserror::Error;

pub use writer::{RealWriter, node_params_yaml};

use crate::classes::ElementClass;
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::osm::LatLon;
pub use crate::sim::dataset::{GT_UNLABELLED, Provenance};
use crate::sim::{GpsFix, MapElement, Pose2};

/// What stops a conversion, naming the input and the reason.
#[derive(Debug, Error)]
pub enum RealError {
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file is there but its content is not what the source format says.
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Something the conversion needs is absent (a table, a file, a record).
    #[error("{0}")]
    Missing(String),
    /// A scene or log asked for by name is not in the source.
    #[error("no scene {name:?} in {source_name}; scenes there: {known}")]
    UnknownScene {
        /// The name asked for.
        name: String,
        /// The source searched (tables folder, log folder).
        source_name: String,
        /// Some of the names that exist.
        known: String,
    },
    /// An argument that cannot be used.
    #[error("{0}")]
    BadArgument(String),
    /// Writing the dataset failed.
    #[error(transparent)]
    Dataset(#[from] crate::sim::SimError),
    /// Writing the bag failed.
    #[error(transparent)]
    Bag(#[from] crate::bag::BagError),
    /// A calibration that cannot be used.
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
}

impl RealError {
    /// A format error of `path`.
    pub fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }
}

/// One camera image of a real frame, as the source stores it.
#[derive(Debug, Clone, PartialEq)]
pub struct RealImage {
    /// Camera name, as in the rig (`CAM_FRONT`, `ring_front_center`).
    pub camera: String,
    /// Capture stamp, nanoseconds since the Unix epoch.
    pub stamp_ns: i64,
    /// The JPEG file's bytes, never re-encoded.
    pub jpeg: Vec<u8>,
    /// Width from the JPEG header, pixels.
    pub width: u32,
    /// Height from the JPEG header, pixels.
    pub height: u32,
}

/// One key frame of a real scene: what the dataset and the bag store of it.
#[derive(Debug, Clone)]
pub struct RealFrame {
    /// Frame index from 0 within the scene.
    pub index: usize,
    /// Reference stamp: the newest camera stamp of the frame (the node's synchroniser gives a
    /// camera set that stamp), nanoseconds.
    pub stamp_ns: i64,
    /// Ego pose at `stamp_ns` in the scene's `map` frame (ENU at the scene's geodetic origin).
    pub pose: Pose2,
    /// GPS fix at `stamp_ns` (the pose through the geodetic origin; `sigma_m` 0: exact).
    pub gps: GpsFix,
    /// The cameras in `base_link` at `stamp_ns`: each mounting composed with the ego motion
    /// between its exposure and the reference stamp. Rig order = `images` order.
    pub rig: Rig,
    /// The cameras as mounted on the vehicle (the calibration; `/tf_static` and `camera_info`).
    pub mounted: Rig,
    /// `map → base_link` at each camera's stamp and at `stamp_ns`, sorted by stamp, 3-D.
    pub ego_poses: Vec<(i64, Isometry3<f64>)>,
    /// One image per rig camera, rig order.
    pub images: Vec<RealImage>,
    /// BEV ground truth in the scene's grid: class ids 0–3, [`GT_UNLABELLED`] where the source
    /// labels nothing.
    pub gt: Vec<u8>,
    /// Drivable area in the scene's grid (1, 0, [`crate::sim::DRIVABLE_UNKNOWN`]), when the
    /// source has it as a raster; empty otherwise.
    pub drivable: Vec<u8>,
    /// Ground-truth polylines in `base_link` at `stamp_ns`, clipped to the grid.
    pub elements: Vec<MapElement>,
}

/// What a converted scene is, for the manifest and the bag.
#[derive(Debug, Clone)]
pub struct RealScene {
    /// Where it comes from and its licence.
    pub provenance: Provenance,
    /// Rig name for the manifest (`nuscenes`, `argoverse2`).
    pub rig_name: String,
    /// Geodetic origin of the scene's `map` frame.
    pub geo_origin: LatLon,
    /// Classes the ground truth labels.
    pub labelled: Vec<ElementClass>,
    /// The grid of the ground truth (the node's default).
    pub grid: BevGrid,
}

/// `map → base_link` as a planar pose (x, y, yaw of the x axis, counter-clockwise from east).
pub fn pose2_of(iso: &Isometry3<f64>) -> Pose2 {
    let x_axis = iso.rotation * nalgebra::Vector3::x();
    Pose2 {
        x: iso.translation.x,
        y: iso.translation.y,
        yaw: x_axis.y.atan2(x_axis.x),
    }
}

/// The GPS fix of an ENU position in the frame at `origin` (exact: `sigma_m` 0).
pub fn gps_of(origin: LatLon, pose: &Pose2) -> GpsFix {
    let enu = crate::osm::geodesy::EnuFrame::at(origin);
    let (lat, lon, alt) = enu.to_geodetic(&nalgebra::Vector3::new(pose.x, pose.y, 0.0));
    GpsFix {
        lat,
        lon,
        alt,
        sigma_m: 0.0,
    }
}

/// Width and height of a JPEG from its header, or why it is not one.
pub fn jpeg_size(bytes: &[u8]) -> Result<(u32, u32), String> {
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return Err("not a JPEG file (no start-of-image marker)".into());
    }
    // A decoder panic on a crafted header must be an error naming the file, not a crash.
    std::panic::catch_unwind(|| {
        let mut dec = jpeg_decoder::Decoder::new(std::io::Cursor::new(bytes));
        dec.read_info().map_err(|e| format!("JPEG header: {e}"))?;
        let info = dec
            .info()
            .ok_or_else(|| "JPEG header without a frame".to_string())?;
        Ok((u32::from(info.width), u32::from(info.height)))
    })
    .unwrap_or_else(|_| Err("the JPEG decoder panicked on this header".into()))
}

/// The ground truth of one frame from map elements in the `map` frame: the elements seen from
/// `pose`, clipped to `grid`, and their raster (5 cells thick, the synthetic conventions).
pub fn frame_ground_truth(
    world: &[MapElement],
    pose: &Pose2,
    grid: &BevGrid,
) -> (Vec<u8>, Vec<MapElement>) {
    let elements = crate::sim::elements_in_base_link(world, (pose.x, pose.y, pose.yaw), grid, 0.0);
    let gt = crate::sim::rasterize_elements(&elements, grid, crate::sim::GT_THICKNESS_CELLS);
    (gt, elements)
}
