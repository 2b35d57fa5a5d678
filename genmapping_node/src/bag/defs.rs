//! The full `ros2msg` definitions and RIHS01 hashes of every type in `genmapping_msgs`, as
//! rosbag2 stores them in MCAP schemas and channel metadata. The texts are the data files in
//! `defs/` (see its README for their origin and licence), embedded at compile time.

/// `(type name, full definition text)`, one per `defs/<pkg>__<Type>.msg`.
const DEFINITIONS: &[(&str, &str)] = &[
    (
        "builtin_interfaces/msg/Duration",
        include_str!("defs/builtin_interfaces__Duration.msg"),
    ),
    (
        "builtin_interfaces/msg/Time",
        include_str!("defs/builtin_interfaces__Time.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        include_str!("defs/diagnostic_msgs__DiagnosticArray.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        include_str!("defs/diagnostic_msgs__DiagnosticStatus.msg"),
    ),
    (
        "diagnostic_msgs/msg/KeyValue",
        include_str!("defs/diagnostic_msgs__KeyValue.msg"),
    ),
    (
        "genmapping_msgs/msg/MapElement",
        include_str!("defs/genmapping_msgs__MapElement.msg"),
    ),
    (
        "genmapping_msgs/msg/MapElementArray",
        include_str!("defs/genmapping_msgs__MapElementArray.msg"),
    ),
    (
        "genmapping_msgs/msg/Timing",
        include_str!("defs/genmapping_msgs__Timing.msg"),
    ),
    (
        "geometry_msgs/msg/Point",
        include_str!("defs/geometry_msgs__Point.msg"),
    ),
    (
        "geometry_msgs/msg/Point32",
        include_str!("defs/geometry_msgs__Point32.msg"),
    ),
    (
        "geometry_msgs/msg/Pose",
        include_str!("defs/geometry_msgs__Pose.msg"),
    ),
    (
        "geometry_msgs/msg/Quaternion",
        include_str!("defs/geometry_msgs__Quaternion.msg"),
    ),
    (
        "geometry_msgs/msg/Transform",
        include_str!("defs/geometry_msgs__Transform.msg"),
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        include_str!("defs/geometry_msgs__TransformStamped.msg"),
    ),
    (
        "geometry_msgs/msg/Vector3",
        include_str!("defs/geometry_msgs__Vector3.msg"),
    ),
    (
        "nav_msgs/msg/MapMetaData",
        include_str!("defs/nav_msgs__MapMetaData.msg"),
    ),
    (
        "nav_msgs/msg/OccupancyGrid",
        include_str!("defs/nav_msgs__OccupancyGrid.msg"),
    ),
    (
        "sensor_msgs/msg/CameraInfo",
        include_str!("defs/sensor_msgs__CameraInfo.msg"),
    ),
    (
        "sensor_msgs/msg/CompressedImage",
        include_str!("defs/sensor_msgs__CompressedImage.msg"),
    ),
    (
        "sensor_msgs/msg/Image",
        include_str!("defs/sensor_msgs__Image.msg"),
    ),
    (
        "sensor_msgs/msg/NavSatFix",
        include_str!("defs/sensor_msgs__NavSatFix.msg"),
    ),
    (
        "sensor_msgs/msg/NavSatStatus",
        include_str!("defs/sensor_msgs__NavSatStatus.msg"),
    ),
    (
        "sensor_msgs/msg/RegionOfInterest",
        include_str!("defs/sensor_msgs__RegionOfInterest.msg"),
    ),
    (
        "std_msgs/msg/ColorRGBA",
        include_str!("defs/std_msgs__ColorRGBA.msg"),
    ),
    (
        "std_msgs/msg/Header",
        include_str!("defs/std_msgs__Header.msg"),
    ),
    (
        "tf2_msgs/msg/TFMessage",
        include_str!("defs/tf2_msgs__TFMessage.msg"),
    ),
    (
        "visualization_msgs/msg/Marker",
        include_str!("defs/visualization_msgs__Marker.msg"),
    ),
    (
        "visualization_msgs/msg/MarkerArray",
        include_str!("defs/visualization_msgs__MarkerArray.msg"),
    ),
    (
        "visualization_msgs/msg/MeshFile",
        include_str!("defs/visualization_msgs__MeshFile.msg"),
    ),
    (
        "visualization_msgs/msg/UVCoordinate",
        include_str!("defs/visualization_msgs__UVCoordinate.msg"),
    ),
];

/// `<pkg/msg/Type>\t<RIHS01_...>` lines.
const HASHES: &str = include_str!("defs/rihs01.tsv");

/// The full rosbag2 message definition of `type_name` (`pkg/msg/Type`): its own fields, then
/// each dependency after a line of 80 `=` and `MSG: pkg/Type`. `None` for unknown types.
pub fn message_definition(type_name: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(name, _)| *name == type_name)
        .map(|(_, text)| *text)
}

/// The RIHS01 type description hash of `type_name`, e.g. `RIHS01_b106…`. `None` if unknown.
pub fn type_description_hash(type_name: &str) -> Option<&'static str> {
    HASHES.lines().find_map(|line| {
        let (name, hash) = line.split_once('\t')?;
        (name == type_name).then_some(hash.trim())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping_msgs::RosMessage;

    #[test]
    fn every_data_file_is_listed_and_hashed() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/bag/defs");
        let mut on_disk = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let name = entry.unwrap().file_name().into_string().unwrap();
            if let Some(stem) = name.strip_suffix(".msg") {
                on_disk += 1;
                let (pkg, ty) = stem.split_once("__").unwrap();
                let type_name = format!("{pkg}/msg/{ty}");
                assert!(
                    message_definition(&type_name).is_some(),
                    "{name} not listed"
                );
                assert!(
                    type_description_hash(&type_name).is_some_and(|h| h.starts_with("RIHS01_")),
                    "{type_name} has no hash"
                );
            }
        }
        assert_eq!(on_disk, DEFINITIONS.len());
    }

    #[test]
    fn definitions_carry_their_dependencies() {
        let image = message_definition(genmapping_msgs::sensor_msgs::Image::TYPE_NAME).unwrap();
        assert!(image.starts_with("std_msgs/Header header\n"));
        let sep = format!("{}\nMSG: std_msgs/Header\n", "=".repeat(80));
        assert!(image.contains(&sep));
        assert!(image.contains("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
        let own = message_definition(genmapping_msgs::genmapping::MapElementArray::TYPE_NAME);
        assert!(
            own.unwrap()
                .contains("MSG: genmapping_msgs/MapElement\nuint8 DIVIDER=1\n")
        );
        assert_eq!(
            type_description_hash("builtin_interfaces/msg/Time"),
            Some("RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197")
        );
        assert_eq!(message_definition("nope/msg/Nope"), None);
    }
}
