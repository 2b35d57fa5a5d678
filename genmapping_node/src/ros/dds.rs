//! The DDS participant: domain from `ROS_DOMAIN_ID` (ros2-client's `Context::new` ignores it),
//! bound to the interfaces of the `dds.interfaces` parameter, and the QoS profiles of the
//! node's topics (docs/DESIGN.md, Topics and parameters).

use std::net::IpAddr;
use std::time::Duration;

use ros2_client::dds::rustdds::{
    DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, Topic, TopicKind, policy,
};
use ros2_client::{
    Context, MessageTypeName, Name, NodeName, QosProfile,
    qos::{Durability, History, Reliability, WhenFull},
};
use thiserror::Error;

/// Largest domain id ROS 2 allows (ports of higher ids collide on the default port mapping).
pub const MAX_DOMAIN_ID: u16 = 232;

/// Why the participant could not be made.
#[derive(Debug, Error)]
pub enum DdsError {
    /// `ROS_DOMAIN_ID` is not a number in 0..=232.
    #[error("ROS_DOMAIN_ID={0:?} is not a domain id (0 to {MAX_DOMAIN_ID})")]
    DomainId(String),
    /// An interface of `dds.interfaces` does not exist or has no address.
    #[error("dds.interfaces: no interface {name:?} with an IP address (present: {present})")]
    Interface {
        /// The name asked for.
        name: String,
        /// The interfaces that exist, comma separated.
        present: String,
    },
    /// RustDDS refused to create the participant.
    #[error("cannot create the DDS participant: {0}")]
    Participant(String),
}

/// The domain id from the value of `ROS_DOMAIN_ID` (unset or empty: 0, as rcl does).
pub fn domain_id(env: Option<&str>) -> Result<u16, DdsError> {
    match env.map(str::trim) {
        None | Some("") => Ok(0),
        Some(s) => s
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= MAX_DOMAIN_ID)
            .ok_or_else(|| DdsError::DomainId(s.to_string())),
    }
}

/// The IP addresses of the named interfaces.
pub fn interface_addresses(names: &[String]) -> Result<Vec<IpAddr>, DdsError> {
    let all = netdev::get_interfaces();
    let mut out = Vec::new();
    for name in names {
        let iface = all.iter().find(|i| &i.name == name);
        let addrs: Vec<IpAddr> = iface
            .map(|i| {
                i.ipv4
                    .iter()
                    .map(|n| IpAddr::V4(n.addr()))
                    .chain(i.ipv6.iter().map(|n| IpAddr::V6(n.addr())))
                    .collect()
            })
            .unwrap_or_default();
        if addrs.is_empty() {
            return Err(DdsError::Interface {
                name: name.clone(),
                present: all
                    .iter()
                    .map(|i| i.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        out.extend(addrs);
    }
    Ok(out)
}

/// A ROS 2 context on `domain`, bound to `interfaces` (empty: all).
pub fn context(domain: u16, interfaces: &[String]) -> Result<Context, DdsError> {
    let mut builder = DomainParticipantBuilder::new(domain);
    if !interfaces.is_empty() {
        builder = builder.with_only_networks(interface_addresses(interfaces)?);
    }
    let participant = builder
        .build()
        .map_err(|e| DdsError::Participant(e.to_string()))?;
    Context::from_domain_participant(participant).map_err(|e| DdsError::Participant(e.to_string()))
}

/// Samples a keep-all topic's writers and readers hold at most.
const KEEP_ALL_MAX_SAMPLES: i32 = 1000;

/// The topic `name` of `type_name` with `qos`, its writers and readers holding at most the
/// history depth of samples.
///
/// A RustDDS writer keeps every sample no matched reader has acknowledged, up to 8192 of them
/// unless the QoS sets resource limits (and ros2-client's `QosProfile` cannot): a map layer
/// nobody subscribes to kept its last 8192 grids, and the node grew by its output rate, about
/// 0.7 MB a frame, until it held gigabytes. The limits go on the topic, whose QoS the writers
/// and readers made on it start from.
pub fn create_topic(
    context: &Context,
    node: &NodeName,
    name: &Name,
    type_name: MessageTypeName,
    qos: &QosProfile,
) -> Result<Topic, String> {
    let depth = match qos.history {
        History::KeepLast { depth } => i32::try_from(depth.max(1)).unwrap_or(i32::MAX),
        History::KeepAll => KEEP_ALL_MAX_SAMPLES,
    };
    let limits = QosPolicyBuilder::new()
        .resource_limits(policy::ResourceLimits {
            max_samples: depth,
            max_instances: 1,
            max_samples_per_instance: depth,
        })
        .build();
    let policies = QosPolicies::from(qos).modify_by(&limits);
    context
        .domain_participant()
        .create_topic(
            name.to_dds_name("rt", node, ""),
            type_name.dds_msg_type(),
            &policies,
            TopicKind::NoKey,
        )
        .map_err(|e| e.to_string())
}

/// Sensor inputs: best effort, keep last 5.
pub fn sensor_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// `/tf_static`: reliable, transient local (late joiners get the rig), keep last 1 per writer.
pub fn tf_static_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// `/tf` as tf2 publishes it: reliable, volatile, keep last 100.
pub fn tf_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

/// The maps: reliable, transient local, depth 1, so volatile and latched subscribers match.
///
/// A full send window waits at most 50 ms: a slow subscriber must not stall the worker.
pub fn map_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(50)),
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// `/diagnostics`: reliable, volatile, keep last 10 (as diagnostic_updater publishes).
pub fn diagnostics_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// The ros2-client type name of a ROS type name `pkg/msg/Type`.
pub fn type_name(ros_type: &str) -> MessageTypeName {
    let mut parts = ros_type.split('/');
    let pkg = parts.next().unwrap_or_default();
    let name = parts.next_back().unwrap_or_default();
    MessageTypeName::new(pkg, name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping_msgs::RosMessage;
    use genmapping_msgs::sensor_msgs::Image;

    #[test]
    fn domain_id_follows_rcl() {
        assert_eq!(domain_id(None).unwrap(), 0);
        assert_eq!(domain_id(Some("")).unwrap(), 0);
        assert_eq!(domain_id(Some(" 42 ")).unwrap(), 42);
        assert!(domain_id(Some("233")).is_err());
        assert!(domain_id(Some("x")).is_err());
        assert!(domain_id(Some("-1")).is_err());
    }

    #[test]
    fn loopback_has_an_address_and_unknown_interfaces_are_named() {
        let lo = interface_addresses(&["lo".to_string()]).unwrap();
        assert!(lo.iter().any(|a| a.is_loopback()));
        let e = interface_addresses(&["no-such-if0".to_string()]).unwrap_err();
        assert!(e.to_string().contains("no-such-if0") && e.to_string().contains("lo"));
    }

    #[test]
    fn type_names_are_split_for_ros2_client() {
        let t = type_name(Image::TYPE_NAME);
        assert_eq!(t.dds_msg_type(), Image::dds_type_name());
    }
}
