//! `sensor_msgs`: camera images, calibration and GNSS fixes.

use serde::{Deserialize, Serialize};

use crate::std_msgs::Header;

/// `sensor_msgs/RegionOfInterest`: a sub-window of the full-resolution image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost pixel of the ROI.
    pub x_offset: u32,
    /// Topmost pixel of the ROI.
    pub y_offset: u32,
    /// ROI height; 0 (with width 0) means the full image.
    pub height: u32,
    /// ROI width; 0 (with height 0) means the full image.
    pub width: u32,
    /// Whether the ROI should be computed from a rectified image.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`: intrinsic calibration of a camera.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Calibrated image height in pixels.
    pub height: u32,
    /// Calibrated image width in pixels.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial` or `equidistant`.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic camera matrix, row-major 3×3.
    pub k: [f64; 9],
    /// Rectification matrix, row-major 3×3.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3×4.
    pub p: [f64; 12],
    /// Horizontal binning factor (0 and 1 both mean none).
    pub binning_x: u32,
    /// Vertical binning factor (0 and 1 both mean none).
    pub binning_y: u32,
    /// Region of interest of the full image actually sent.
    pub roi: RegionOfInterest,
}
