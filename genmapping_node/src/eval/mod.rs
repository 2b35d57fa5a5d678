//! Evaluation: semantic IoU (HDMapNet convention) and Chamfer-distance AP of vector maps
//! (MapTR convention), as NOTES.md states them.

mod metrics;

pub use metrics::{
    AP_THRESHOLDS_M, ApEvaluator, ApReport, CLASS_NAMES, IouAccumulator, IouReport,
    chamfer_distance, resample,
};
