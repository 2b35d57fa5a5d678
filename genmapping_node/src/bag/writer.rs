//! Writing a rosbag2 bag directory as `ros2 bag record -s mcap` (Jazzy) does.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use genmapping_msgs::RosMessage;
use serde::Serialize;

use super::defs;
use super::error::BagError;
use super::metadata::{
    BagMetadata, FileInformation, Nanoseconds, NanosecondsSinceEpoch, TopicMetadata,
    TopicWithMessageCount,
};
use super::qos::Qos;

/// Compression of MCAP chunks (the storage plugin's, not rosbag2's file/message compression).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Chunks stored uncompressed.
    None,
    /// zstd: what the MCAP storage plugin writes when no storage preset is given.
    Zstd,
    /// lz4 frames.
    Lz4,
}

/// How the writer lays out its MCAP file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// Target uncompressed chunk size in bytes; `None` writes messages unchunked.
    pub chunk_size: Option<u64>,
}

impl Default for WriterOptions {
    /// The MCAP storage plugin's defaults (`mcap::McapWriterOptions`): zstd chunks of 768 KiB.
    fn default() -> Self {
        Self {
            compression: ChunkCompression::Zstd,
            chunk_size: Some(768 * 1024),
        }
    }
}

/// A topic added with [`BagWriter::add_topic`], writable with messages of type `T`.
#[derive(Debug)]
pub struct Topic<T> {
    raw: RawTopic,
    _type: PhantomData<fn(&T)>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    /// The untyped handle, for [`BagWriter::write_raw`].
    pub fn raw(&self) -> RawTopic {
        self.raw
    }
}

/// A topic added to a [`BagWriter`], for already serialized messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawTopic {
    index: usize,
}

#[derive(Debug)]
struct WriterTopic {
    name: String,
    type_name: String,
    qos: Qos,
    hash: String,
    channel_id: u16,
    count: u64,
}

/// Writes `<dir>/metadata.yaml` and `<dir>/<dir name>_0.mcap`, the layout of
/// `ros2 bag record -s mcap -o <dir>` (metadata version 9): a schema `pkg/msg/Type` with
/// encoding `ros2msg` and the full definition per type, channels with message encoding `cdr`
/// and metadata `offered_qos_profiles` and `topic_type_hash`.
///
/// Everything is written into `<dir>.partial/` first; [`BagWriter::finish`] completes the MCAP
/// summary, writes `metadata.yaml` and renames the directory to `<dir>`. So `<dir>` exists only
/// as a complete bag. What an unfinished writer leaves:
///
/// - dropped without `finish` (an error path, a panic that unwinds): `<dir>.partial/` holds a
///   complete, readable bag (MCAP summary and `metadata.yaml` written), never renamed, so that
///   nothing mistakes it for a finished recording;
/// - killed (no destructor runs): `<dir>.partial/<dir name>_0.mcap` without summary, footer or
///   `metadata.yaml`, holding every chunk flushed so far. [`super::Bag::open`] on that directory
///   (or the file) reads those messages, then reports where the file ends.
pub struct BagWriter {
    dir: PathBuf,
    partial: PathBuf,
    file_name: String,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<WriterTopic>,
    schemas: HashMap<String, u16>,
    time_range: Option<(u64, u64)>,
    custom_data: std::collections::BTreeMap<String, String>,
}

impl BagWriter {
    /// Starts a bag at `dir` (which must not exist yet) with the default [`WriterOptions`].
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::create_with(dir, WriterOptions::default())
    }

    /// Starts a bag at `dir` (which must not exist yet) with the given options.
    pub fn create_with(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        let refuse = |reason: String| BagError::Write {
            path: dir.clone(),
            reason,
        };
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| refuse("the bag path has no UTF-8 final component".to_owned()))?
            .to_owned();
        // Like `ros2 bag record`, never write into or over an existing recording.
        if dir.exists() {
            return Err(refuse("already exists".to_owned()));
        }
        let partial = dir.with_file_name(format!("{name}.partial"));
        if partial.exists() {
            return Err(refuse(format!(
                "{} exists (an unfinished earlier write?): remove or rename it first",
                partial.display()
            )));
        }
        std::fs::create_dir_all(&partial).map_err(|e| BagError::io(&partial, e))?;
        let file_name = format!("{name}_0.mcap");
        let file_path = partial.join(&file_name);
        let file = File::create_new(&file_path).map_err(|e| BagError::io(&file_path, e))?;
        let compression = match options.compression {
            ChunkCompression::None => None,
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("genmapping bag writer ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .use_chunks(options.chunk_size.is_some())
            .chunk_size(options.chunk_size)
            .create(BufWriter::new(file))
            .map_err(|e| BagError::Write {
                path: file_path.clone(),
                reason: e.to_string(),
            })?;
        tracing::debug!("writing bag {} via {}", dir.display(), partial.display());
        Ok(Self {
            dir,
            partial,
            file_name,
            mcap: Some(mcap),
            topics: Vec::new(),
            schemas: HashMap::new(),
            time_range: None,
            custom_data: std::collections::BTreeMap::new(),
        })
    }

    /// Records `key: value` in `metadata.yaml`'s `custom_data` (rosbag2's free-form map).
    pub fn set_custom_data(&mut self, key: &str, value: &str) {
        self.custom_data.insert(key.to_owned(), value.to_owned());
    }

    /// The final bag directory (which exists once [`BagWriter::finish`] returned).
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The directory being written until [`BagWriter::finish`]: `<dir>.partial`.
    pub fn partial_path(&self) -> &Path {
        &self.partial
    }

    fn file_path(&self) -> PathBuf {
        self.partial.join(&self.file_name)
    }

    fn mcap_err(&self, e: impl std::fmt::Display) -> BagError {
        BagError::Write {
            path: self.file_path(),
            reason: e.to_string(),
        }
    }

    /// Adds a topic of message type `T` with the offered QoS to record for it.
    pub fn add_topic<T: RosMessage>(&mut self, name: &str, qos: Qos) -> Result<Topic<T>, BagError> {
        let raw = self.add_topic_raw(name, T::TYPE_NAME, qos, None)?;
        Ok(Topic {
            raw,
            _type: PhantomData,
        })
    }

    /// Adds a topic of any type. `definition` is the full ros2msg text for the schema; `None`
    /// takes the embedded one of a `genmapping_msgs` type (an error for other types).
    pub fn add_topic_raw(
        &mut self,
        name: &str,
        type_name: &str,
        qos: Qos,
        definition: Option<&str>,
    ) -> Result<RawTopic, BagError> {
        if self.topics.iter().any(|t| t.name == name) {
            return Err(BagError::Write {
                path: self.dir.clone(),
                reason: format!("topic {name} added twice"),
            });
        }
        let definition = definition
            .or_else(|| defs::message_definition(type_name))
            .ok_or_else(|| BagError::Write {
                path: self.dir.clone(),
                reason: format!("no message definition for {type_name}: pass one"),
            })?;
        // An unknown hash is written as "", which rosbag2 accepts.
        let hash = defs::type_description_hash(type_name)
            .unwrap_or_default()
            .to_owned();
        let mcap = self.mcap.as_mut().ok_or_else(|| BagError::Write {
            path: self.dir.clone(),
            reason: "writer already finished".to_owned(),
        })?;
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let id = mcap.add_schema(type_name, "ros2msg", definition.as_bytes());
                let id = id.map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(type_name.to_owned(), id);
                id
            }
        };
        let metadata = BTreeMap::from([
            (
                "offered_qos_profiles".to_owned(),
                Qos::profiles_to_yaml(&[qos]),
            ),
            ("topic_type_hash".to_owned(), hash.clone()),
        ]);
        let mcap = self.mcap.as_mut().ok_or_else(|| BagError::Write {
            path: self.dir.clone(),
            reason: "writer already finished".to_owned(),
        })?;
        let channel_id = mcap
            .add_channel(schema_id, name, "cdr", &metadata)
            .map_err(|e| BagError::Write {
                path: self.partial.join(&self.file_name),
                reason: e.to_string(),
            })?;
        self.topics.push(WriterTopic {
            name: name.to_owned(),
            type_name: type_name.to_owned(),
            qos,
            hash,
            channel_id,
            count: 0,
        });
        Ok(RawTopic {
            index: self.topics.len() - 1,
        })
    }

    /// Serializes `msg` (CDR little endian) and writes it with log and publish time `stamp_ns`.
    pub fn write<T: Serialize>(
        &mut self,
        topic: &Topic<T>,
        stamp_ns: u64,
        msg: &T,
    ) -> Result<(), BagError> {
        let bytes = genmapping_msgs::cdr::encode(msg).map_err(|e| BagError::Write {
            path: self.dir.clone(),
            reason: format!("encoding a message: {e}"),
        })?;
        self.write_raw(topic.raw, stamp_ns, stamp_ns, &bytes)
    }

    /// Writes an already serialized message (encapsulation header included).
    pub fn write_raw(
        &mut self,
        topic: RawTopic,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let file_path = self.file_path();
        let Some(entry) = self.topics.get_mut(topic.index) else {
            return Err(BagError::Write {
                path: self.dir.clone(),
                reason: "topic handle of another writer".to_owned(),
            });
        };
        let mcap = self.mcap.as_mut().ok_or_else(|| BagError::Write {
            path: self.dir.clone(),
            reason: "writer already finished".to_owned(),
        })?;
        // The MCAP sequence field is a per-channel counter (wrapping, as u32 does in rosbag2).
        let header = mcap::records::MessageHeader {
            channel_id: entry.channel_id,
            sequence: entry.count as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        mcap.write_to_known_channel(&header, data)
            .map_err(|e| BagError::Write {
                path: file_path,
                reason: e.to_string(),
            })?;
        entry.count += 1;
        let range = self.time_range.get_or_insert((log_time_ns, log_time_ns));
        range.0 = range.0.min(log_time_ns);
        range.1 = range.1.max(log_time_ns);
        Ok(())
    }

    /// The `metadata.yaml` describing what has been written so far.
    fn metadata(&self) -> BagMetadata {
        let (start, end) = self.time_range.unwrap_or((0, 0));
        let count: u64 = self.topics.iter().map(|t| t.count).sum();
        BagMetadata {
            version: 9,
            storage_identifier: "mcap".to_owned(),
            duration: Nanoseconds {
                nanoseconds: end - start,
            },
            starting_time: NanosecondsSinceEpoch {
                nanoseconds_since_epoch: start,
            },
            message_count: count,
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicWithMessageCount {
                    topic_metadata: TopicMetadata {
                        name: t.name.clone(),
                        type_name: t.type_name.clone(),
                        serialization_format: "cdr".to_owned(),
                        offered_qos_profiles: vec![t.qos],
                        type_description_hash: t.hash.clone(),
                    },
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![self.file_name.clone()],
            files: vec![FileInformation {
                path: self.file_name.clone(),
                starting_time: NanosecondsSinceEpoch {
                    nanoseconds_since_epoch: start,
                },
                duration: Nanoseconds {
                    nanoseconds: end - start,
                },
                message_count: count,
            }],
            custom_data: (!self.custom_data.is_empty()).then(|| self.custom_data.clone()),
            ros_distro: "jazzy".to_owned(),
        }
    }

    /// Completes the MCAP file and `metadata.yaml` inside the partial directory.
    fn close(&mut self) -> Result<(), BagError> {
        let Some(mut mcap) = self.mcap.take() else {
            return Ok(());
        };
        mcap.finish().map_err(|e| self.mcap_err(e))?;
        let file = mcap.into_inner();
        let file = file.into_inner().map_err(|e| self.mcap_err(e.error()))?;
        file.sync_all().map_err(|e| self.mcap_err(e))?;
        let meta_path = self.partial.join("metadata.yaml");
        std::fs::write(&meta_path, self.metadata().to_yaml())
            .map_err(|e| BagError::io(&meta_path, e))?;
        Ok(())
    }

    /// Finishes the bag and renames `<dir>.partial` to `<dir>`; returns `<dir>`.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.close()?;
        std::fs::rename(&self.partial, &self.dir).map_err(|e| BagError::io(&self.dir, e))?;
        let count: u64 = self.topics.iter().map(|t| t.count).sum();
        tracing::info!(
            "wrote bag {} ({} topics, {count} messages)",
            self.dir.display(),
            self.topics.len()
        );
        Ok(self.dir.clone())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // Not finished: leave <dir>.partial as a complete bag, but never rename it (see the
        // type's documentation).
        if self.mcap.is_some() {
            match self.close() {
                Ok(()) => tracing::warn!(
                    "bag writer dropped without finish(): the bag is left at {}",
                    self.partial.display()
                ),
                Err(err) => tracing::error!("closing unfinished bag: {err}"),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::Bag;
    use genmapping_msgs::std_msgs::Header;

    fn header(i: u32) -> Header {
        Header {
            frame_id: format!("frame{i}"),
            ..Default::default()
        }
    }

    #[test]
    fn written_bag_reads_back_in_log_time_order() {
        for compression in [
            ChunkCompression::None,
            ChunkCompression::Zstd,
            ChunkCompression::Lz4,
        ] {
            for chunk_size in [None, Some(64), Some(768 * 1024)] {
                let tmp = tempfile::tempdir().unwrap();
                let dir = tmp.path().join("bag");
                let options = WriterOptions {
                    compression,
                    chunk_size,
                };
                let mut w = BagWriter::create_with(&dir, options).unwrap();
                let a = w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).unwrap();
                let b = w.add_topic::<Header>("/tf_static", Qos::LATCHED).unwrap();
                // Out of order on purpose: the reader must sort within and across chunks.
                for (i, t) in [5u64, 1, 3, 2, 4, 9, 7, 8, 6, 10].into_iter().enumerate() {
                    let topic = if i % 3 == 0 { &b } else { &a };
                    w.write(topic, t * 1000, &header(t as u32)).unwrap();
                }
                assert!(w.partial_path().is_dir() && !dir.exists());
                assert_eq!(w.finish().unwrap(), dir);
                assert!(!tmp.path().join("bag.partial").exists());
                assert!(dir.join("bag_0.mcap").is_file() && dir.join("metadata.yaml").is_file());

                let bag = Bag::open(&dir).unwrap();
                assert_eq!(bag.message_count(), 10);
                assert_eq!(bag.topic("/a").unwrap().message_count, 6);
                assert_eq!(
                    bag.topic("/tf_static").unwrap().offered_qos_profiles,
                    vec![Qos::LATCHED]
                );
                assert_eq!(bag.start_time_ns(), Some(1000));
                assert_eq!(bag.duration_ns(), 9000);
                let times: Vec<u64> = bag.messages().map(|m| m.unwrap().log_time_ns).collect();
                let sorted: Vec<u64> = (1..=10).map(|t| t * 1000).collect();
                if chunk_size.is_some() {
                    // Chunked with an index: sorted across overlapping chunks too.
                    assert_eq!(times, sorted, "{compression:?} {chunk_size:?}");
                } else {
                    // Unchunked messages have no index: each file order is merged with a
                    // one-record lookahead only.
                    assert_eq!(times.len(), 10);
                }
                let headers: Vec<Header> = bag
                    .typed::<Header>("/a")
                    .unwrap()
                    .map(|m| m.unwrap().message)
                    .collect();
                assert_eq!(headers.len(), 6);
            }
        }
    }

    #[test]
    fn drop_without_finish_leaves_a_readable_partial_bag() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("rec");
        {
            let mut w = BagWriter::create(&dir).unwrap();
            let a = w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).unwrap();
            w.write(&a, 1, &header(1)).unwrap();
        }
        assert!(!dir.exists());
        let partial = tmp.path().join("rec.partial");
        let bag = Bag::open(&partial).unwrap();
        assert_eq!(bag.message_count(), 1);
        assert!(
            BagWriter::create(&dir).is_err(),
            "a leftover .partial must not be overwritten"
        );
    }

    #[test]
    fn killed_writer_leaves_a_readable_prefix() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("killed");
        let options = WriterOptions {
            compression: ChunkCompression::Zstd,
            chunk_size: Some(4096),
        };
        let mut w = BagWriter::create_with(&dir, options).unwrap();
        let a = w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).unwrap();
        for i in 0..200u32 {
            let h = Header {
                frame_id: format!("{i:05}{}", "k".repeat(200)),
                ..Default::default()
            };
            w.write(&a, u64::from(i), &h).unwrap();
        }
        // No destructor runs, as when the process is killed: no summary, no metadata.yaml.
        std::mem::forget(w);
        let partial = tmp.path().join("killed.partial");
        assert!(!partial.join("metadata.yaml").exists() && !dir.exists());
        let bag = Bag::open(&partial).unwrap();
        let mut ok = 0u32;
        let mut errors = 0;
        for item in bag.messages() {
            match item {
                Ok(m) => {
                    let h: Header = m.decode().unwrap();
                    assert!(h.frame_id.starts_with(&format!("{ok:05}")));
                    ok += 1;
                }
                Err(e) => {
                    errors += 1;
                    assert!(e.to_string().contains("killed_0.mcap"), "{e}");
                }
            }
        }
        assert!(ok > 100 && ok < 200, "{ok} messages of the flushed chunks");
        assert_eq!(errors, 1, "the missing footer is reported once");
        assert_eq!(bag.message_count(), u64::from(ok));
    }

    #[test]
    fn misuse_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let mut w = BagWriter::create(tmp.path().join("x")).unwrap();
        w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).unwrap();
        assert!(w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).is_err());
        assert!(
            w.add_topic_raw("/b", "foo_msgs/msg/Bar", Qos::SENSOR, None)
                .is_err()
        );
        assert!(
            w.add_topic_raw("/b", "foo_msgs/msg/Bar", Qos::SENSOR, Some("int32 x\n"))
                .is_ok()
        );
        assert!(
            BagWriter::create(tmp.path()).is_err(),
            "an existing directory is refused"
        );
    }
}
