//! `std_msgs`: headers and colours.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;

/// `std_msgs/Header`: stamp and coordinate frame of a message.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame the data is expressed in.
    pub frame_id: String,
}

/// `std_msgs/ColorRGBA`: a colour with alpha, each channel in [0, 1].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha (0 is fully transparent).
    pub a: f32,
}

crate::ros_message!(
    Header => "std_msgs/msg/Header",
    ColorRGBA => "std_msgs/msg/ColorRGBA",
);
