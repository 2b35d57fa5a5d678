//! `metadata.yaml` of a rosbag2 bag directory (read: versions 1–9; written: version 9).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use super::error::BagError;
use super::qos::Qos;

/// The file's single top-level key.
#[derive(Debug, Serialize, Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagMetadata,
}

/// Nanoseconds of a duration, as `{nanoseconds: N}`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Nanoseconds {
    /// The duration in nanoseconds.
    pub nanoseconds: u64,
}

/// A point in time, as `{nanoseconds_since_epoch: N}`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NanosecondsSinceEpoch {
    /// Nanoseconds since the Unix epoch.
    pub nanoseconds_since_epoch: u64,
}

/// The contents of `metadata.yaml`, with rosbag2's field names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagMetadata {
    /// Metadata format version (9 for Jazzy).
    pub version: u32,
    /// Storage plugin: `mcap` or `sqlite3`.
    pub storage_identifier: String,
    /// Time from the first to the last message.
    #[serde(default)]
    pub duration: Nanoseconds,
    /// Log time of the first message.
    #[serde(default)]
    pub starting_time: NanosecondsSinceEpoch,
    /// Messages in the whole bag.
    #[serde(default)]
    pub message_count: u64,
    /// Every topic and its message count.
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicWithMessageCount>,
    /// rosbag2-level compression format (`""`, `zstd`).
    #[serde(default)]
    pub compression_format: String,
    /// rosbag2-level compression mode (`""`, `FILE`, `MESSAGE`).
    #[serde(default)]
    pub compression_mode: String,
    /// Storage files, relative to the bag directory, in order.
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    /// Per-file statistics (version ≥ 5).
    #[serde(default)]
    pub files: Vec<FileInformation>,
    /// User key/value pairs (version ≥ 6); rosbag2 writes `~` when there are none.
    #[serde(default)]
    pub custom_data: Option<BTreeMap<String, String>>,
    /// ROS distribution that wrote the bag (version ≥ 8).
    #[serde(default)]
    pub ros_distro: String,
}

/// A topic and its message count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicWithMessageCount {
    /// The topic.
    pub topic_metadata: TopicMetadata,
    /// Messages on it.
    pub message_count: u64,
}

/// A topic's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    /// Topic name.
    pub name: String,
    /// ROS type, `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// `cdr`.
    pub serialization_format: String,
    /// Offered QoS profiles: a YAML list (version 9) or a YAML string of one (versions 4–8).
    #[serde(default, deserialize_with = "qos_list_or_string")]
    pub offered_qos_profiles: Vec<Qos>,
    /// RIHS01 type hash, or empty (version ≥ 8).
    #[serde(default)]
    pub type_description_hash: String,
}

/// One storage file's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInformation {
    /// The file, relative to the bag directory.
    pub path: String,
    /// Log time of its first message.
    pub starting_time: NanosecondsSinceEpoch,
    /// Time from its first to its last message.
    pub duration: Nanoseconds,
    /// Messages in it.
    pub message_count: u64,
}

/// Accepts the v9 list, the older YAML-in-a-string form, and junk (as no profiles, logged):
/// QoS is informational for readers, so a bad profile must not make a bag unreadable.
fn qos_list_or_string<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Qos>, D::Error> {
    let value = serde_yaml::Value::deserialize(d)?;
    let parsed = match &value {
        serde_yaml::Value::Null => Ok(Vec::new()),
        serde_yaml::Value::String(s) => Qos::profiles_from_yaml(s),
        other => serde_yaml::from_value::<Vec<Qos>>(other.clone()).map_err(|e| e.to_string()),
    };
    Ok(parsed.unwrap_or_else(|reason| {
        tracing::warn!("ignoring unreadable offered_qos_profiles: {reason}");
        Vec::new()
    }))
}

impl BagMetadata {
    /// Reads and parses `path` (a `metadata.yaml`).
    pub fn read(path: &Path) -> Result<Self, BagError> {
        let text = crate::files::read_text(path).map_err(|e| BagError::io(path, e))?;
        Self::parse(&text).map_err(|reason| BagError::Metadata {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses the text of a `metadata.yaml`.
    pub fn parse(text: &str) -> Result<Self, String> {
        serde_yaml::from_str::<MetadataFile>(text)
            .map(|f| f.rosbag2_bagfile_information)
            .map_err(|e| e.to_string())
    }

    /// The YAML text of a `metadata.yaml` holding this metadata.
    pub fn to_yaml(&self) -> String {
        let file = MetadataFile {
            rosbag2_bagfile_information: self.clone(),
        };
        // Plain structs, maps and strings: serialization cannot fail.
        serde_yaml::to_string(&file).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of a Jazzy `ros2 bag record -s mcap` metadata.yaml, abridged.
    const JAZZY: &str = r#"
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1500000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
      message_count: 3
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - b_0.mcap
  files:
    - path: b_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 1500000000
      message_count: 3
  custom_data: ~
  ros_distro: jazzy
"#;

    #[test]
    fn jazzy_metadata_parses_and_round_trips() {
        let m = BagMetadata::parse(JAZZY).unwrap();
        assert_eq!(m.version, 9);
        assert_eq!(
            m.topics_with_message_count[0]
                .topic_metadata
                .offered_qos_profiles,
            vec![Qos::RELIABLE_VOLATILE]
        );
        assert_eq!(m.files[0].message_count, 3);
        assert_eq!(BagMetadata::parse(&m.to_yaml()).unwrap(), m);
    }

    #[test]
    fn v8_string_qos_and_missing_fields_are_read() {
        let text = "rosbag2_bagfile_information:\n  version: 4\n  storage_identifier: sqlite3\n  \
                    topics_with_message_count:\n    - topic_metadata:\n        name: /a\n        \
                    type: std_msgs/msg/Header\n        serialization_format: cdr\n        \
                    offered_qos_profiles: \"- history: 1\\n  depth: 5\\n  reliability: 2\\n  \
                    durability: 2\\n  deadline: {sec: 0, nsec: 0}\\n  lifespan: {sec: 0, nsec: 0}\\n  \
                    liveliness: 1\\n  liveliness_lease_duration: {sec: 0, nsec: 0}\\n  \
                    avoid_ros_namespace_conventions: false\"\n      message_count: 2\n";
        let m = BagMetadata::parse(text).unwrap();
        let q = &m.topics_with_message_count[0]
            .topic_metadata
            .offered_qos_profiles;
        assert_eq!(q[0].depth, 5);
        assert_eq!(q[0].reliability, crate::bag::Reliability::BestEffort);
        assert!(m.files.is_empty());
    }
}
