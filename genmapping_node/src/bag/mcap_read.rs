//! MCAP storage files: a record walker of our own over a memory map, so that every fault has a
//! byte offset and every message before it is delivered.
//!
//! The `mcap` crate parses the records; the walk over the top-level records, the chunks'
//! decompression (zstd, lz4, with sizes checked before anything is allocated) and CRC, the
//! truncation checks and the log-time ordering are done here.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::Arc;

use mcap::records::Record;
use memmap2::Mmap;

use super::error::BagError;
use super::raw::RawMessage;

/// The 8 bytes that open and close every MCAP file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Opcode of the Footer record (the MCAP spec's 0x02).
const OP_FOOTER: u8 = 0x02;

/// A channel as found in the file.
#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    /// Topic name.
    pub topic: Arc<str>,
    /// Schema name (the ROS type, `pkg/msg/Type`), empty if the channel has no schema.
    pub schema_name: String,
    /// Message encoding (`cdr`).
    pub encoding: String,
    /// Channel metadata (`offered_qos_profiles`, `topic_type_hash`).
    pub metadata: BTreeMap<String, String>,
}

/// What [`summarize`] learns of a file without the caller iterating it.
#[derive(Debug, Default)]
pub(crate) struct McapSummary {
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Messages per topic.
    pub counts: HashMap<String, u64>,
    /// First and last log time, if there are messages.
    pub time_range: Option<(u64, u64)>,
}

/// Maps a file read-only.
fn map(path: &Path) -> Result<Arc<Mmap>, BagError> {
    let file = crate::files::open_regular(path).map_err(|e| BagError::io(path, e))?;
    // SAFETY: the map is read-only and private to this process. A bag file that another process
    // truncates or rewrites while we read it is outside what this reader supports (the same
    // holds for every mmap-based bag reader); we never write through the map.
    let map = unsafe { Mmap::map(&file) }.map_err(|e| BagError::io(path, e))?;
    Ok(Arc::new(map))
}

/// Our view of a channel from the summary section.
fn channel_info(c: &mcap::Channel<'_>) -> ChannelInfo {
    ChannelInfo {
        topic: Arc::from(c.topic.as_str()),
        schema_name: c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        encoding: c.message_encoding.clone(),
        metadata: c.metadata.clone(),
    }
}

/// Runs a parser call, turning an error or a panic of the dependency into a reason string:
/// file contents must never take the process down.
fn guarded<T>(f: impl FnOnce() -> Result<T, mcap::McapError>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(err)) => Err(err.to_string()),
        Err(_) => Err("the MCAP parser panicked on this record".to_owned()),
    }
}

/// Topics, counts and time range of an MCAP file: from its summary section when it has
/// statistics, else by reading it through (a truncated file's readable prefix).
pub(crate) fn summarize(path: &Path) -> Result<McapSummary, BagError> {
    let data = map(path)?;
    check_magic(path, &data)?;
    if let Ok(Some(summary)) = guarded(|| mcap::read::Summary::read(&data))
        && let Some(stats) = &summary.stats
    {
        let channels = summary
            .channels
            .iter()
            .map(|(&id, c)| (id, channel_info(c)))
            .collect();
        let mut counts: HashMap<String, u64> = HashMap::new();
        for (id, n) in &stats.channel_message_counts {
            if let Some(c) = summary.channels.get(id) {
                // The statistics are file data: two channels of one topic may claim counts
                // whose sum overflows.
                let count = counts.entry(c.topic.clone()).or_default();
                *count = count.saturating_add(*n);
            }
        }
        let time_range =
            (stats.message_count > 0).then_some((stats.message_start_time, stats.message_end_time));
        return Ok(McapSummary {
            channels,
            counts,
            time_range,
        });
    }
    // No usable summary (unfinished or truncated file): count what can be read.
    let mut walker = McapMessages::from_map(path, data);
    let mut summary = McapSummary::default();
    for item in walker.by_ref() {
        match item {
            Ok(msg) => {
                *summary.counts.entry(msg.topic.to_string()).or_default() += 1;
                let t = msg.log_time_ns;
                let (lo, hi) = summary.time_range.get_or_insert((t, t));
                *lo = (*lo).min(t);
                *hi = (*hi).max(t);
            }
            Err(err) => tracing::warn!("{err} (listing the messages before it)"),
        }
    }
    summary.channels = walker.channels;
    Ok(summary)
}

fn check_magic(path: &Path, data: &[u8]) -> Result<(), BagError> {
    if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
        return Err(BagError::Mcap {
            path: path.to_path_buf(),
            offset: 0,
            reason: "no MCAP magic at the start of the file".to_owned(),
        });
    }
    Ok(())
}

/// Largest uncompressed chunk accepted by default (writers aim for ~1 MiB; one huge message
/// makes one huge chunk, but a 4K RGB image is 25 MB). `GENMAPPING_MAX_CHUNK_MIB` raises it.
pub const DEFAULT_MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The chunk cap in force: [`DEFAULT_MAX_CHUNK_BYTES`] unless `GENMAPPING_MAX_CHUNK_MIB` says
/// otherwise (an unreadable value keeps the default).
fn max_chunk_bytes() -> u64 {
    static CAP: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    crate::files::env_cap(
        &CAP,
        "GENMAPPING_MAX_CHUNK_MIB",
        1 << 20,
        DEFAULT_MAX_CHUNK_BYTES,
    )
}

/// Refuses chunk headers whose claimed uncompressed size no real compressor could produce:
/// the `mcap` crate reserves that size up front, and an absurd claim would abort the process
/// on allocation failure. Bounds: stored chunks are their own size; lz4 expands at most ~255×;
/// a zstd block (≤ 128 KiB out) costs at least 4 bytes in, so ≤ 32768×.
fn plausible_chunk(header: &mcap::records::ChunkHeader) -> Result<(), String> {
    let packed = header.compressed_size;
    let claimed = header.uncompressed_size;
    let slack = 1 << 20;
    let limit = match header.compression.as_str() {
        "" => packed,
        "lz4" => packed.saturating_mul(256).saturating_add(slack),
        "zstd" => packed.saturating_mul(32_768).saturating_add(slack),
        // Unsupported compressions fail in the chunk reader with their own message.
        _ => return Ok(()),
    }
    .min(max_chunk_bytes());
    if claimed > limit {
        return Err(format!(
            "chunk ({:?}) claims {claimed} uncompressed bytes from {packed} stored (at most \
             {limit} possible)",
            header.compression
        ));
    }
    Ok(())
}

/// A message waiting in the reorder heap: ordered by log time, then by file order.
struct Pending {
    log_time: u64,
    seq: u64,
    message: RawMessage,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        (self.log_time, self.seq) == (other.log_time, other.seq)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.log_time, self.seq).cmp(&(other.log_time, other.seq))
    }
}

/// The messages of one MCAP file in log-time order.
///
/// Chunks (and unchunked messages) are read in file order. Before a chunk is decompressed,
/// every buffered message not later than the chunk's declared `message_start_time` is handed
/// out, so memory stays at about one chunk for bags written in time order (rosbag2's) while
/// overlapping chunks still come out merged.
pub(crate) struct McapMessages {
    path: Arc<Path>,
    data: Arc<Mmap>,
    pos: usize,
    started: bool,
    schemas: HashMap<u16, String>,
    channels: BTreeMap<u16, ChannelInfo>,
    heap: BinaryHeap<Reverse<Pending>>,
    seq: u64,
    /// Buffered messages up to this log time may be handed out; `None` until the next unit's
    /// start time is known.
    bound: Option<u64>,
    /// From the chunk index, when the file has one: for a chunk's offset, the earliest
    /// `message_start_time` of it and every chunk after it, so that overlapping chunks anywhere
    /// in the file still come out in order.
    later_start: HashMap<u64, u64>,
    done: bool,
    error: Option<BagError>,
}

impl McapMessages {
    /// Opens `path` for reading.
    pub(crate) fn open(path: &Path) -> Result<Self, BagError> {
        let data = map(path)?;
        let mut messages = Self::from_map(path, data);
        if let Ok(Some(summary)) = guarded(|| mcap::read::Summary::read(&messages.data)) {
            // Channels from the summary too: a writer may put a Channel record only there.
            for (&id, c) in &summary.channels {
                messages.channels.insert(id, channel_info(c));
            }
            let mut chunks: Vec<(u64, u64)> = summary
                .chunk_indexes
                .iter()
                .map(|c| (c.chunk_start_offset, c.message_start_time))
                .collect();
            chunks.sort_unstable();
            let mut min = u64::MAX;
            for &(offset, start) in chunks.iter().rev() {
                min = min.min(start);
                messages.later_start.insert(offset, min);
            }
        }
        Ok(messages)
    }

    fn from_map(path: &Path, data: Arc<Mmap>) -> Self {
        Self {
            path: Arc::from(path),
            data,
            pos: 0,
            started: false,
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            heap: BinaryHeap::new(),
            seq: 0,
            bound: None,
            later_start: HashMap::new(),
            done: false,
            error: None,
        }
    }

    fn fail(&mut self, offset: usize, reason: String) {
        self.done = true;
        self.error = Some(BagError::Mcap {
            path: self.path.to_path_buf(),
            offset: offset as u64,
            reason,
        });
    }

    fn push(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
        at: usize,
    ) {
        let Some(channel) = self.channels.get(&channel_id) else {
            self.fail(
                at,
                format!("message on channel {channel_id}, which no Channel record defined"),
            );
            return;
        };
        let message = RawMessage {
            topic: Arc::clone(&channel.topic),
            log_time_ns: log_time,
            publish_time_ns: publish_time,
            data,
            file: Arc::clone(&self.path),
        };
        self.seq += 1;
        self.heap.push(Reverse(Pending {
            log_time,
            seq: self.seq,
            message,
        }));
    }

    fn add_schema(&mut self, id: u16, name: String) {
        self.schemas.insert(id, name);
    }

    fn add_channel(&mut self, c: mcap::records::Channel) {
        let schema_name = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
        self.channels.insert(
            c.id,
            ChannelInfo {
                topic: Arc::from(c.topic.as_str()),
                schema_name,
                encoding: c.message_encoding,
                metadata: c.metadata,
            },
        );
    }

    fn heap_min(&self) -> Option<u64> {
        self.heap.peek().map(|Reverse(p)| p.log_time)
    }

    /// Reads the next top-level record, or only learns the next unit's start time when
    /// buffered messages must go out first.
    fn step(&mut self) {
        let data = Arc::clone(&self.data);
        let buf: &[u8] = &data;
        if !self.started {
            self.started = true;
            if buf.len() < MAGIC.len() || &buf[..MAGIC.len()] != MAGIC {
                self.fail(0, "no MCAP magic at the start of the file".to_owned());
            }
            self.pos = MAGIC.len();
            return;
        }
        let off = self.pos;
        let Some(head) = buf.get(off..off + 9) else {
            self.fail(
                off,
                format!(
                    "file ends {} bytes into a record header, before the footer (truncated)",
                    buf.len() - off
                ),
            );
            return;
        };
        let op = head[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..9]);
        let len = u64::from_le_bytes(len_bytes);
        let body_start = off + 9;
        let available = (buf.len() - body_start) as u64;
        if len > available {
            self.fail(
                off,
                format!(
                    "record (opcode {op:#04x}) claims {len} bytes but the file has {available} \
                     left (truncated)"
                ),
            );
            return;
        }
        // len ≤ available ≤ buf.len(), so it fits in usize.
        let end = body_start + len as usize;
        let body = &buf[body_start..end];
        if op == OP_FOOTER {
            let rest = &buf[end..];
            if rest == MAGIC {
                self.done = true;
                self.bound = Some(u64::MAX);
            } else if rest.len() < MAGIC.len() && MAGIC.starts_with(rest) {
                self.fail(
                    end,
                    "file ends inside the closing magic (truncated)".to_owned(),
                );
            } else {
                self.fail(end, "no MCAP magic after the footer".to_owned());
            }
            return;
        }
        let record = match guarded(|| mcap::read::parse_record(op, body)) {
            Ok(record) => record,
            Err(reason) => {
                self.fail(off, format!("record (opcode {op:#04x}): {reason}"));
                return;
            }
        };
        match record {
            Record::Schema { header, .. } => self.add_schema(header.id, header.name),
            Record::Channel(c) => self.add_channel(c),
            Record::Message { header, data } => {
                if self.heap_min().is_some_and(|m| m <= header.log_time) {
                    self.bound = Some(header.log_time);
                    return;
                }
                self.push(
                    header.channel_id,
                    header.log_time,
                    header.publish_time,
                    data.into_owned(),
                    off,
                );
                self.bound = None;
            }
            Record::Chunk { header, data } => {
                let start = match self.later_start.get(&(off as u64)) {
                    Some(&later) => later.min(header.message_start_time),
                    None => header.message_start_time,
                };
                if self.heap_min().is_some_and(|m| m <= start) {
                    self.bound = Some(start);
                    return;
                }
                self.bound = None;
                self.read_chunk(header, &data, off);
                if self.done {
                    return;
                }
            }
            // Indexes, statistics, attachments, metadata, DataEnd, unknown: nothing to deliver.
            _ => {}
        }
        self.pos = end;
    }

    /// Delivers the messages of one chunk, or none of them if any part of it fails to
    /// decompress, parse or match its CRC: a chunk is the unit the file checksums, so a
    /// damaged chunk's messages cannot be trusted (the chunks before it are delivered).
    fn read_chunk(&mut self, header: mcap::records::ChunkHeader, data: &[u8], off: usize) {
        let records = match unpack_chunk(&header, data) {
            Ok(records) => records,
            Err(reason) => {
                self.fail(off, format!("chunk ({:?}): {reason}", header.compression));
                return;
            }
        };
        // Walk the chunk's records with the same framing checks as the top level.
        let mut messages = Vec::new();
        let mut pos = 0usize;
        while pos < records.len() {
            let Some(head) = records.get(pos..pos + 9) else {
                self.fail(
                    off,
                    format!("chunk ends inside a record header at byte {pos} of its records"),
                );
                return;
            };
            let op = head[0];
            let mut len_bytes = [0u8; 8];
            len_bytes.copy_from_slice(&head[1..9]);
            let len = u64::from_le_bytes(len_bytes);
            let left = (records.len() - pos - 9) as u64;
            if len > left {
                self.fail(
                    off,
                    format!("record (opcode {op:#04x}) at byte {pos} of the chunk claims {len} bytes, {left} left"),
                );
                return;
            }
            let body = &records[pos + 9..pos + 9 + len as usize];
            match guarded(|| mcap::read::parse_record(op, body)) {
                Ok(Record::Schema { header, .. }) => self.add_schema(header.id, header.name),
                Ok(Record::Channel(c)) => self.add_channel(c),
                Ok(Record::Message { header, data }) => messages.push((header, data.into_owned())),
                Ok(_) => {}
                Err(reason) => {
                    self.fail(
                        off,
                        format!("record (opcode {op:#04x}) at byte {pos} of the chunk: {reason}"),
                    );
                    return;
                }
            }
            pos += 9 + len as usize;
        }
        for (header, data) in messages {
            self.push(
                header.channel_id,
                header.log_time,
                header.publish_time,
                data,
                off,
            );
            if self.done {
                return;
            }
        }
    }
}

/// The uncompressed records of a chunk, its size and CRC checked. Output grows with what the
/// decompressor really produces and stops one byte past the claimed size, so a lying header
/// cannot make us allocate more than the data itself expands to.
fn unpack_chunk(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read;
    plausible_chunk(header)?;
    let claimed = header.uncompressed_size;
    let mut out = Vec::new();
    let limit = claimed.saturating_add(1);
    let result = match header.compression.as_str() {
        "" => {
            out.extend_from_slice(data);
            Ok(())
        }
        "zstd" => zstd::stream::read::Decoder::with_buffer(data)
            .and_then(|d| d.take(limit).read_to_end(&mut out))
            .map(drop),
        "lz4" => lz4::Decoder::new(data)
            .and_then(|d| d.take(limit).read_to_end(&mut out))
            .map(drop),
        other => return Err(format!("unsupported compression {other:?}")),
    };
    result.map_err(|e| format!("decompressing: {e}"))?;
    if out.len() as u64 != claimed {
        return Err(format!(
            "holds {} uncompressed bytes, its header says {claimed}",
            out.len()
        ));
    }
    // A CRC of 0 means the writer did not compute one (MCAP spec).
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&out);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "CRC {crc:#010x} of the uncompressed records, the header says {:#010x}",
                header.uncompressed_crc
            ));
        }
    }
    Ok(out)
}

impl Iterator for McapMessages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(min) = self.heap_min()
                && (self.done || self.bound.is_some_and(|b| min <= b))
            {
                return self.heap.pop().map(|Reverse(p)| Ok(p.message));
            }
            if self.done {
                return self.error.take().map(Err);
            }
            self.step();
        }
    }
}
