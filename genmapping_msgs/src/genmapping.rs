//! `genmapping_msgs`: this package's own messages (`msg/*.msg` beside this crate).

use serde::{Deserialize, Serialize};

use crate::geometry_msgs::Point;
use crate::std_msgs::Header;

/// `genmapping_msgs/MapElement`: one vectorized map element (polyline or polygon).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapElement {
    /// `DIVIDER`, `PED_CROSSING` or `BOUNDARY`.
    pub class_id: u8,
    /// Instance id, stable while the element persists.
    pub id: u32,
    /// Detection confidence in [0, 1].
    pub confidence: f32,
    /// Whether the points form a closed polygon.
    pub closed: bool,
    /// Vertices in metres, in the array's frame.
    pub points: Vec<Point>,
}

impl MapElement {
    /// Class: lane divider.
    pub const DIVIDER: u8 = 1;
    /// Class: pedestrian crossing.
    pub const PED_CROSSING: u8 = 2;
    /// Class: road boundary (curb).
    pub const BOUNDARY: u8 = 3;
}

/// `genmapping_msgs/MapElementArray`: all map elements of one frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapElementArray {
    /// Stamp of the synced images and the frame of the points.
    pub header: Header,
    /// The elements.
    pub elements: Vec<MapElement>,
}

/// `genmapping_msgs/Timing`: per-stage processing time of one frame, in milliseconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Stamp of the synced images.
    pub header: Header,
    /// Image decoding.
    pub decode_ms: f64,
    /// Inverse Perspective Mapping.
    pub ipm_ms: f64,
    /// Network inference.
    pub model_ms: f64,
    /// Vectorization.
    pub vectorize_ms: f64,
    /// Building and publishing the outputs.
    pub publish_ms: f64,
    /// All stages of the frame.
    pub total_ms: f64,
    /// End-to-end latency from the image stamp.
    pub latency_ms: f64,
}

crate::ros_message!(
    MapElement => "genmapping_msgs/msg/MapElement",
    MapElementArray => "genmapping_msgs/msg/MapElementArray",
    Timing => "genmapping_msgs/msg/Timing",
);
