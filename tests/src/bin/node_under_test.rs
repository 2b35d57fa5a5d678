//! The node as the cross-process tests run it: the very start-up function of the shipped
//! `genmapping_node` binary, built in this package so its tests can name the executable
//! (`CARGO_BIN_EXE_node_under_test`; Cargo gives no path to another package's binaries).

use std::process::ExitCode;

fn main() -> ExitCode {
    genmapping::ros::launch::main_with(std::env::args())
}
