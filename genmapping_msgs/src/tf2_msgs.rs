//! `tf2_msgs`: the message of `/tf` and `/tf_static`.

use serde::{Deserialize, Serialize};

use crate::geometry_msgs::TransformStamped;

/// `tf2_msgs/TFMessage`: a batch of transforms.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

crate::ros_message!(TFMessage => "tf2_msgs/msg/TFMessage");
