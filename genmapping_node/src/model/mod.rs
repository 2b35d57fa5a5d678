//! The GenMapping network (docs/DESIGN.md, Network): the selective-scan kernel and its Burn op,
//! the SS2D / VSS blocks, the ERFNet perspective branch, the OSM prior branch, the whole
//! network with Triple-Enhanced Merging, its configurations, the plain-Rust preparation of its
//! inputs and [`MapModel`], the plain-data face the pipeline calls.

pub mod config;
pub mod conv;
pub mod gather;
pub mod head;
pub mod infer;
pub mod input;
pub mod network;
pub mod perspective;
pub mod prior;
pub mod scan;
pub mod scan_op;
pub mod view;
pub mod vss;

pub use config::NetworkConfig;
pub use infer::{MapModel, Prediction};
pub use input::FrameInputs;
pub use network::GenMapping;

/// What can go wrong building, loading or running the network.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration that does not parse or makes no sense.
    #[error("network config {source_name}: {reason}")]
    Config {
        /// File or built-in name.
        source_name: String,
        /// Why.
        reason: String,
    },
    /// A weights file that cannot be read or does not fit the configuration.
    #[error("weights {source_name}: {reason}")]
    Weights {
        /// File name, or `embedded`.
        source_name: String,
        /// Why.
        reason: String,
    },
    /// Inputs that do not fit the network or the rig.
    #[error("model input: {0}")]
    Input(String),
    /// The selective scan refused its inputs.
    #[error(transparent)]
    Scan(#[from] scan_op::ScanOpError),
    /// IPM refused its inputs.
    #[error(transparent)]
    Ipm(#[from] crate::ipm::IpmError),
    /// Reading a tensor back from the device failed.
    #[error("reading the network output back: {0}")]
    Readback(String),
}
