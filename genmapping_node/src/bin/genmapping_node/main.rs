//! `genmapping_node`: the ROS 2 node (docs/DESIGN.md, Topics and parameters).
//!
//! ```sh
//! genmapping_node --ros-args --params-file params/genmapping.yaml -p dds.interfaces:=[lo]
//! ```

use std::process::ExitCode;

fn main() -> ExitCode {
    genmapping::ros::launch::main_with(std::env::args())
}
