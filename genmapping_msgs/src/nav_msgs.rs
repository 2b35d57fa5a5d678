//! `nav_msgs`: occupancy grids.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;
use crate::geometry_msgs::Pose;
use crate::std_msgs::Header;

/// `nav_msgs/MapMetaData`: size, resolution and placement of a grid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// Time the map was loaded.
    pub map_load_time: Time,
    /// Cell size in metres.
    pub resolution: f32,
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner in the header's frame.
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`: a 2-D grid of occupancy probabilities.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Stamp and frame of the grid.
    pub header: Header,
    /// Grid geometry.
    pub info: MapMetaData,
    /// Row-major cells, probability in [0, 100], -1 unknown.
    pub data: Vec<i8>,
}

crate::ros_message!(
    MapMetaData => "nav_msgs/msg/MapMetaData",
    OccupancyGrid => "nav_msgs/msg/OccupancyGrid",
);
