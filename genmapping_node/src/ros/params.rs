//! The node's parameters on ros2-client: declared with their startup values, validated on
//! `ros2 param set` with the same rules as at startup, and the changes handed to the node.

use std::sync::{Arc, Mutex};

use ros2_client::{NodeOptions, ParameterValue};

use crate::frontend::worker::lock;
use crate::params::{NodeParams, ParamValue};

/// Our value as ros2-client's.
pub fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::ByteArray(b) => ParameterValue::ByteArray(b.clone()),
        ParamValue::BoolArray(b) => ParameterValue::BooleanArray(b.clone()),
        ParamValue::IntegerArray(i) => ParameterValue::IntegerArray(i.clone()),
        ParamValue::DoubleArray(d) => ParameterValue::DoubleArray(d.clone()),
        ParamValue::StringArray(s) => ParameterValue::StringArray(s.clone()),
    }
}

/// ros2-client's value as ours (`None` for NotSet).
pub fn from_ros(v: &ParameterValue) -> Option<ParamValue> {
    Some(match v {
        ParameterValue::NotSet => return None,
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::ByteArray(b) => ParamValue::ByteArray(b.clone()),
        ParameterValue::BooleanArray(b) => ParamValue::BoolArray(b.clone()),
        ParameterValue::IntegerArray(i) => ParamValue::IntegerArray(i.clone()),
        ParameterValue::DoubleArray(d) => ParamValue::DoubleArray(d.clone()),
        ParameterValue::StringArray(s) => ParamValue::StringArray(s.clone()),
    })
}

/// Parameters whose change takes effect while running; the others need a restart.
pub const LIVE_PARAMS: [&str; 6] = [
    "sync.slop",
    "sync.camera_timeout",
    "heading.min_course_distance",
    "ipm.decode_pixels_per_cell",
    "publish.debug_ipm",
    "publish.debug_osm_prior",
];

/// Checks `key := value` against the current configuration.
pub fn check(
    current: &NodeParams,
    key: &str,
    value: &ParameterValue,
) -> Result<NodeParams, String> {
    if key == "use_sim_time" {
        // ros2-client owns use_sim_time; it must stay a bool.
        return match value {
            ParameterValue::Boolean(b) => Ok(NodeParams {
                use_sim_time: *b,
                ..current.clone()
            }),
            _ => Err("use_sim_time must be a bool".into()),
        };
    }
    let v = from_ros(value).ok_or_else(|| format!("parameter `{key}` cannot be unset"))?;
    current.with_value(key, v).map_err(|e| e.to_string())
}

/// The shared configuration and a change counter the node polls.
#[derive(Debug, Clone)]
pub struct LiveParams {
    /// The configuration in force.
    pub current: Arc<Mutex<NodeParams>>,
    /// Keys changed since the node last looked (by `ros2 param set`).
    pub changed: Arc<Mutex<Vec<String>>>,
}

impl LiveParams {
    /// Shared state around the startup configuration.
    pub fn new(params: NodeParams) -> Self {
        Self {
            current: Arc::new(Mutex::new(params)),
            changed: Arc::new(Mutex::new(Vec::new())),
        }
    }

    /// Keys changed since the last call.
    pub fn take_changes(&self) -> Vec<String> {
        std::mem::take(&mut *lock(&self.changed))
    }
}

/// Node options declaring every parameter at its startup value, with validation and change
/// tracking wired to `live`.
pub fn node_options(live: &LiveParams) -> NodeOptions {
    let startup = lock(&live.current).clone();
    let mut opts = NodeOptions::new()
        .enable_rosout(true)
        .start_parameter_services(true);
    for (k, v) in startup.to_values() {
        opts = opts.declare_parameter(&k, to_ros(&v));
    }
    let validate = Arc::clone(&live.current);
    let apply = live.clone();
    opts.parameter_validator(Box::new(move |name, value| {
        check(&lock(&validate), name, value).map(|_| ())
    }))
    .parameter_set_action(Box::new(move |name, value| {
        let mut cur = lock(&apply.current);
        let next = check(&cur, name, value)?;
        if *cur != next {
            *cur = next;
            lock(&apply.changed).push(name.to_string());
        }
        Ok(())
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_type_round_trips() {
        for v in [
            ParamValue::Bool(true),
            ParamValue::Integer(-3),
            ParamValue::Double(0.5),
            ParamValue::String("x".into()),
            ParamValue::ByteArray(vec![1]),
            ParamValue::BoolArray(vec![false]),
            ParamValue::IntegerArray(vec![1, 2]),
            ParamValue::DoubleArray(vec![1.5]),
            ParamValue::StringArray(vec!["lo".into()]),
        ] {
            assert_eq!(from_ros(&to_ros(&v)), Some(v));
        }
        assert_eq!(from_ros(&ParameterValue::NotSet), None);
    }

    #[test]
    fn sets_are_checked_like_the_params_file() {
        let p = NodeParams::default();
        let ok = check(&p, "sync.slop", &ParameterValue::Double(0.2)).unwrap();
        assert_eq!(ok.sync.slop, 0.2);
        let e = check(&p, "sync.slop", &ParameterValue::Double(-1.0)).unwrap_err();
        assert!(e.contains("sync.slop"), "{e}");
        assert!(check(&p, "sync.slope", &ParameterValue::Double(1.0)).is_err());
        assert!(check(&p, "use_sim_time", &ParameterValue::Integer(1)).is_err());
        assert!(
            check(&p, "use_sim_time", &ParameterValue::Boolean(true))
                .unwrap()
                .use_sim_time
        );
    }
}
