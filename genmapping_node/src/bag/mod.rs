//! rosbag2 bags: reading MCAP and sqlite3 (`.db3`) storage, writing MCAP bags as
//! `ros2 bag record` (Jazzy, metadata version 9) does.
//!
//! A bag path is a rosbag2 directory (`metadata.yaml` plus the storage files it lists) or a bare
//! `.mcap` / `.db3` file. [`Bag::open`] lists the topics; [`Bag::messages`] yields the raw CDR
//! payloads in log-time order, and [`Bag::typed`] decodes one topic with
//! [`genmapping_msgs::cdr::decode`].
//!
//! Faults in the file contents never panic: a corrupt or truncated storage file makes the
//! message iterator yield every message it could read before the fault, then one
//! [`BagError`] naming the file and the byte offset (MCAP) or the row (sqlite3), then end.
//! In MCAP the unit of trust is a chunk (it carries the CRC): a damaged chunk is dropped whole
//! and reported at its offset, after every message of the chunks before it.
//!
//! [`BagWriter`] writes `<dir>/metadata.yaml` and `<dir>/<dir name>_0.mcap`, first into
//! `<dir>.partial` and renamed into place by [`BagWriter::finish`] (see [`BagWriter`] for what
//! an interrupted writer leaves).

mod defs;
mod error;
mod mcap_read;
mod metadata;
mod qos;
mod raw;
mod reader;
mod sqlite_read;
mod writer;

pub use defs::{message_definition, type_description_hash};
pub use error::BagError;
pub use metadata::{
    BagMetadata, FileInformation, Nanoseconds, NanosecondsSinceEpoch, TopicMetadata,
    TopicWithMessageCount,
};
pub use qos::{Durability, History, Liveliness, Qos, QosDuration, Reliability};
pub use raw::RawMessage;
pub use reader::{Bag, Messages, StorageKind, TopicInfo, TypedMessage, TypedMessages};
pub use writer::{BagWriter, ChunkCompression, RawTopic, Topic, WriterOptions};
