//! Camera models, rigs and rigid transforms (SE(3) with nalgebra).

mod camera;
pub mod polyline;
mod rig;

pub use camera::{CameraModel, Distortion};
pub use rig::{Rig, RigCamera, isometry_from_transform, transform_from_isometry};

use thiserror::Error;

/// A calibration or rig description that cannot be used, naming the camera or file.
#[derive(Debug, Error)]
pub enum GeometryError {
    /// The intrinsics (K, P, size, binning, ROI) are unusable.
    #[error("camera {camera}: {reason}")]
    Intrinsics {
        /// Camera name.
        camera: String,
        /// What is wrong.
        reason: String,
    },
    /// The distortion model or its coefficients are unusable.
    #[error("camera {camera}: {reason}")]
    Distortion {
        /// Camera name.
        camera: String,
        /// What is wrong.
        reason: String,
    },
    /// The camera's pose is unusable (non-finite, zero quaternion).
    #[error("camera {camera}: pose {reason}")]
    Pose {
        /// Camera name.
        camera: String,
        /// What is wrong.
        reason: String,
    },
    /// A rig file could not be read or parsed.
    #[error("rig file {path}: {reason}")]
    RigFile {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}
