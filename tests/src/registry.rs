//! Every message type of `genmapping_msgs`, with type-erased checks against fixtures.

use std::fmt::Debug;

use genmapping_msgs::{
    RosMessage, builtin_interfaces, cdr, diagnostic_msgs, genmapping, geometry_msgs, nav_msgs,
    sensor_msgs, std_msgs, tf2_msgs, visualization_msgs,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::schema::{self, Shape};

/// Checks one fixture: `(json, cdr_le, cdr_be)` to a description of the first mismatch.
pub type WireCheck = fn(json: &str, cdr_le: &[u8], cdr_be: &[u8]) -> Result<(), String>;

/// One message type, its name and its checks.
pub struct MessageEntry {
    /// ROS 2 type name, e.g. `sensor_msgs/msg/Image`.
    pub type_name: &'static str,
    /// Checks a fixture both ways: JSON → value → encode = `cdr_le`; decode `cdr_le` and
    /// `cdr_be` = value.
    pub check_wire: WireCheck,
    /// The shape of the value in a JSON fixture.
    pub shape_of_json: fn(json: &str) -> Result<Shape, String>,
    /// Decodes bytes into this type, only to tell success from failure.
    pub decodes: fn(bytes: &[u8]) -> bool,
}

impl MessageEntry {
    /// The fixture file stem, `sensor_msgs__Image`.
    pub fn stem(&self) -> String {
        let mut parts = self.type_name.split('/');
        let package = parts.next().unwrap_or_default();
        let name = parts.next_back().unwrap_or_default();
        format!("{package}__{name}")
    }

    /// The ROS package, `sensor_msgs`.
    pub fn package(&self) -> &'static str {
        self.type_name.split('/').next().unwrap_or_default()
    }

    /// The message name, `Image`.
    pub fn name(&self) -> &'static str {
        self.type_name.rsplit('/').next().unwrap_or_default()
    }
}

/// Where two byte strings first differ, for readable failures.
fn first_difference(a: &[u8], b: &[u8]) -> String {
    let at = a
        .iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .unwrap_or(a.len().min(b.len()));
    let window = |s: &[u8]| format!("{:02x?}", &s[at.min(s.len())..(at + 8).min(s.len())]);
    format!(
        "lengths {} vs {}, first difference at byte {at}: {} vs {}",
        a.len(),
        b.len(),
        window(a),
        window(b)
    )
}

fn check_wire<T>(json: &str, cdr_le: &[u8], cdr_be: &[u8]) -> Result<(), String>
where
    T: RosMessage + Serialize + DeserializeOwned + PartialEq + Debug,
{
    let name = T::TYPE_NAME;
    let value: T = serde_json::from_str(json).map_err(|e| format!("{name}: JSON: {e}"))?;
    let encoded = cdr::encode(&value).map_err(|e| format!("{name}: encode: {e}"))?;
    if encoded != cdr_le {
        return Err(format!(
            "{name}: our encoding differs from rosbags': {}",
            first_difference(&encoded, cdr_le)
        ));
    }
    for (label, bytes) in [("CDR_LE", cdr_le), ("CDR_BE", cdr_be)] {
        let decoded: T = cdr::decode(bytes).map_err(|e| format!("{name}: decode {label}: {e}"))?;
        if decoded != value {
            return Err(format!(
                "{name}: {label} decodes to\n{decoded:?}\nnot the JSON value\n{value:?}"
            ));
        }
    }
    Ok(())
}

fn shape_of_json<T: RosMessage + Serialize + DeserializeOwned>(
    json: &str,
) -> Result<Shape, String> {
    let value: T =
        serde_json::from_str(json).map_err(|e| format!("{}: JSON: {e}", T::TYPE_NAME))?;
    schema::describe(&value).map_err(|e| format!("{}: {e}", T::TYPE_NAME))
}

fn decodes<T: DeserializeOwned>(bytes: &[u8]) -> bool {
    cdr::decode::<T>(bytes).is_ok()
}

fn entry<T>() -> MessageEntry
where
    T: RosMessage + Serialize + DeserializeOwned + PartialEq + Debug,
{
    MessageEntry {
        type_name: T::TYPE_NAME,
        check_wire: check_wire::<T>,
        shape_of_json: shape_of_json::<T>,
        decodes: decodes::<T>,
    }
}

/// All message types the crate implements.
pub fn all_messages() -> Vec<MessageEntry> {
    vec![
        entry::<builtin_interfaces::Time>(),
        entry::<builtin_interfaces::Duration>(),
        entry::<std_msgs::Header>(),
        entry::<std_msgs::ColorRGBA>(),
        entry::<sensor_msgs::RegionOfInterest>(),
        entry::<sensor_msgs::CameraInfo>(),
        entry::<sensor_msgs::Image>(),
        entry::<sensor_msgs::CompressedImage>(),
        entry::<sensor_msgs::NavSatStatus>(),
        entry::<sensor_msgs::NavSatFix>(),
        entry::<geometry_msgs::Point>(),
        entry::<geometry_msgs::Point32>(),
        entry::<geometry_msgs::Vector3>(),
        entry::<geometry_msgs::Quaternion>(),
        entry::<geometry_msgs::Pose>(),
        entry::<geometry_msgs::Transform>(),
        entry::<geometry_msgs::TransformStamped>(),
        entry::<tf2_msgs::TFMessage>(),
        entry::<nav_msgs::MapMetaData>(),
        entry::<nav_msgs::OccupancyGrid>(),
        entry::<visualization_msgs::UVCoordinate>(),
        entry::<visualization_msgs::MeshFile>(),
        entry::<visualization_msgs::Marker>(),
        entry::<visualization_msgs::MarkerArray>(),
        entry::<diagnostic_msgs::KeyValue>(),
        entry::<diagnostic_msgs::DiagnosticStatus>(),
        entry::<diagnostic_msgs::DiagnosticArray>(),
        entry::<genmapping::MapElement>(),
        entry::<genmapping::MapElementArray>(),
        entry::<genmapping::Timing>(),
    ]
}
