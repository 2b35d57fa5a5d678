//! Reading OSM extracts (`.osm.pbf` and `.osm` XML) into the drivable ways with resolved coordinates.
//!
//! Both readers normalise coordinates to integer 1e-7 degrees (the PBF default granularity and
//! the precision of OSM itself), so the same data gives bit-identical ways from either format.

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use osmpbf::{BlobDecode, BlobReader};
use quick_xml::events::{BytesStart, Event};

use super::OsmError;
use super::geodesy::LatLon;

/// The encoding of an OSM extract.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapFormat {
    /// Protocol-buffer binary format (`.osm.pbf`).
    Pbf,
    /// OSM XML (`.osm`).
    Xml,
}

/// A drivable way of the extract with its nodes resolved to coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmWay {
    /// The OSM way id.
    pub id: i64,
    /// The value of its `highway` tag.
    pub highway: String,
    /// The value of its `name` tag, if any.
    pub name: Option<String>,
    /// The ids of the nodes that were found, in way order.
    pub node_ids: Vec<i64>,
    /// The coordinates of those nodes, parallel to `node_ids`.
    pub coords: Vec<LatLon>,
}

/// What loading an extract kept and dropped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadStats {
    /// Nodes read from the file.
    pub nodes_read: usize,
    /// Ways read from the file, of any kind.
    pub ways_read: usize,
    /// Ways kept: a `highway` value in the filter and at least two resolved nodes.
    pub ways_kept: usize,
    /// Node references of matching ways that name a node absent from the file (dropped).
    pub missing_node_refs: usize,
    /// Matching ways dropped because fewer than two of their nodes were found.
    pub ways_too_short: usize,
}

/// The drivable ways of an extract and what loading it did.
#[derive(Debug, Clone)]
pub(crate) struct Extract {
    pub ways: Vec<OsmWay>,
    pub stats: LoadStats,
    pub format: MapFormat,
}

/// A way as read, before its node references are resolved.
struct RawWay {
    id: i64,
    highway: String,
    name: Option<String>,
    refs: Vec<i64>,
}

/// Node coordinates by id, in 1e-7 degrees.
#[derive(Default)]
struct NodeTable {
    entries: Vec<(i64, i32, i32)>,
}

/// Most nodes an extract may hold by default: 32 M (512 MB of table) is a large region; a
/// crafted PBF whose blocks inflate to billions of nodes stops here instead of at the OOM
/// killer. `GENMAPPING_MAX_OSM_NODES` raises it for a country extract.
pub const DEFAULT_MAX_OSM_NODES: usize = 32 << 20;

/// The node cap in force (see [`DEFAULT_MAX_OSM_NODES`]); also bounds the way node refs kept.
fn max_osm_nodes() -> usize {
    static CAP: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    let cap = crate::files::env_cap(
        &CAP,
        "GENMAPPING_MAX_OSM_NODES",
        1,
        DEFAULT_MAX_OSM_NODES as u64,
    );
    usize::try_from(cap).unwrap_or(usize::MAX)
}

impl NodeTable {
    /// Adds a node; `Err(cap)` once the table holds the cap.
    fn push(&mut self, id: i64, lat_e7: i32, lon_e7: i32) -> Result<(), usize> {
        let max = max_osm_nodes();
        if self.entries.len() >= max {
            return Err(max);
        }
        self.entries.push((id, lat_e7, lon_e7));
        Ok(())
    }

    /// Sorts by id unless the file already was (PBF and XML from osmium are), for binary search.
    fn finish(&mut self) {
        if !self.entries.is_sorted_by_key(|e| e.0) {
            self.entries.sort_by_key(|e| e.0);
        }
    }

    fn get(&self, id: i64) -> Option<LatLon> {
        let i = self.entries.binary_search_by_key(&id, |e| e.0).ok()?;
        let (_, lat, lon) = self.entries[i];
        Some(LatLon::new(f64::from(lat) / 1e7, f64::from(lon) / 1e7))
    }
}

/// Loads the ways whose `highway` value is in `highways` from the extract at `path`.
pub(crate) fn load(path: &Path, highways: &HashSet<String>) -> Result<Extract, OsmError> {
    let io_err = |error| OsmError::Io {
        path: path.to_path_buf(),
        error,
    };
    let mut file = crate::files::open_regular(path).map_err(io_err)?;
    let mut head = [0u8; 64];
    let n = read_up_to(&mut file, &mut head).map_err(io_err)?;
    let head = &head[..n];
    let format = detect_format(path, head)?;
    // Reopen rather than seek so each reader owns a fresh buffered stream from byte 0.
    let file = crate::files::open_regular(path).map_err(io_err)?;
    let mut nodes = NodeTable::default();
    let mut raw = Vec::new();
    let mut stats = LoadStats::default();
    match format {
        MapFormat::Pbf => read_pbf(path, file, highways, &mut nodes, &mut raw, &mut stats)?,
        MapFormat::Xml => read_xml(
            path,
            BufReader::with_capacity(1 << 16, file),
            highways,
            &mut nodes,
            &mut raw,
            &mut stats,
        )?,
    }
    nodes.finish();
    let ways = resolve(raw, &nodes, &mut stats);
    tracing::debug!(
        file = %path.display(),
        ?format,
        nodes = stats.nodes_read,
        ways = stats.ways_read,
        kept = stats.ways_kept,
        missing_refs = stats.missing_node_refs,
        "loaded OSM extract"
    );
    Ok(Extract {
        ways,
        stats,
        format,
    })
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Chooses the reader by content first (extensions lie, e.g. `.osm` files that are PBF), and by
/// extension only when the content says nothing.
fn detect_format(path: &Path, head: &[u8]) -> Result<MapFormat, OsmError> {
    if head.is_empty() {
        return Err(OsmError::Format {
            path: path.to_path_buf(),
            reason: "the file is empty".into(),
        });
    }
    let text = head.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(head);
    if text.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'<') {
        return Ok(MapFormat::Xml);
    }
    // A PBF file opens with a 4-byte big-endian header length and a BlobHeader whose first
    // field (tag 0x0A) is the type string "OSMHeader".
    if head.len() >= 6 && head[4] == 0x0A && head.windows(9).any(|w| w == b"OSMHeader") {
        return Ok(MapFormat::Pbf);
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".pbf") {
        Ok(MapFormat::Pbf)
    } else if name.ends_with(".osm") || name.ends_with(".xml") {
        Ok(MapFormat::Xml)
    } else {
        Err(OsmError::Format {
            path: path.to_path_buf(),
            reason: "neither OSM PBF nor OSM XML (by content or extension)".into(),
        })
    }
}

fn pbf_err(path: &Path, reason: impl Into<String>) -> OsmError {
    OsmError::Pbf {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// PBF features this reader understands; a file requiring anything else is refused.
const PBF_FEATURES: [&str; 2] = ["OsmSchema-V0.6", "DenseNodes"];

fn read_pbf(
    path: &Path,
    file: File,
    highways: &HashSet<String>,
    nodes: &mut NodeTable,
    ways: &mut Vec<RawWay>,
    stats: &mut LoadStats,
) -> Result<(), OsmError> {
    // osmpbf does integer arithmetic on decoded deltas that a crafted file can overflow (a panic
    // in debug builds): file content must never panic us, so contain it and report it.
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        read_pbf_blocks(path, file, highways, nodes, ways, stats)
    }));
    match outcome {
        Ok(result) => result,
        Err(_) => Err(pbf_err(path, "corrupt data block (decoder gave up)")),
    }
}

fn read_pbf_blocks(
    path: &Path,
    file: File,
    highways: &HashSet<String>,
    nodes: &mut NodeTable,
    ways: &mut Vec<RawWay>,
    stats: &mut LoadStats,
) -> Result<(), OsmError> {
    let file_len = file.metadata().map(|m| m.len()).ok();
    let consumed = Arc::new(AtomicU64::new(0));
    let counting = Counting {
        inner: BufReader::new(file),
        count: Arc::clone(&consumed),
    };
    let mut saw_header = false;
    let mut end_of_last_block = 0;
    let mut sink = PbfSink {
        path,
        highways,
        nodes,
        ways,
        stats,
        refs_kept: 0,
    };
    for (i, blob) in BlobReader::new(counting).enumerate() {
        let blob = blob.map_err(|e| pbf_err(path, format!("block {i}: {e}")))?;
        end_of_last_block = consumed.load(Ordering::Relaxed);
        let decoded = blob
            .decode()
            .map_err(|e| pbf_err(path, format!("block {i}: {e}")))?;
        match decoded {
            BlobDecode::OsmHeader(header) => {
                if let Some(f) = header
                    .required_features()
                    .iter()
                    .find(|f| !PBF_FEATURES.contains(&f.as_str()))
                {
                    return Err(pbf_err(path, format!("requires unsupported feature {f:?}")));
                }
                saw_header = true;
            }
            BlobDecode::OsmData(block) => {
                if !saw_header {
                    return Err(pbf_err(path, "data block before the OSMHeader block"));
                }
                for group in block.groups() {
                    sink.group(&group)?;
                }
            }
            BlobDecode::Unknown(_) => {}
        }
    }
    if !saw_header {
        return Err(pbf_err(path, "no OSMHeader block (not an OSM PBF file)"));
    }
    // osmpbf ends quietly when 1–3 bytes of a next block's length prefix are all that is left:
    // that is a truncated file. (A cut exactly between two blocks cannot be told from a whole
    // file: PBF has no end marker.)
    if let Some(len) = file_len.filter(|&len| len > end_of_last_block) {
        return Err(pbf_err(
            path,
            format!(
                "truncated: {} stray bytes after the last complete block at byte {end_of_last_block}",
                len - end_of_last_block
            ),
        ));
    }
    Ok(())
}

/// Where the nodes and road ways of a PBF file go as its blocks are read.
struct PbfSink<'a> {
    path: &'a Path,
    highways: &'a HashSet<String>,
    nodes: &'a mut NodeTable,
    ways: &'a mut Vec<RawWay>,
    stats: &'a mut LoadStats,
    /// Node references of the road ways kept so far.
    refs_kept: usize,
}

impl PbfSink<'_> {
    /// Reads the nodes and the road ways of one group of a data block.
    fn group(&mut self, group: &osmpbf::PrimitiveGroup<'_>) -> Result<(), OsmError> {
        let path = self.path;
        for n in group.dense_nodes() {
            push_node(
                path,
                self.nodes,
                self.stats,
                n.id(),
                n.decimicro_lat(),
                n.decimicro_lon(),
            )?;
        }
        for n in group.nodes() {
            push_node(
                path,
                self.nodes,
                self.stats,
                n.id(),
                n.decimicro_lat(),
                n.decimicro_lon(),
            )?;
        }
        for w in group.ways() {
            self.stats.ways_read += 1;
            let mut highway = None;
            let mut name = None;
            for (k, v) in w.tags() {
                match k {
                    "highway" => highway = Some(v),
                    "name" => name = Some(v),
                    _ => {}
                }
            }
            if let Some(hw) = highway.filter(|h| self.highways.contains(*h)) {
                let refs: Vec<i64> = w.refs().collect();
                self.refs_kept += refs.len();
                if self.refs_kept > max_osm_nodes() {
                    return Err(pbf_err(
                        path,
                        format!(
                            "road ways refer to more than {} nodes \
                             (GENMAPPING_MAX_OSM_NODES raises the cap)",
                            max_osm_nodes()
                        ),
                    ));
                }
                self.ways.push(RawWay {
                    id: w.id(),
                    highway: hw.to_owned(),
                    name: name.map(str::to_owned),
                    refs,
                });
            }
        }
        Ok(())
    }
}

/// A reader that counts the bytes it hands out, to locate block ends in the PBF stream.
struct Counting<R> {
    inner: R,
    count: Arc<AtomicU64>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

fn push_node(
    path: &Path,
    nodes: &mut NodeTable,
    stats: &mut LoadStats,
    id: i64,
    lat_e7: i32,
    lon_e7: i32,
) -> Result<(), OsmError> {
    if lat_e7.unsigned_abs() > 900_000_000 || lon_e7.unsigned_abs() > 1_800_000_000 {
        return Err(pbf_err(
            path,
            format!("node {id} has coordinates out of range ({lat_e7}e-7, {lon_e7}e-7)"),
        ));
    }
    nodes.push(id, lat_e7, lon_e7).map_err(|cap| {
        pbf_err(
            path,
            format!("more than {cap} nodes (GENMAPPING_MAX_OSM_NODES raises the cap)"),
        )
    })?;
    stats.nodes_read += 1;
    Ok(())
}

/// Element of OSM XML whose children we care about.
enum Open {
    /// `<osm>` or an element whose content is ignored.
    Other,
    /// A `<way>` being read, if its children matter.
    Way(Option<PendingWay>),
}

#[derive(Default)]
struct PendingWay {
    id: i64,
    refs: Vec<i64>,
    highway: Option<String>,
    name: Option<String>,
}

/// Parses OSM XML held in memory (an Overpass response, a cached tile); `label` names it in errors.
pub(crate) fn parse_xml(
    label: &Path,
    bytes: &[u8],
    highways: &HashSet<String>,
) -> Result<Extract, OsmError> {
    let mut nodes = NodeTable::default();
    let mut raw = Vec::new();
    let mut stats = LoadStats::default();
    read_xml(label, bytes, highways, &mut nodes, &mut raw, &mut stats)?;
    nodes.finish();
    let ways = resolve(raw, &nodes, &mut stats);
    Ok(Extract {
        ways,
        stats,
        format: MapFormat::Xml,
    })
}

fn read_xml(
    path: &Path,
    input: impl std::io::BufRead,
    highways: &HashSet<String>,
    nodes: &mut NodeTable,
    ways: &mut Vec<RawWay>,
    stats: &mut LoadStats,
) -> Result<(), OsmError> {
    let mut reader = quick_xml::Reader::from_reader(input);
    let mut buf = Vec::new();
    let mut stack: Vec<Open> = Vec::new();
    let mut saw_root = false;
    let mut ways_in = WaySink {
        highways,
        ways,
        stats,
    };
    loop {
        let pos = reader.buffer_position();
        let err = |reason: String| OsmError::Xml {
            path: path.to_path_buf(),
            position: pos,
            reason,
        };
        let event = reader
            .read_event_into(&mut buf)
            .map_err(|e| OsmError::Xml {
                path: path.to_path_buf(),
                position: reader.error_position(),
                reason: e.to_string(),
            })?;
        match event {
            Event::Start(ref e) | Event::Empty(ref e) => {
                let empty = matches!(event, Event::Empty(_));
                let name = e.name();
                let name = name.as_ref();
                let open = match stack.len() {
                    0 => {
                        open_root(name, &mut saw_root, &err)?;
                        Open::Other
                    }
                    1 => top_level(e, name, nodes, ways_in.stats, &err)?,
                    _ => {
                        if let Some(Open::Way(Some(w))) = stack.last_mut() {
                            way_child(w, e, name, &err)?;
                        }
                        Open::Other
                    }
                };
                if empty {
                    // `<way id="…"/>`: a way without nodes still counts as read.
                    if let Open::Way(w) = open {
                        ways_in.finish(w);
                    }
                } else {
                    stack.push(open);
                }
            }
            Event::End(_) => {
                // quick-xml has already checked that the end tag matches the open one.
                if let Some(Open::Way(w)) = stack.pop() {
                    ways_in.finish(w);
                }
            }
            Event::Text(ref t) => {
                if stack.is_empty() && t.iter().any(|b| !b.is_ascii_whitespace()) {
                    return Err(err("text outside the <osm> root element".into()));
                }
            }
            Event::CData(_) | Event::GeneralRef(_) => {
                if stack.is_empty() {
                    return Err(err("content outside the <osm> root element".into()));
                }
            }
            Event::Eof => {
                if !stack.is_empty() {
                    return Err(err(format!(
                        "unexpected end of file with {} element(s) still open (truncated?)",
                        stack.len()
                    )));
                }
                if !saw_root {
                    return Err(err("no <osm> root element".into()));
                }
                return Ok(());
            }
            Event::Comment(_) | Event::Decl(_) | Event::PI(_) | Event::DocType(_) => {}
        }
        buf.clear();
    }
}

/// Checks the root element `name`: the first, and `<osm>`.
fn open_root(
    name: &[u8],
    saw_root: &mut bool,
    err: &impl Fn(String) -> OsmError,
) -> Result<(), OsmError> {
    if *saw_root {
        return Err(err("a second root element".into()));
    }
    if name != b"osm" {
        return Err(err(format!(
            "root element is <{}>, expected <osm>",
            String::from_utf8_lossy(name)
        )));
    }
    *saw_root = true;
    Ok(())
}

/// Reads a child `name` of the root: a node is stored, a way is opened to read its children.
fn top_level(
    e: &BytesStart<'_>,
    name: &[u8],
    nodes: &mut NodeTable,
    stats: &mut LoadStats,
    err: &impl Fn(String) -> OsmError,
) -> Result<Open, OsmError> {
    Ok(match name {
        b"node" => {
            let (id, lat, lon) = node_attrs(e).map_err(err)?;
            nodes.push(id, lat, lon).map_err(|cap| {
                err(format!(
                    "more than {cap} nodes (GENMAPPING_MAX_OSM_NODES raises \
                     the cap)"
                ))
            })?;
            stats.nodes_read += 1;
            Open::Other
        }
        b"way" => {
            let id = int_attr(e, b"id").map_err(err)?;
            Open::Way(Some(PendingWay {
                id,
                ..PendingWay::default()
            }))
        }
        _ => Open::Other,
    })
}

/// Reads child `name` of way `w`: a node reference or a `highway`/`name` tag.
fn way_child(
    w: &mut PendingWay,
    e: &BytesStart<'_>,
    name: &[u8],
    err: &impl Fn(String) -> OsmError,
) -> Result<(), OsmError> {
    match name {
        b"nd" => {
            if w.refs.len() >= max_osm_nodes() {
                return Err(err(format!(
                    "way {} refers to more than {} nodes",
                    w.id,
                    max_osm_nodes()
                )));
            }
            w.refs.push(int_attr(e, b"ref").map_err(err)?)
        }
        b"tag" => {
            let k = str_attr(e, b"k").map_err(err)?;
            if k == "highway" || k == "name" {
                let v = str_attr(e, b"v").map_err(err)?;
                if k == "highway" {
                    w.highway = Some(v);
                } else {
                    w.name = Some(v);
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// Collects finished XML ways, applying the highway filter.
struct WaySink<'a> {
    highways: &'a HashSet<String>,
    ways: &'a mut Vec<RawWay>,
    stats: &'a mut LoadStats,
}

impl WaySink<'_> {
    fn finish(&mut self, w: Option<PendingWay>) {
        let Some(w) = w else { return };
        self.stats.ways_read += 1;
        if let Some(hw) = w.highway.filter(|h| self.highways.contains(h)) {
            self.ways.push(RawWay {
                id: w.id,
                highway: hw,
                name: w.name,
                refs: w.refs,
            });
        }
    }
}

fn raw_attr<'e>(
    e: &'e BytesStart<'_>,
    key: &[u8],
) -> Result<Option<std::borrow::Cow<'e, [u8]>>, String> {
    for a in e.attributes() {
        let a = a.map_err(|x| format!("bad attribute: {x}"))?;
        if a.key.as_ref() == key {
            return Ok(Some(a.value));
        }
    }
    Ok(None)
}

fn tag_name(e: &BytesStart<'_>) -> String {
    String::from_utf8_lossy(e.name().as_ref()).into_owned()
}

fn required<'e>(e: &'e BytesStart<'_>, key: &[u8]) -> Result<std::borrow::Cow<'e, [u8]>, String> {
    raw_attr(e, key)?.ok_or_else(|| {
        format!(
            "<{}> without a {} attribute",
            tag_name(e),
            String::from_utf8_lossy(key)
        )
    })
}

fn int_attr(e: &BytesStart<'_>, key: &[u8]) -> Result<i64, String> {
    let v = required(e, key)?;
    std::str::from_utf8(&v)
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .ok_or_else(|| {
            format!(
                "<{}> {}=\"{}\" is not an integer",
                tag_name(e),
                String::from_utf8_lossy(key),
                String::from_utf8_lossy(&v)
            )
        })
}

fn str_attr(e: &BytesStart<'_>, key: &[u8]) -> Result<String, String> {
    for a in e.attributes() {
        let a = a.map_err(|x| format!("bad attribute: {x}"))?;
        if a.key.as_ref() == key {
            return a
                .unescape_value()
                .map(|v| v.into_owned())
                .map_err(|x| format!("bad attribute value: {x}"));
        }
    }
    Err(format!(
        "<{}> without a {} attribute",
        tag_name(e),
        String::from_utf8_lossy(key)
    ))
}

/// A coordinate attribute in 1e-7 degrees, rounded like osmium and the PBF writers do.
fn coord_attr(e: &BytesStart<'_>, key: &[u8], limit: f64) -> Result<i32, String> {
    let v = required(e, key)?;
    let deg: Option<f64> = std::str::from_utf8(&v)
        .ok()
        .and_then(|s| s.trim().parse().ok());
    match deg {
        Some(d) if d.is_finite() && d.abs() <= limit => Ok((d * 1e7).round() as i32),
        _ => Err(format!(
            "<{}> {}=\"{}\" is not a coordinate in [−{limit}, {limit}]",
            tag_name(e),
            String::from_utf8_lossy(key),
            String::from_utf8_lossy(&v)
        )),
    }
}

fn node_attrs(e: &BytesStart<'_>) -> Result<(i64, i32, i32), String> {
    Ok((
        int_attr(e, b"id")?,
        coord_attr(e, b"lat", 90.0)?,
        coord_attr(e, b"lon", 180.0)?,
    ))
}

/// Resolves node references; missing nodes are dropped from their way (and counted).
fn resolve(raw: Vec<RawWay>, nodes: &NodeTable, stats: &mut LoadStats) -> Vec<OsmWay> {
    let mut out = Vec::with_capacity(raw.len());
    for w in raw {
        let mut node_ids = Vec::with_capacity(w.refs.len());
        let mut coords = Vec::with_capacity(w.refs.len());
        for r in w.refs {
            match nodes.get(r) {
                Some(c) => {
                    node_ids.push(r);
                    coords.push(c);
                }
                None => stats.missing_node_refs += 1,
            }
        }
        if coords.len() < 2 {
            stats.ways_too_short += 1;
            continue;
        }
        out.push(OsmWay {
            id: w.id,
            highway: w.highway,
            name: w.name,
            node_ids,
            coords,
        });
    }
    // Way order is the file's; sort by id so both formats (and any writer's order) agree.
    out.sort_by_key(|w| w.id);
    stats.ways_kept = out.len();
    out
}

impl Extract {
    /// The way with `id`, if kept.
    #[cfg(test)]
    pub(crate) fn way(&self, id: i64) -> Option<&OsmWay> {
        self.ways.iter().find(|w| w.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::path::PathBuf;

    fn filter() -> HashSet<String> {
        super::super::DEFAULT_HIGHWAYS
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.path().join(name);
        let mut f = File::create(&p).unwrap();
        f.write_all(bytes).unwrap();
        p
    }

    const SMALL: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6">
  <bounds minlat="60" minlon="24" maxlat="61" maxlon="25"/>
  <node id="1" lat="60.1000000" lon="24.9000000"/>
  <node id="2" lat="60.1001" lon="24.9001">
    <tag k="highway" v="crossing"/>
  </node>
  <node id="3" lat="60.1002" lon="24.9002"/>
  <way id="10">
    <nd ref="1"/><nd ref="2"/><nd ref="99"/><nd ref="3"/>
    <tag k="highway" v="residential"/>
    <tag k="name" v="K&amp;K katu"/>
  </way>
  <way id="11">
    <nd ref="1"/><nd ref="3"/>
    <tag k="highway" v="footway"/>
  </way>
  <way id="12">
    <nd ref="98"/><nd ref="3"/>
    <tag k="highway" v="primary"/>
  </way>
  <way id="13"/>
  <relation id="5"><member type="way" ref="10" role=""/><tag k="type" v="route"/></relation>
</osm>
"#;

    #[test]
    fn xml_keeps_drivable_ways_and_counts_missing_nodes() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(&dir, "small.osm", SMALL.as_bytes());
        let x = load(&p, &filter()).unwrap();
        assert_eq!(x.format, MapFormat::Xml);
        assert_eq!(x.ways.len(), 1);
        let w = x.way(10).unwrap();
        assert_eq!(w.highway, "residential");
        assert_eq!(w.name.as_deref(), Some("K&K katu"));
        assert_eq!(w.node_ids, vec![1, 2, 3]);
        assert_eq!(w.coords[1], LatLon::new(60.1001, 24.9001));
        assert_eq!(
            x.stats,
            LoadStats {
                nodes_read: 3,
                ways_read: 4,
                ways_kept: 1,
                missing_node_refs: 2,
                ways_too_short: 1,
            }
        );
    }

    #[test]
    fn bad_xml_is_a_typed_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let cases: [(&str, &[u8], &str); 6] = [
            (
                "unclosed.osm",
                b"<osm><node id=\"1\" lat=\"1\" lon=\"2\"/><way id=\"3\">",
                "still open",
            ),
            ("garbage.osm", b"<<<>>> not xml at all", ""),
            ("text.osm", b"hello world", "outside the <osm> root"),
            ("wrongroot.osm", b"<html><body/></html>", "expected <osm>"),
            (
                "badlat.osm",
                b"<osm><node id=\"1\" lat=\"x\" lon=\"2\"/></osm>",
                "not a coordinate",
            ),
            ("mismatch.osm", b"<osm><way id=\"1\"></node></osm>", ""),
        ];
        for (name, bytes, why) in cases {
            let p = write(&dir, name, bytes);
            let e = load(&p, &filter()).expect_err(name);
            let msg = e.to_string();
            assert!(msg.contains(name), "{msg}");
            assert!(msg.contains(why), "{msg}");
        }
    }

    #[test]
    fn format_is_chosen_by_content_then_extension() {
        let p = Path::new("x.bin");
        assert_eq!(detect_format(p, b"  \n<?xml").unwrap(), MapFormat::Xml);
        assert_eq!(
            detect_format(Path::new("a.osm.pbf"), b"\0\0\0\x0e\x0a\x09OSMHeader").unwrap(),
            MapFormat::Pbf
        );
        assert_eq!(
            detect_format(Path::new("a.osm.pbf"), b"junk").unwrap(),
            MapFormat::Pbf
        );
        assert!(detect_format(p, b"junk").is_err());
        assert!(detect_format(Path::new("a.osm"), b"").is_err());
    }
}
