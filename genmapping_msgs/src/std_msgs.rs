//! `std_msgs`: headers and colours.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;

/// `std_msgs/Header`: stamp and coordinate frame of a message.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame the data is expressed in.
    pub frame_id: String,
}
