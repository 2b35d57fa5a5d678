//! The one error type of the bag module: every variant names the file it is about.

use std::path::PathBuf;

use genmapping_msgs::cdr::CdrError;

/// What can go wrong reading or writing a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The operating system refused a file operation.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The path is neither a bag directory nor a `.mcap` / `.db3` file.
    #[error("{path}: not a rosbag2 bag ({reason})")]
    NotABag {
        /// The path given.
        path: PathBuf,
        /// Why it was not recognized.
        reason: String,
    },
    /// `metadata.yaml` does not parse or lacks what rosbag2 requires.
    #[error("{path}: bad metadata.yaml: {reason}")]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An MCAP file is corrupt or truncated at a byte offset.
    #[error("{path}: MCAP corrupt at byte {offset}: {reason}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// Byte offset of the record (or the position) where the fault was found.
        offset: u64,
        /// What is wrong there.
        reason: String,
    },
    /// A sqlite3 storage file could not be opened or its tables read.
    #[error("{path}: sqlite3: {reason}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// The sqlite error or the missing table.
        reason: String,
    },
    /// A sqlite3 storage file is corrupt at a row of the `messages` table.
    #[error("{path}: sqlite3 corrupt at messages row {row}: {reason}")]
    SqliteRow {
        /// The `.db3` file.
        path: PathBuf,
        /// The `messages.id` of the row, or for a scan fault the id after which it occurred.
        row: i64,
        /// The sqlite error or the bad value.
        reason: String,
    },
    /// A message payload did not decode as the topic's type.
    #[error("{path}: topic {topic}, message at {log_time_ns} ns: {source}")]
    Decode {
        /// The storage file the message came from.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's log time.
        log_time_ns: u64,
        /// The CDR error.
        source: CdrError,
    },
    /// A typed read or write asked for a type other than the topic's.
    #[error("topic {topic} has type {actual}, not {requested}")]
    TypeMismatch {
        /// The topic.
        topic: String,
        /// The topic's type in the bag.
        actual: String,
        /// The type asked for.
        requested: String,
    },
    /// A topic that the bag does not have.
    #[error("{path}: no topic {topic}")]
    NoSuchTopic {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
    },
    /// The writer was given something it cannot write.
    #[error("{path}: {reason}")]
    Write {
        /// The bag being written.
        path: PathBuf,
        /// Why the call was refused or failed.
        reason: String,
    },
}

impl BagError {
    /// An [`BagError::Io`] for `path`.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
