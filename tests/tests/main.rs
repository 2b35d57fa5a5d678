//! The cross-process tests, one harness: each module is one peer's or one concern's tests.
//! One binary rather than one per file because every test binary links the whole library
//! statically. `bag_fuzz` and `fuzz_corpora` keep binaries of their own: they install a
//! process-wide panic hook that would count the panics of tests running beside them. So does
//! `dds_memory`, whose clean-up window a test running beside it can delay.

mod bag_faults;
mod bag_mcap_python;
mod bag_nuscenes;
mod bag_reads_rosbags;
mod bag_rosbags_reads_ours;
mod bag_sim;
mod docs_layout;
mod launch_install;
mod msgs_fields;
mod msgs_package;
mod msgs_wire;
mod node_cyclone;
mod node_e2e;
mod node_faults;
mod node_osm;
mod node_package;
mod node_params;
mod node_recalibration;
mod real_chance;
