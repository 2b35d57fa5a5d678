//! Inverse Perspective Mapping: look-up tables from a rig to the BEV plane.
