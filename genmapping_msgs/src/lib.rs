//! ROS 2 message types used by the GenMapping node, as serde structs whose fields follow the
//! `.msg` definitions in order, so that CDR (de)serialization is byte-exact with rclcpp/rclpy.
//!
//! One module per ROS package (`sensor_msgs::Image` is `sensor_msgs/msg/Image`). The
//! package's own messages (`msg/*.msg` in this folder, ROS package `genmapping_msgs`) live in
//! [`genmapping`], so that paths read `genmapping_msgs::genmapping::MapElement`.
//! [`cdr`] encodes and decodes whole serialized messages (encapsulation header included), as
//! they travel over DDS and sit in rosbag2 files.
//!
//! ```
//! use genmapping_msgs::{RosMessage, cdr, std_msgs::Header};
//!
//! let header = Header { frame_id: "map".into(), ..Default::default() };
//! let bytes = cdr::encode(&header)?;
//! assert_eq!(&bytes[..4], &cdr::CDR_LE_HEADER);
//! assert_eq!(cdr::decode::<Header>(&bytes)?, header);
//! assert_eq!(Header::TYPE_NAME, "std_msgs/msg/Header");
//! # Ok::<(), cdr::CdrError>(())
//! ```

#![warn(missing_docs)]

pub mod builtin_interfaces;
pub mod cdr;
pub mod diagnostic_msgs;
pub mod genmapping;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod tf2_msgs;
pub mod visualization_msgs;

/// A ROS 2 message type: its fully qualified interface name.
pub trait RosMessage {
    /// The ROS 2 type name, e.g. `"sensor_msgs/msg/Image"` (as in rosbag2 metadata).
    const TYPE_NAME: &'static str;

    /// The DDS type name that rmw uses on the wire, e.g. `"sensor_msgs::msg::dds_::Image_"`.
    fn dds_type_name() -> String {
        // Every ROS 2 interface name is `pkg/msg/Name`; rmw maps it to `pkg::msg::dds_::Name_`.
        let mut parts = Self::TYPE_NAME.rsplitn(2, '/');
        let name = parts.next().unwrap_or_default();
        let namespace = parts.next().unwrap_or_default().replace('/', "::");
        format!("{namespace}::dds_::{name}_")
    }
}

/// Implements [`RosMessage`] for a list of `Type => "pkg/msg/Type"` pairs.
macro_rules! ros_message {
    ($($ty:ty => $name:literal),* $(,)?) => {
        $(impl $crate::RosMessage for $ty {
            const TYPE_NAME: &'static str = $name;
        })*
    };
}
pub(crate) use ros_message;

#[cfg(test)]
mod tests {
    use super::RosMessage;

    #[test]
    fn type_names_map_to_dds_names() {
        assert_eq!(
            crate::sensor_msgs::Image::TYPE_NAME,
            "sensor_msgs/msg/Image"
        );
        assert_eq!(
            crate::sensor_msgs::Image::dds_type_name(),
            "sensor_msgs::msg::dds_::Image_"
        );
        assert_eq!(
            crate::genmapping::MapElementArray::dds_type_name(),
            "genmapping_msgs::msg::dds_::MapElementArray_"
        );
    }
}
