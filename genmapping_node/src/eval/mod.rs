//! Evaluation: semantic IoU (HDMapNet convention) and Chamfer-distance AP of vector maps (MapTR
//! convention), as docs/DESIGN.md states them (Facts for contributors), and the evaluation of a
//! model over a dataset.

pub mod metrics;
pub mod run;

pub use metrics::{
    AP_THRESHOLDS_M, ApEvaluator, ApReport, IouAccumulator, IouReport, Latency, score_cell,
};
pub use run::{EvalError, EvalOptions, EvalReport, evaluate, generalization_ratio};
