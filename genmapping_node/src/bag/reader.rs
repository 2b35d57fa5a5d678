//! Opening a bag (directory or bare storage file), its topic list and its messages.

use std::collections::VecDeque;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use genmapping_msgs::RosMessage;
use serde::de::DeserializeOwned;

use super::error::BagError;
use super::mcap_read::{self, McapMessages};
use super::metadata::BagMetadata;
use super::qos::Qos;
use super::raw::RawMessage;
use super::sqlite_read::{self, Db3Messages};

/// The storage plugin of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageKind {
    /// MCAP (`rosbag2_storage_mcap`), the Jazzy default.
    Mcap,
    /// sqlite3 (`rosbag2_storage_default_plugins`), the default before Iron.
    Sqlite3,
}

impl StorageKind {
    /// The `storage_identifier` rosbag2 writes for it.
    pub fn identifier(self) -> &'static str {
        match self {
            Self::Mcap => "mcap",
            Self::Sqlite3 => "sqlite3",
        }
    }

    /// Recognizes a storage file by extension, then by its first bytes.
    fn of_file(path: &Path) -> Option<Self> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => return Some(Self::Mcap),
            Some("db3") => return Some(Self::Sqlite3),
            _ => {}
        }
        let mut head = [0u8; 16];
        let n = crate::files::open_regular(path)
            .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
            .ok()?;
        if head[..n].starts_with(b"\x89MCAP0") {
            Some(Self::Mcap)
        } else if head[..n].starts_with(b"SQLite format 3\0") {
            Some(Self::Sqlite3)
        } else {
            None
        }
    }
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// ROS type, `pkg/msg/Type`.
    pub type_name: String,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// Offered QoS profiles of its publishers as recorded.
    pub offered_qos_profiles: Vec<Qos>,
    /// RIHS01 type hash, or empty when the bag does not have it.
    pub type_description_hash: String,
    /// Messages on this topic in the storage files.
    pub message_count: u64,
}

/// A decoded message of a typed topic read.
#[derive(Debug, Clone, PartialEq)]
pub struct TypedMessage<T> {
    /// Receive (log) time, ns since the epoch.
    pub log_time_ns: u64,
    /// Publish time, ns since the epoch.
    pub publish_time_ns: u64,
    /// The message.
    pub message: T,
}

/// An opened bag: its files and topics; [`Bag::messages`] reads them.
#[derive(Debug, Clone)]
pub struct Bag {
    path: PathBuf,
    storage: StorageKind,
    files: Vec<PathBuf>,
    metadata: Option<BagMetadata>,
    topics: Vec<TopicInfo>,
    time_range: Option<(u64, u64)>,
}

impl Bag {
    /// Opens a bag directory (`metadata.yaml` and the files it lists, or failing that the
    /// `.mcap` / `.db3` files in it) or a bare `.mcap` / `.db3` file, and lists its topics.
    ///
    /// A storage file whose tail is corrupt still opens: the topics and counts are those of
    /// its readable part, and [`Bag::messages`] reports the fault.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|e| BagError::io(path, e))?;
        let (storage, files, metadata) = if meta.is_dir() {
            Self::resolve_dir(path)?
        } else {
            // A device or FIFO is refused by what it is, before its first bytes are sniffed.
            crate::files::open_regular(path).map_err(|e| BagError::io(path, e))?;
            let kind = StorageKind::of_file(path).ok_or_else(|| BagError::NotABag {
                path: path.to_path_buf(),
                reason: "neither an MCAP nor a sqlite3 file".to_owned(),
            })?;
            (kind, vec![path.to_path_buf()], None)
        };
        let mut bag = Self {
            path: path.to_path_buf(),
            storage,
            files,
            metadata,
            topics: Vec::new(),
            time_range: None,
        };
        bag.list_topics()?;
        Ok(bag)
    }

    fn resolve_dir(
        dir: &Path,
    ) -> Result<(StorageKind, Vec<PathBuf>, Option<BagMetadata>), BagError> {
        let meta_path = dir.join("metadata.yaml");
        if meta_path.is_file() {
            let metadata = BagMetadata::read(&meta_path)?;
            let mut files = Vec::new();
            for rel in &metadata.relative_file_paths {
                // The files of a bag are in its folder: a path that climbs out of it (or an
                // absolute one) would read whatever file it names as a recording.
                let inside = Path::new(rel).components().all(|c| {
                    matches!(
                        c,
                        std::path::Component::Normal(_) | std::path::Component::CurDir
                    )
                });
                if rel.is_empty() || !inside {
                    return Err(BagError::Metadata {
                        path: meta_path,
                        reason: format!(
                            "relative_file_paths entry {rel:?} is not a path inside the bag folder"
                        ),
                    });
                }
                let mut file = dir.join(rel);
                // Bags of version < 4 list files without the storage extension.
                if !file.exists() {
                    for ext in ["mcap", "db3"] {
                        let with_ext = dir.join(format!("{rel}.{ext}"));
                        if with_ext.exists() {
                            file = with_ext;
                        }
                    }
                }
                files.push(file);
            }
            if files.is_empty() {
                return Err(BagError::Metadata {
                    path: meta_path,
                    reason: "relative_file_paths is empty".to_owned(),
                });
            }
            let storage = match metadata.storage_identifier.as_str() {
                "mcap" => StorageKind::Mcap,
                "sqlite3" => StorageKind::Sqlite3,
                other => StorageKind::of_file(&files[0]).ok_or_else(|| BagError::Metadata {
                    path: meta_path.clone(),
                    reason: format!("unknown storage_identifier {other:?}"),
                })?,
            };
            return Ok((storage, files, Some(metadata)));
        }
        // No metadata.yaml (e.g. an interrupted recording): take the storage files there are.
        let entries = std::fs::read_dir(dir).map_err(|e| BagError::io(dir, e))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3")))
            .collect();
        files.sort();
        let first = files.first().ok_or_else(|| BagError::NotABag {
            path: dir.to_path_buf(),
            reason: "no metadata.yaml and no .mcap or .db3 file in the directory".to_owned(),
        })?;
        let storage = StorageKind::of_file(first).unwrap_or(StorageKind::Mcap);
        files.retain(|f| StorageKind::of_file(f) == Some(storage));
        Ok((storage, files, None))
    }

    /// Fills `topics` and `time_range` from the storage files (the truth for counts), with
    /// QoS and hashes from `metadata.yaml` where it has them.
    fn list_topics(&mut self) -> Result<(), BagError> {
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut range: Option<(u64, u64)> = None;
        let mut merge_range = |r: Option<(u64, u64)>| {
            if let Some((lo, hi)) = r {
                let cur = range.get_or_insert((lo, hi));
                cur.0 = cur.0.min(lo);
                cur.1 = cur.1.max(hi);
            }
        };
        for file in &self.files {
            let found: Vec<TopicInfo> = match self.storage {
                StorageKind::Mcap => {
                    let s = mcap_read::summarize(file)?;
                    merge_range(s.time_range);
                    s.channels
                        .values()
                        .map(|c| TopicInfo {
                            name: c.topic.to_string(),
                            type_name: c.schema_name.clone(),
                            serialization_format: c.encoding.clone(),
                            offered_qos_profiles: c
                                .metadata
                                .get("offered_qos_profiles")
                                .and_then(|y| Qos::profiles_from_yaml(y).ok())
                                .unwrap_or_default(),
                            type_description_hash: c
                                .metadata
                                .get("topic_type_hash")
                                .cloned()
                                .unwrap_or_default(),
                            message_count: s.counts.get(c.topic.as_ref()).copied().unwrap_or(0),
                        })
                        .collect()
                }
                StorageKind::Sqlite3 => {
                    let (counts, r) = sqlite_read::summarize(file)?;
                    merge_range(r);
                    sqlite_read::read_topics(file)?
                        .into_iter()
                        .map(|t| TopicInfo {
                            offered_qos_profiles: Qos::profiles_from_yaml(&t.offered_qos_profiles)
                                .unwrap_or_default(),
                            message_count: counts.get(&t.id).copied().unwrap_or(0),
                            name: t.name,
                            type_name: t.type_name,
                            serialization_format: t.serialization_format,
                            type_description_hash: t.type_description_hash,
                        })
                        .collect()
                }
            };
            for t in found {
                match topics.iter_mut().find(|x| x.name == t.name) {
                    // One topic may appear in several files (split bags): add the counts.
                    Some(existing) => {
                        existing.message_count =
                            existing.message_count.saturating_add(t.message_count)
                    }
                    None => topics.push(t),
                }
            }
        }
        if let Some(meta) = &self.metadata {
            for (i, entry) in meta.topics_with_message_count.iter().enumerate() {
                let m = &entry.topic_metadata;
                match topics.iter_mut().find(|t| t.name == m.name) {
                    Some(t) => {
                        if !m.offered_qos_profiles.is_empty() {
                            t.offered_qos_profiles = m.offered_qos_profiles.clone();
                        }
                        if t.type_description_hash.is_empty() {
                            t.type_description_hash = m.type_description_hash.clone();
                        }
                    }
                    None => topics.insert(
                        i.min(topics.len()),
                        TopicInfo {
                            name: m.name.clone(),
                            type_name: m.type_name.clone(),
                            serialization_format: m.serialization_format.clone(),
                            offered_qos_profiles: m.offered_qos_profiles.clone(),
                            type_description_hash: m.type_description_hash.clone(),
                            message_count: 0,
                        },
                    ),
                }
            }
        }
        self.topics = topics;
        self.time_range = range;
        Ok(())
    }

    /// The path the bag was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The storage plugin of its files.
    pub fn storage(&self) -> StorageKind {
        self.storage
    }

    /// The storage files, in reading order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The parsed `metadata.yaml`, for a bag directory that has one.
    pub fn metadata(&self) -> Option<&BagMetadata> {
        self.metadata.as_ref()
    }

    /// Every topic with its type, QoS and message count.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The topic named `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Messages in all storage files.
    pub fn message_count(&self) -> u64 {
        self.topics
            .iter()
            .fold(0u64, |n, t| n.saturating_add(t.message_count))
    }

    /// Log time of the first message, ns since the epoch.
    pub fn start_time_ns(&self) -> Option<u64> {
        self.time_range.map(|r| r.0)
    }

    /// Log time of the last message, ns since the epoch.
    pub fn end_time_ns(&self) -> Option<u64> {
        self.time_range.map(|r| r.1)
    }

    /// Time from the first to the last message, ns (0 for an empty bag).
    pub fn duration_ns(&self) -> u64 {
        self.time_range.map_or(0, |(lo, hi)| hi.saturating_sub(lo))
    }

    /// All messages, in log-time order within each file and files in order (rosbag2 splits
    /// files by time, so that is log-time order for the bag). A fault yields one `Err` after
    /// every message before it, then the iterator ends.
    pub fn messages(&self) -> Messages {
        Messages {
            pending: self.files.iter().cloned().collect(),
            storage: self.storage,
            current: None,
            done: false,
        }
    }

    /// The messages of `topic`, decoded as `T`; fails at once if the topic is missing or of
    /// another type.
    pub fn typed<T: RosMessage + DeserializeOwned>(
        &self,
        topic: &str,
    ) -> Result<TypedMessages<T>, BagError> {
        let info = self.topic(topic).ok_or_else(|| BagError::NoSuchTopic {
            path: self.path.clone(),
            topic: topic.to_owned(),
        })?;
        if info.type_name != T::TYPE_NAME {
            return Err(BagError::TypeMismatch {
                topic: topic.to_owned(),
                actual: info.type_name.clone(),
                requested: T::TYPE_NAME.to_owned(),
            });
        }
        Ok(TypedMessages {
            inner: self.messages(),
            topic: topic.to_owned(),
            done: false,
            _type: PhantomData,
        })
    }
}

/// The reader of one storage file.
enum Source {
    Mcap(Box<McapMessages>),
    Db3(Box<Db3Messages>),
}

/// Iterator over a bag's messages (see [`Bag::messages`]).
pub struct Messages {
    pending: VecDeque<PathBuf>,
    storage: StorageKind,
    current: Option<Source>,
    done: bool,
}

impl Iterator for Messages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let item = match &mut self.current {
                Some(Source::Mcap(m)) => m.next(),
                Some(Source::Db3(d)) => d.next(),
                None => {
                    let Some(file) = self.pending.pop_front() else {
                        self.done = true;
                        return None;
                    };
                    let opened = match self.storage {
                        StorageKind::Mcap => {
                            McapMessages::open(&file).map(|m| Source::Mcap(Box::new(m)))
                        }
                        StorageKind::Sqlite3 => {
                            Db3Messages::open(&file).map(|d| Source::Db3(Box::new(d)))
                        }
                    };
                    match opened {
                        Ok(source) => self.current = Some(source),
                        Err(err) => {
                            self.done = true;
                            return Some(Err(err));
                        }
                    }
                    continue;
                }
            };
            match item {
                Some(Ok(msg)) => return Some(Ok(msg)),
                Some(Err(err)) => {
                    // The rest of a bag after a fault is not trusted: one error, then the end.
                    self.done = true;
                    return Some(Err(err));
                }
                None => self.current = None,
            }
        }
        None
    }
}

/// Iterator over one topic's decoded messages (see [`Bag::typed`]).
pub struct TypedMessages<T> {
    inner: Messages,
    topic: String,
    done: bool,
    _type: PhantomData<fn() -> T>,
}

impl<T: DeserializeOwned> Iterator for TypedMessages<T> {
    type Item = Result<TypedMessage<T>, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        for item in self.inner.by_ref() {
            let result = match item {
                Ok(raw) if *raw.topic == *self.topic => {
                    raw.decode::<T>().map(|message| TypedMessage {
                        log_time_ns: raw.log_time_ns,
                        publish_time_ns: raw.publish_time_ns,
                        message,
                    })
                }
                Ok(_) => continue,
                Err(err) => Err(err),
            };
            if result.is_err() {
                self.done = true;
            }
            return Some(result);
        }
        None
    }
}
