//! Node and tool parameters: typed config, ROS 2 params files and `--ros-args`.
