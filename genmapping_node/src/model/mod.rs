//! The GenMapping network. So far: the selective-scan kernel of its Mamba blocks.

pub mod scan;
