//! The GenMapping network (DESIGN.md "The network"). So far: the selective-scan kernel and its
//! Burn op, the SS2D / VSS blocks of the principal branch, the ERFNet perspective branch and
//! the OSM prior branch.

pub mod perspective;
pub mod prior;
pub mod scan;
pub mod scan_op;
pub mod vss;
