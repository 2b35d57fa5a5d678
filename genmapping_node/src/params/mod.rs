//! Node and tool parameters: typed config, ROS 2 params files and `--ros-args`.
//!
//! The flow at node start: [`parse_args`] splits argv, [`RosArgs::identity`] gives the node's
//! name and namespace, [`RosArgs::node_params`] loads params files then `-p` overrides into a
//! validated [`NodeParams`], and [`RosArgs::resolver`] resolves topic names with the remaps.
//! [`NodeParams::descriptors`] is what the node declares with ros2-client.

pub mod file;
pub mod names;
pub mod node;
pub mod ros_args;
pub mod value;

pub use file::{ParamsFile, ParamsFileError, ParamsSection, node_pattern_matches};
pub use names::{NameError, NameProblem, NameResolver, NodeIdentity, expand_name};
pub use node::{
    ConfigError, DdsParams, FrameParams, GridParams, HeadingParams, ImageTransport, IpmParams,
    LimitParams, ModelConfig, ModelParams, NODE_NAME, NodeParams, OsmParams, ParamDescriptor,
    ParamError, PublishParams, SyncParams, TopicParams,
};
pub use ros_args::{
    LoadError, LogLevel, LogLevelRule, ParamOverride, ParamOverrides, ParamSource, ParsedArgs,
    Remap, RemapRule, RosArgs, RosArgsError, parse_args,
};
pub use value::{ParamType, ParamValue, ValueError};

#[cfg(test)]
mod tests;
