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

/// `sensor_msgs/Image`: an uncompressed image.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Number of rows.
    pub height: u32,
    /// Number of columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `mono8`, ...).
    pub encoding: String,
    /// Whether multi-byte pixel values are big-endian.
    pub is_bigendian: u8,
    /// Length of one row in bytes.
    pub step: u32,
    /// Pixel data, `step * height` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/CompressedImage`: a JPEG or PNG encoded image.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Compression format (`jpeg`, `png`, or `<enc>; jpeg compressed <enc>`).
    pub format: String,
    /// The compressed image bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/NavSatStatus`: GNSS fix status and the satellite services used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NavSatStatus {
    /// One of the `STATUS_*` constants.
    pub status: i8,
    /// Bit set of the `SERVICE_*` constants.
    pub service: u16,
}

impl NavSatStatus {
    /// Status not known (Jazzy and later).
    pub const STATUS_UNKNOWN: i8 = -2;
    /// Unable to fix position.
    pub const STATUS_NO_FIX: i8 = -1;
    /// Unaugmented fix.
    pub const STATUS_FIX: i8 = 0;
    /// Fix with satellite-based augmentation.
    pub const STATUS_SBAS_FIX: i8 = 1;
    /// Fix with ground-based augmentation.
    pub const STATUS_GBAS_FIX: i8 = 2;
    /// Service not known.
    pub const SERVICE_UNKNOWN: u16 = 0;
    /// GPS.
    pub const SERVICE_GPS: u16 = 1;
    /// GLONASS.
    pub const SERVICE_GLONASS: u16 = 2;
    /// BeiDou (COMPASS).
    pub const SERVICE_COMPASS: u16 = 4;
    /// Galileo.
    pub const SERVICE_GALILEO: u16 = 8;
}

/// `sensor_msgs/NavSatFix`: a GNSS position fix (WGS84).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavSatFix {
    /// Time of the fix and the antenna's frame.
    pub header: Header,
    /// Fix status.
    pub status: NavSatStatus,
    /// Latitude in degrees, positive north.
    pub latitude: f64,
    /// Longitude in degrees, positive east.
    pub longitude: f64,
    /// Altitude in metres above the WGS84 ellipsoid.
    pub altitude: f64,
    /// Position covariance in m² (ENU), row-major 3×3.
    pub position_covariance: [f64; 9],
    /// One of the `COVARIANCE_TYPE_*` constants.
    pub position_covariance_type: u8,
}

impl NavSatFix {
    /// Covariance not known.
    pub const COVARIANCE_TYPE_UNKNOWN: u8 = 0;
    /// Covariance approximated (e.g. from DOP).
    pub const COVARIANCE_TYPE_APPROXIMATED: u8 = 1;
    /// Only the diagonal is known.
    pub const COVARIANCE_TYPE_DIAGONAL_KNOWN: u8 = 2;
    /// The full matrix is known.
    pub const COVARIANCE_TYPE_KNOWN: u8 = 3;
}

crate::ros_message!(
    RegionOfInterest => "sensor_msgs/msg/RegionOfInterest",
    CameraInfo => "sensor_msgs/msg/CameraInfo",
    Image => "sensor_msgs/msg/Image",
    CompressedImage => "sensor_msgs/msg/CompressedImage",
    NavSatStatus => "sensor_msgs/msg/NavSatStatus",
    NavSatFix => "sensor_msgs/msg/NavSatFix",
);
