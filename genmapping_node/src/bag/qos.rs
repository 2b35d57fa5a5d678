//! Offered QoS profiles as rosbag2 stores them (metadata version 9: policy names as lowercase
//! strings; older bags store the rmw enum integers, which are read too).

use serde::{Deserialize, Serialize};

/// A duration of a QoS policy (deadline, lifespan, lease), as rosbag2 writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosDuration {
    /// Whole seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl QosDuration {
    /// `RMW_DURATION_INFINITE` as rosbag2 writes it: i64::MAX nanoseconds split into sec/nsec.
    pub const INFINITE: Self = Self {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

/// Defines a QoS policy enum that serializes as rosbag2 v9's lowercase names and also reads the
/// integer values of rmw (metadata version ≤ 8), mapping anything else to `Unknown`.
macro_rules! policy {
    ($(#[$doc:meta])* $name:ident { $($(#[$vdoc:meta])* $variant:ident = $int:literal, $text:literal;)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vdoc])* $variant,)*
        }

        impl $name {
            /// The name rosbag2 writes (`rmw_qos_*_policy_to_str`).
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$variant => $text,)* }
            }

            fn from_int(value: i64) -> Self {
                match value { $($int => Self::$variant,)* _ => Self::Unknown }
            }

            fn from_name(value: &str) -> Self {
                let lower = value.to_ascii_lowercase();
                match lower.as_str() { $($text => Self::$variant,)* _ => Self::Unknown }
            }
        }

        impl Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                #[derive(Deserialize)]
                #[serde(untagged)]
                enum IntOrName {
                    Int(i64),
                    Name(String),
                }
                Ok(match IntOrName::deserialize(d)? {
                    IntOrName::Int(i) => Self::from_int(i),
                    IntOrName::Name(n) => Self::from_name(&n),
                })
            }
        }
    };
}

policy! {
    /// History policy.
    History {
        /// Use the rmw default.
        SystemDefault = 0, "system_default";
        /// Keep the last `depth` samples.
        KeepLast = 1, "keep_last";
        /// Keep all samples.
        KeepAll = 2, "keep_all";
        /// Not known (what the graph reports for a remote publisher).
        Unknown = 3, "unknown";
    }
}

policy! {
    /// Reliability policy.
    Reliability {
        /// Use the rmw default.
        SystemDefault = 0, "system_default";
        /// Resend until acknowledged.
        Reliable = 1, "reliable";
        /// Send once.
        BestEffort = 2, "best_effort";
        /// Not known.
        Unknown = 3, "unknown";
        /// Match the majority of endpoints.
        BestAvailable = 4, "best_available";
    }
}

policy! {
    /// Durability policy.
    Durability {
        /// Use the rmw default.
        SystemDefault = 0, "system_default";
        /// Late joiners get the last samples ("latched").
        TransientLocal = 1, "transient_local";
        /// Only live samples.
        Volatile = 2, "volatile";
        /// Not known.
        Unknown = 3, "unknown";
        /// Match the majority of endpoints.
        BestAvailable = 4, "best_available";
    }
}

policy! {
    /// Liveliness policy.
    Liveliness {
        /// Use the rmw default.
        SystemDefault = 0, "system_default";
        /// Asserted by the middleware.
        Automatic = 1, "automatic";
        /// Deprecated manual-by-node.
        ManualByNode = 2, "manual_by_node";
        /// Asserted by the publisher per topic.
        ManualByTopic = 3, "manual_by_topic";
        /// Not known.
        Unknown = 4, "unknown";
        /// Match the majority of endpoints.
        BestAvailable = 5, "best_available";
    }
}

/// One offered QoS profile of a topic's publisher, with rosbag2's field names and order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Qos {
    /// History policy.
    pub history: History,
    /// History depth.
    pub depth: u64,
    /// Reliability policy.
    pub reliability: Reliability,
    /// Durability policy.
    pub durability: Durability,
    /// Deadline.
    pub deadline: QosDuration,
    /// Lifespan.
    pub lifespan: QosDuration,
    /// Liveliness policy.
    pub liveliness: Liveliness,
    /// Liveliness lease duration.
    pub liveliness_lease_duration: QosDuration,
    /// Whether ROS namespace conventions are bypassed.
    pub avoid_ros_namespace_conventions: bool,
}

impl Qos {
    /// An offered profile as `ros2 bag record` stores it for a publisher with the given
    /// reliability and durability: the graph does not report history or depth of remote
    /// publishers, so rosbag2 writes `unknown` and 0; durations are infinite.
    pub const fn recorded(reliability: Reliability, durability: Durability) -> Self {
        Self {
            history: History::Unknown,
            depth: 0,
            reliability,
            durability,
            deadline: QosDuration::INFINITE,
            lifespan: QosDuration::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: QosDuration::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// Reliable and volatile: the default for recorded topics.
    pub const RELIABLE_VOLATILE: Self = Self::recorded(Reliability::Reliable, Durability::Volatile);

    /// Reliable and transient local: `/tf_static` and latched map outputs.
    pub const LATCHED: Self = Self::recorded(Reliability::Reliable, Durability::TransientLocal);

    /// Best effort and volatile: sensor streams.
    pub const SENSOR: Self = Self::recorded(Reliability::BestEffort, Durability::Volatile);

    /// The profile a topic gets unless told otherwise: [`Qos::LATCHED`] for `/tf_static`,
    /// [`Qos::RELIABLE_VOLATILE`] for everything else.
    pub fn default_for_topic(topic: &str) -> Self {
        if topic == "/tf_static" {
            Self::LATCHED
        } else {
            Self::RELIABLE_VOLATILE
        }
    }

    /// The YAML text that rosbag2 stores in MCAP channel metadata (`offered_qos_profiles`).
    pub fn profiles_to_yaml(profiles: &[Qos]) -> String {
        if profiles.is_empty() {
            // rosbag2 writes an empty sequence as the flow form.
            return "[]".to_owned();
        }
        // Serializing plain structs of strings, ints and bools cannot fail.
        serde_yaml::to_string(profiles)
            .map(|s| s.trim_end().to_owned())
            .unwrap_or_default()
    }

    /// Parses offered profiles from YAML text (either version's encoding); empty text is none.
    pub fn profiles_from_yaml(text: &str) -> Result<Vec<Qos>, String> {
        if text.trim().is_empty() {
            return Ok(Vec::new());
        }
        serde_yaml::from_str::<Option<Vec<Qos>>>(text)
            .map(Option::unwrap_or_default)
            .map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_round_trips_with_v9_names() {
        let text = Qos::profiles_to_yaml(&[Qos::LATCHED]);
        assert!(text.starts_with("- history: unknown\n  depth: 0\n  reliability: reliable\n"));
        assert!(text.contains("durability: transient_local"));
        assert!(text.contains("deadline:\n    sec: 9223372036\n    nsec: 854775807"));
        assert_eq!(Qos::profiles_from_yaml(&text).unwrap(), vec![Qos::LATCHED]);
        assert_eq!(Qos::profiles_to_yaml(&[]), "[]");
        assert_eq!(Qos::profiles_from_yaml("[]").unwrap(), vec![]);
        assert_eq!(Qos::profiles_from_yaml("").unwrap(), vec![]);
    }

    #[test]
    fn v8_integer_enums_are_read() {
        let v8 = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  \
                  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n  \
                  liveliness_lease_duration: {sec: 0, nsec: 0}\n  \
                  avoid_ros_namespace_conventions: false\n";
        let q = Qos::profiles_from_yaml(v8).unwrap();
        assert_eq!(q[0].history, History::Unknown);
        assert_eq!(q[0].reliability, Reliability::Reliable);
        assert_eq!(q[0].durability, Durability::Volatile);
        assert_eq!(q[0].liveliness, Liveliness::Automatic);
        assert_eq!(Qos::default_for_topic("/tf_static"), Qos::LATCHED);
        assert_eq!(Qos::default_for_topic("/tf"), Qos::RELIABLE_VOLATILE);
    }
}
