//! The GenMapping network (DESIGN.md "The network"). So far: the selective-scan kernel and its
//! Burn op.

pub mod scan;
pub mod scan_op;
