//! One serialized message as every storage reader yields it.

use std::path::Path;
use std::sync::Arc;

use serde::de::DeserializeOwned;

use super::BagError;

/// One serialized message as stored: CDR bytes with their encapsulation header.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    /// Topic name.
    pub topic: Arc<str>,
    /// Receive (log) time, ns since the epoch: what rosbag2 orders and plays by.
    pub log_time_ns: u64,
    /// Publish time, ns since the epoch (the log time for storage that does not keep it).
    pub publish_time_ns: u64,
    /// The serialized message.
    pub data: Vec<u8>,
    /// The storage file it came from.
    pub(crate) file: Arc<Path>,
}

impl RawMessage {
    /// The storage file this message was read from.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Decodes the payload as `T` (CDR, either byte order).
    pub fn decode<T: DeserializeOwned>(&self) -> Result<T, BagError> {
        genmapping_msgs::cdr::decode(&self.data).map_err(|source| BagError::Decode {
            path: self.file.to_path_buf(),
            topic: self.topic.to_string(),
            log_time_ns: self.log_time_ns,
            source,
        })
    }
}
