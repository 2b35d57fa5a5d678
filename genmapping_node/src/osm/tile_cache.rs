//! The disk cache of fetched tiles: one file per tile, written atomically, checksummed, and
//! bounded in size with least-recently-used eviction.
//!
//! File layout, `<root>/<z>/<x>/<y>.osm.gmt`: a few text header lines, a blank line, then the
//! payload (the OSM XML as fetched):
//!
//! ```text
//! genmapping-tile 1
//! tile 15/18653/9484
//! source https://overpass.example/api/interpreter
//! fetched 1712345678.250
//! bytes 48213
//! fnv1a64 9c1f0e3a5b7d2c41
//!
//! <?xml …
//! ```
//!
//! The checksum covers everything before its own line and the payload, so a truncated, padded or
//! bit-flipped file (header or body) is detected, discarded and fetched again, never parsed into
//! a wrong map. The file's modification time is its last access time (set on every hit), which
//! survives restarts and is shared by processes using the same cache.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use super::tile_error::TileError;
use super::tiles::TileId;

const MAGIC: &str = "genmapping-tile 1";
const SUFFIX: &str = ".osm.gmt";

/// Default size bound of the cache: 512 MiB.
pub const DEFAULT_CACHE_MAX_BYTES: u64 = 512 << 20;

/// A tile read back from the cache.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CachedTile {
    /// The payload (OSM XML) exactly as stored.
    pub payload: Vec<u8>,
    /// Where it was fetched from (a URL).
    pub source: String,
    /// When it was fetched.
    pub fetched: SystemTime,
    /// The cache file.
    pub path: PathBuf,
}

/// What a cache look-up found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheLookup {
    /// A valid file.
    Hit(CachedTile),
    /// No file for the tile.
    Miss,
    /// A file that failed its checks; it has been deleted.
    Discarded {
        /// The deleted file.
        path: PathBuf,
        /// What was wrong with it.
        reason: String,
    },
}

/// One cache file as seen by eviction.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CacheEntry {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its last access (the file's modification time).
    pub accessed: SystemTime,
}

/// The on-disk tile cache.
#[derive(Debug)]
pub struct DiskCache {
    root: PathBuf,
    max_bytes: u64,
    /// Last access time handed out: access times are kept strictly increasing within a process
    /// so the LRU order of two accesses in the same clock tick is still their real order.
    clock: Mutex<SystemTime>,
}

/// FNV-1a, 64 bit: any single changed byte changes the hash (each step is a bijection of the
/// state), which is what detecting a damaged file needs; this is not a defence against forgery.
fn fnv1a64(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for &b in *p {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

impl DiskCache {
    /// `$XDG_CACHE_HOME/genmapping`, else `~/.cache/genmapping`; `None` without either variable.
    pub fn default_dir() -> Option<PathBuf> {
        let from = |var: &str| {
            std::env::var_os(var)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        from("XDG_CACHE_HOME")
            .filter(|p| p.is_absolute())
            .map(|p| p.join("genmapping"))
            .or_else(|| from("HOME").map(|h| h.join(".cache").join("genmapping")))
    }

    /// A cache rooted at `root` (created when first written), holding at most `max_bytes`.
    pub fn new(root: impl Into<PathBuf>, max_bytes: u64) -> Self {
        Self {
            root: root.into(),
            max_bytes,
            clock: Mutex::new(UNIX_EPOCH),
        }
    }

    /// The cache folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The size bound in bytes.
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// The file that holds `tile`.
    pub fn path_of(&self, tile: TileId) -> PathBuf {
        self.root
            .join(tile.z.to_string())
            .join(tile.x.to_string())
            .join(format!("{}{SUFFIX}", tile.y))
    }

    /// A fresh access time, later than any this cache handed out before.
    fn now(&self) -> SystemTime {
        let mut last = self.clock.lock().unwrap_or_else(|p| p.into_inner());
        let mut t = SystemTime::now();
        if t <= *last {
            t = *last + Duration::from_micros(1);
        }
        *last = t;
        t
    }

    fn touch(&self, path: &Path) {
        let t = self.now();
        let result = fs::File::options()
            .write(true)
            .open(path)
            .and_then(|f| f.set_modified(t));
        if let Err(e) = result {
            // Only the LRU order suffers; the tile itself is fine.
            tracing::debug!(file = %path.display(), error = %e, "cannot update the access time");
        }
    }

    /// Reads `tile`, checking the file; a damaged file is deleted and reported as discarded.
    pub fn get(&self, tile: TileId) -> Result<CacheLookup, TileError> {
        let path = self.path_of(tile);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(CacheLookup::Miss),
            Err(error) => return Err(TileError::Io { path, error }),
        };
        match decode(tile, &bytes) {
            Ok((source, fetched, payload)) => {
                self.touch(&path);
                Ok(CacheLookup::Hit(CachedTile {
                    payload: payload.to_vec(),
                    source,
                    fetched,
                    path,
                }))
            }
            Err(reason) => {
                tracing::warn!(file = %path.display(), %tile, %reason, "discarding a damaged cached tile");
                self.discard(&path)?;
                Ok(CacheLookup::Discarded { path, reason })
            }
        }
    }

    /// Deletes a cache file (a file already gone is fine).
    pub fn discard(&self, path: &Path) -> Result<(), TileError> {
        match fs::remove_file(path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(error) => Err(TileError::Io {
                path: path.to_path_buf(),
                error,
            }),
        }
    }

    /// Stores `payload` for `tile` atomically (temporary file in the same folder, then rename),
    /// then evicts least recently used files until the cache is under its bound.
    pub fn put(&self, tile: TileId, source: &str, payload: &[u8]) -> Result<PathBuf, TileError> {
        let path = self.path_of(tile);
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |error| TileError::Io { path: p, error }
        };
        let dir = path.parent().unwrap_or(&self.root);
        fs::create_dir_all(dir).map_err(io(dir))?;
        let fetched = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        // A newline in the source would break the header; URLs have none, but be safe.
        let source = source.replace(['\n', '\r'], " ");
        let head = format!(
            "{MAGIC}\ntile {tile}\nsource {source}\nfetched {}.{:03}\nbytes {}\n",
            fetched.as_secs(),
            fetched.subsec_millis(),
            payload.len()
        );
        let sum = fnv1a64(&[head.as_bytes(), payload]);
        let mut tmp = tempfile::Builder::new()
            .prefix(".tile-")
            .suffix(".tmp")
            .tempfile_in(dir)
            .map_err(io(dir))?;
        tmp.write_all(head.as_bytes())
            .and_then(|()| write!(tmp, "fnv1a64 {sum:016x}\n\n"))
            .and_then(|()| tmp.write_all(payload))
            .and_then(|()| tmp.as_file().sync_all())
            .map_err(io(tmp.path()))?;
        tmp.persist(&path).map_err(|e| TileError::Io {
            path: path.clone(),
            error: e.error,
        })?;
        self.touch(&path);
        self.evict(Some(&path))?;
        Ok(path)
    }

    /// Every cache file with its size and last access, oldest access first.
    pub fn entries(&self) -> Result<Vec<CacheEntry>, TileError> {
        let mut out = Vec::new();
        walk(&self.root, 0, &mut out)?;
        out.sort_by(|a, b| a.accessed.cmp(&b.accessed).then(a.path.cmp(&b.path)));
        Ok(out)
    }

    /// Total size of the cache files in bytes.
    pub fn total_bytes(&self) -> Result<u64, TileError> {
        Ok(self.entries()?.iter().map(|e| e.bytes).sum())
    }

    /// Deletes least recently used files until the total is at most the bound; `keep` (the file
    /// just written) is never deleted, so a bound smaller than one tile still caches that tile.
    /// Returns the deleted files.
    pub fn evict(&self, keep: Option<&Path>) -> Result<Vec<PathBuf>, TileError> {
        let entries = self.entries()?;
        let mut total: u64 = entries.iter().map(|e| e.bytes).sum();
        let mut removed = Vec::new();
        for e in entries {
            if total <= self.max_bytes {
                break;
            }
            if keep == Some(e.path.as_path()) {
                continue;
            }
            self.discard(&e.path)?;
            total -= e.bytes;
            tracing::debug!(file = %e.path.display(), "evicted from the tile cache");
            removed.push(e.path);
        }
        Ok(removed)
    }
}

/// Collects `*.osm.gmt` files below `dir` (the z/x/ levels).
fn walk(dir: &Path, depth: usize, out: &mut Vec<CacheEntry>) -> Result<(), TileError> {
    let rd = match fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(error) => {
            return Err(TileError::Io {
                path: dir.to_path_buf(),
                error,
            });
        }
    };
    for entry in rd.flatten() {
        let path = entry.path();
        let Ok(meta) = entry.metadata() else { continue };
        if meta.is_dir() && depth < 2 {
            walk(&path, depth + 1, out)?;
        } else if meta.is_file() && path.to_string_lossy().ends_with(SUFFIX) {
            out.push(CacheEntry {
                path,
                bytes: meta.len(),
                accessed: meta.modified().unwrap_or(UNIX_EPOCH),
            });
        }
    }
    Ok(())
}

/// Checks and splits a cache file into (source, fetch time, payload); `Err` says what is wrong.
fn decode(tile: TileId, bytes: &[u8]) -> Result<(String, SystemTime, &[u8]), String> {
    // The header is short; find the blank line that ends it within the first few KiB.
    let end = bytes
        .windows(2)
        .take(8192)
        .position(|w| w == b"\n\n")
        .ok_or("no header (empty or truncated file)")?;
    let head = std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not UTF-8")?;
    let payload = &bytes[end + 2..];
    let mut lines = head.split('\n');
    if lines.next() != Some(MAGIC) {
        return Err("not a genmapping tile file (bad first line)".into());
    }
    let mut field = |key: &str| -> Result<&str, String> {
        lines
            .next()
            .and_then(|l| l.strip_prefix(key))
            .and_then(|l| l.strip_prefix(' '))
            .ok_or_else(|| format!("header line `{key}` missing or damaged"))
    };
    let t = field("tile")?;
    if t != tile.to_string() {
        return Err(format!("file holds tile {t}, expected {tile}"));
    }
    let source = field("source")?.to_owned();
    let fetched: f64 = field("fetched")?
        .parse()
        .map_err(|_| "fetch time is not a number")?;
    let len: usize = field("bytes")?
        .parse()
        .map_err(|_| "payload length is not a number")?;
    let sum_line = field("fnv1a64")?;
    if payload.len() != len {
        return Err(format!(
            "payload is {} bytes, header says {len} (truncated or padded)",
            payload.len()
        ));
    }
    // Everything up to and including the `bytes` line is covered, as written by `put`.
    let covered = head.len() - sum_line.len() - "fnv1a64 ".len();
    let actual = format!("{:016x}", fnv1a64(&[&bytes[..covered], payload]));
    // Compared as text, exactly as `put` writes it, so even a changed letter case is a change.
    if sum_line != actual {
        return Err(format!(
            "checksum mismatch (stored {sum_line}, computed {actual})"
        ));
    }
    // Checked: `Duration::from_secs_f64` and `SystemTime + Duration` panic on a time no
    // clock can hold, and the file decides the number.
    let fetched = Duration::try_from_secs_f64(fetched)
        .ok()
        .and_then(|d| UNIX_EPOCH.checked_add(d))
        .filter(|t| {
            t.duration_since(SystemTime::now())
                .map_or(true, |ahead| ahead < Duration::from_secs(86_400))
        })
        .ok_or_else(|| format!("fetch time {fetched} is out of range or in the future"))?;
    Ok((source, fetched, payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tile(y: u32) -> TileId {
        TileId::new(15, 18653, y).unwrap()
    }

    #[test]
    fn a_stored_tile_reads_back_with_its_source() {
        let dir = tempfile::tempdir().unwrap();
        let c = DiskCache::new(dir.path(), 1 << 20);
        let p = c.put(tile(1), "http://127.0.0.1:1/api", b"<osm/>").unwrap();
        assert_eq!(p, dir.path().join("15/18653/1.osm.gmt"));
        let CacheLookup::Hit(h) = c.get(tile(1)).unwrap() else {
            panic!("miss")
        };
        assert_eq!(h.payload, b"<osm/>");
        assert_eq!(h.source, "http://127.0.0.1:1/api");
        assert!(SystemTime::now().duration_since(h.fetched).unwrap() < Duration::from_secs(60));
        assert_eq!(c.get(tile(2)).unwrap(), CacheLookup::Miss);
        // No temporary files are left behind.
        let names: Vec<_> = fs::read_dir(dir.path().join("15/18653"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("1.osm.gmt")]);
    }

    #[test]
    fn a_fetch_time_no_clock_can_hold_is_an_error_not_a_panic() {
        for fetched in [
            "1e30",
            "18446744073709551616",
            "-5",
            "inf",
            "4102444800.000",
        ] {
            let head = format!(
                "{MAGIC}\ntile {}\nsource s\nfetched {fetched}\nbytes 6\n",
                tile(1)
            );
            let sum = fnv1a64(&[head.as_bytes(), b"<osm/>"]);
            let bytes = format!("{head}fnv1a64 {sum:016x}\n\n<osm/>");
            let err = decode(tile(1), bytes.as_bytes()).unwrap_err();
            assert!(err.contains("fetch time"), "{fetched}: {err}");
        }
    }

    #[test]
    fn every_single_byte_flip_and_every_truncation_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        let c = DiskCache::new(dir.path(), 1 << 20);
        let p = c.put(tile(1), "http://x", b"<osm><node/></osm>").unwrap();
        let good = fs::read(&p).unwrap();
        for i in 0..good.len() {
            let mut bad = good.clone();
            bad[i] ^= 0x20;
            assert!(decode(tile(1), &bad).is_err(), "flip at byte {i} not seen");
        }
        for n in 0..good.len() {
            assert!(decode(tile(1), &good[..n]).is_err(), "cut at {n} not seen");
        }
        // Wrong tile name (a file copied under another name) is refused too.
        assert!(decode(tile(2), &good).unwrap_err().contains("expected"));
        // The damaged file is deleted by `get`.
        fs::write(&p, &good[..good.len() - 3]).unwrap();
        assert!(matches!(
            c.get(tile(1)).unwrap(),
            CacheLookup::Discarded { .. }
        ));
        assert!(!p.exists());
    }
}
