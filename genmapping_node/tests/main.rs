//! The crate's integration tests, one harness: each module is one concern's tests (the
//! module map in docs/DESIGN.md, Conventions). One binary rather than one per file because every
//! test binary links the whole library statically: nineteen of them filled the CI disk.

mod common;

mod argoverse2;
mod cli_osm;
mod cli_sim_bag;
mod floor;
mod hostile;
mod nuscenes;
mod openlane;
mod osm;
mod osm_tiles;
mod real_roads;
mod replay;
mod sim_cli;
mod sim_dataset;
mod sim_gt;
mod sim_lanelet2;
mod sim_render;
mod sim_variety;
mod train;
