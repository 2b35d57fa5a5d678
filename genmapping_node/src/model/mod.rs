//! The GenMapping network (DESIGN.md "The network"). So far: the selective-scan kernel and its
//! Burn op, and the SS2D / VSS blocks of the principal branch.

pub mod scan;
pub mod scan_op;
pub mod vss;
