//! `genmapping_node`: the ROS 2 node (DESIGN.md "Interfaces of the node").
//!
//! ```sh
//! genmapping_node --ros-args --params-file params/genmapping.yaml -p dds.interfaces:=[lo]
//! ```

use std::process::ExitCode;

fn main() -> ExitCode {
    genmapping::ros::launch::main_with(std::env::args())
}
