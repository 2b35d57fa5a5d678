//! The tile manager: which OSM tiles are around the vehicle, where they come from, background
//! prefetch, and the prior raster drawn from whatever tiles are present now.
//!
//! Sources, in order: a local extract (cut into tiles in memory on load), a local tile folder
//! (`<dir>/<z>/<x>/<y>.osm` or `.osm.pbf`), the disk cache, and the Overpass API (off by
//! default; its answers go to the cache). Everything but the in-memory extract is read by
//! worker threads, so [`TileManager::rasterize`] never waits on a disk or the network: it draws
//! what is present and says whether that was the whole patch.

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;

use super::extract;
use super::geodesy::{EnuFrame, LatLon};
use super::overpass::{self, OverpassClient, OverpassConfig};
use super::raster::query_radius;
use super::tile_cache::{CacheLookup, DEFAULT_CACHE_MAX_BYTES, DiskCache};
use super::tile_error::TileError;
use super::tiles::{self, DEFAULT_ZOOM, MAX_ZOOM, TileId};
use super::{EgoPose, OsmError, OsmMap, OsmPriorConfig, OsmRaster, OsmWay};
use crate::grid::BevGrid;

/// Where tiles come from; every source is optional and they are tried in field order.
#[derive(Debug, Clone, PartialEq)]
pub struct TileSourceConfig {
    /// Zoom level of the tile scheme.
    pub zoom: u8,
    /// A local extract (`.osm.pbf` or `.osm`), cut into tiles in memory on load.
    pub extract: Option<PathBuf>,
    /// A tile folder laid out `<dir>/<z>/<x>/<y>.osm` or `.osm.pbf`.
    pub tile_dir: Option<PathBuf>,
    /// The disk cache; `None` means the default folder, used only when `online` is set.
    pub cache_dir: Option<PathBuf>,
    /// Size bound of the disk cache in bytes.
    pub cache_max_bytes: u64,
    /// The Overpass source; off (`None`) by default.
    pub online: Option<OverpassConfig>,
    /// Prefetch reaches this far ahead along the heading, in metres.
    pub lookahead_m: f64,
    /// Worker threads reading and fetching tiles.
    pub fetch_threads: usize,
    /// A missing tile is tried again when wanted after this long; a failed one after this long
    /// doubled for each failed attempt (up to 16 times as long).
    pub retry_failed_after: Duration,
    /// Tiles kept in memory (besides the extract's); far ones that are no longer wanted go first.
    pub max_tiles_in_memory: usize,
}

impl Default for TileSourceConfig {
    /// No sources; z = 15, 512 MiB cache, 300 m look-ahead, 2 workers, retry after 30 s.
    fn default() -> Self {
        Self {
            zoom: DEFAULT_ZOOM,
            extract: None,
            tile_dir: None,
            cache_dir: None,
            cache_max_bytes: DEFAULT_CACHE_MAX_BYTES,
            online: None,
            lookahead_m: 300.0,
            fetch_threads: 2,
            retry_failed_after: Duration::from_secs(30),
            max_tiles_in_memory: 256,
        }
    }
}

/// The state of one tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TileState {
    /// Loaded and used for rasters.
    Present,
    /// Queued or being read/fetched.
    Pending,
    /// No source has it (or it was never asked for).
    Missing,
    /// A source tried and failed; see the last error.
    Failed,
}

/// Where a present tile came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TileOrigin {
    /// Cut from the local extract.
    Extract(PathBuf),
    /// Read from the tile folder.
    TileDir(PathBuf),
    /// Read from the disk cache.
    Cache(PathBuf),
    /// Fetched from this Overpass URL (and written to the cache).
    Online(String),
}

impl TileOrigin {
    /// The source it names.
    pub fn kind(&self) -> SourceKind {
        match self {
            TileOrigin::Extract(_) => SourceKind::Extract,
            TileOrigin::TileDir(_) => SourceKind::TileDir,
            TileOrigin::Cache(_) => SourceKind::Cache,
            TileOrigin::Online(_) => SourceKind::Overpass,
        }
    }
}

/// What the manager knows about one tile (for diagnostics).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TileStatus {
    /// The tile.
    pub tile: TileId,
    /// Its state.
    pub state: TileState,
    /// Its source, when present.
    pub origin: Option<TileOrigin>,
    /// Number of drivable ways in it, when present.
    pub ways: usize,
    /// The last error or reason it is missing, if any.
    pub last_error: Option<String>,
    /// How many times workers tried to get it.
    pub attempts: u32,
}

/// Counts of tiles by state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TileSummary {
    /// Present tiles.
    pub present: usize,
    /// Pending tiles.
    pub pending: usize,
    /// Missing tiles.
    pub missing: usize,
    /// Failed tiles.
    pub failed: usize,
}

/// A prior raster drawn from tiles, with what it lacked.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledRaster {
    /// The raster of the present tiles' ways.
    pub raster: OsmRaster,
    /// True when a tile of the patch was not present (the raster may lack roads).
    pub partial: bool,
    /// The tiles the patch touches, nearest first.
    pub tiles: Vec<TileId>,
    /// Status of those of them that were not present.
    pub missing: Vec<TileStatus>,
    /// Per cell (raster layout), whether it lies in a tile that was not present; `None` when
    /// every tile of the patch was.
    pub unknown: Option<Vec<bool>>,
}

/// A tile source, as the diagnostics name them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// The local extract.
    Extract,
    /// The local tile folder.
    TileDir,
    /// The disk cache.
    Cache,
    /// The Overpass API.
    Overpass,
}

impl SourceKind {
    /// Every source, in the order they are asked.
    const ALL: [SourceKind; 4] = [
        SourceKind::Extract,
        SourceKind::TileDir,
        SourceKind::Cache,
        SourceKind::Overpass,
    ];

    /// The name used in diagnostics and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            SourceKind::Extract => "extract",
            SourceKind::TileDir => "tile folder",
            SourceKind::Cache => "cache",
            SourceKind::Overpass => "overpass",
        }
    }
}

/// What one configured source has done (for diagnostics).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceReport {
    /// Which source.
    pub kind: SourceKind,
    /// Its file, folder or URL.
    pub location: String,
    /// Tiles in memory that came from it.
    pub present: usize,
    /// Reads or fetches of it that failed.
    pub failures: u64,
    /// The last of those failures.
    pub last_error: Option<String>,
    /// When it happened.
    pub last_failure_at: Option<Instant>,
}

#[derive(Debug, Default, Clone)]
struct SourceCounters {
    failures: u64,
    last_error: Option<String>,
    last_failure_at: Option<Instant>,
}

#[derive(Debug)]
struct TileData {
    ways: Vec<OsmWay>,
    origin: TileOrigin,
}

#[derive(Debug)]
enum Slot {
    Queued,
    InFlight,
    Present(Arc<TileData>),
    Failed,
    Missing,
}

#[derive(Debug)]
struct Entry {
    slot: Slot,
    last_error: Option<String>,
    attempts: u32,
    settled_at: Option<Instant>,
}

#[derive(Debug, Default)]
struct State {
    entries: HashMap<TileId, Entry>,
    queue: VecDeque<TileId>,
    wanted: HashSet<TileId>,
    latest_fix: Option<LatLon>,
}

/// The extract, cut into tiles.
#[derive(Debug)]
struct ExtractTiles {
    tiles: HashMap<TileId, Arc<TileData>>,
    /// Tile range (x0, x1, y0, y1) of the extract's bounding box: tiles inside are answered by
    /// the extract (empty when it has no roads there), tiles outside go to the other sources.
    range: (u32, u32, u32, u32),
    empty: Arc<TileData>,
}

#[derive(Debug)]
struct Shared {
    config: TileSourceConfig,
    highways: HashSet<String>,
    extract: Option<ExtractTiles>,
    cache: Option<DiskCache>,
    client: Option<OverpassClient>,
    state: Mutex<State>,
    cv: Condvar,
    stop: Arc<AtomicBool>,
    /// Failures per source, indexed by [`SourceKind`] (the extract, in memory, never fails).
    counters: Mutex<[SourceCounters; 4]>,
}

type UnionKey = Vec<(TileId, usize)>;

/// Owns the tile sources, the worker threads and the in-memory tiles.
#[derive(Debug)]
pub struct TileManager {
    shared: Arc<Shared>,
    prior: OsmPriorConfig,
    workers: Vec<JoinHandle<()>>,
    /// The map of the last patch's tiles, reused while the same tiles are present.
    union: Mutex<Option<(UnionKey, Arc<OsmMap>)>>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A worker that panicked leaves consistent data (every update is one assignment).
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn extract_tile(&self, tile: TileId) -> Option<Arc<TileData>> {
        let x = self.extract.as_ref()?;
        let (x0, x1, y0, y1) = x.range;
        if tile.z != self.config.zoom
            || !(x0..=x1).contains(&tile.x)
            || !(y0..=y1).contains(&tile.y)
        {
            return None;
        }
        Some(
            x.tiles
                .get(&tile)
                .cloned()
                .unwrap_or_else(|| x.empty.clone()),
        )
    }

    /// Makes sure `tile` is present or on its way; `urgent` tiles go to the front of the queue.
    fn want(&self, st: &mut State, tile: TileId, urgent: bool) {
        if let Some(data) = self.extract_tile(tile) {
            st.entries.entry(tile).or_insert_with(|| Entry {
                slot: Slot::Present(data),
                last_error: None,
                attempts: 0,
                settled_at: Some(Instant::now()),
            });
            return;
        }
        let retry = self.config.retry_failed_after;
        let requeue = match st.entries.get(&tile) {
            None => true,
            Some(e) => match e.slot {
                Slot::Queued => {
                    if urgent {
                        st.queue.retain(|t| *t != tile);
                        st.queue.push_front(tile);
                    }
                    false
                }
                Slot::InFlight | Slot::Present(_) => false,
                // A failing source is asked again ever less often (doubling up to 16×), so a
                // server that is down is not hammered by every frame.
                Slot::Failed => {
                    let backoff = retry.saturating_mul(1 << e.attempts.saturating_sub(1).min(4));
                    e.settled_at.is_none_or(|t| t.elapsed() >= backoff)
                }
                Slot::Missing => e.settled_at.is_none_or(|t| t.elapsed() >= retry),
            },
        };
        if requeue {
            let e = st.entries.entry(tile).or_insert(Entry {
                slot: Slot::Queued,
                last_error: None,
                attempts: 0,
                settled_at: None,
            });
            e.slot = Slot::Queued;
            if urgent {
                st.queue.push_front(tile);
            } else {
                st.queue.push_back(tile);
            }
            self.cv.notify_all();
        }
    }

    /// Counts a failure of `source`.
    fn failed(&self, source: SourceKind, error: &str) {
        let mut all = self.counters.lock().unwrap_or_else(|p| p.into_inner());
        let c = &mut all[source as usize];
        c.failures = c.failures.saturating_add(1);
        c.last_error = Some(error.to_owned());
        c.last_failure_at = Some(Instant::now());
    }

    /// Reads or fetches `tile` from the sources after the extract; the error says why not.
    fn resolve(&self, tile: TileId) -> Result<TileData, (TileState, String)> {
        let mut notes: Vec<String> = Vec::new();
        if let Some(dir) = &self.config.tile_dir {
            let base = dir
                .join(tile.z.to_string())
                .join(tile.x.to_string())
                .join(tile.y.to_string());
            for ext in ["osm.pbf", "osm"] {
                let path = base.with_extension(ext);
                if !path.is_file() {
                    continue;
                }
                match extract::load(&path, &self.highways) {
                    Ok(x) => {
                        return Ok(TileData {
                            ways: x.ways,
                            origin: TileOrigin::TileDir(path),
                        });
                    }
                    Err(e) => {
                        tracing::warn!(%tile, error = %e, "unusable tile file");
                        self.failed(SourceKind::TileDir, &e.to_string());
                        notes.push(e.to_string());
                    }
                }
            }
        }
        if let Some(cache) = &self.cache {
            match cache.get(tile) {
                Ok(CacheLookup::Hit(hit)) => {
                    match overpass::check_response(tile, &hit.source, &hit.payload, &self.highways)
                    {
                        Ok(x) => {
                            return Ok(TileData {
                                ways: x.ways,
                                origin: TileOrigin::Cache(hit.path),
                            });
                        }
                        // Checked before it was stored, so this is damage the checksum missed
                        // or a change of reader: drop the file and fetch again.
                        Err(e) => {
                            tracing::warn!(%tile, error = %e, "discarding an unreadable cached tile");
                            self.failed(SourceKind::Cache, &e.to_string());
                            if let Err(e) = cache.discard(&hit.path) {
                                notes.push(e.to_string());
                            }
                        }
                    }
                }
                Ok(CacheLookup::Miss) => {}
                Ok(CacheLookup::Discarded { reason, .. }) => {
                    self.failed(
                        SourceKind::Cache,
                        &format!("tile {tile}: discarded a damaged entry: {reason}"),
                    );
                }
                Err(e) => {
                    self.failed(SourceKind::Cache, &e.to_string());
                    notes.push(e.to_string());
                }
            }
        }
        if let Some(client) = &self.client {
            match client.fetch(tile, &self.highways, &self.stop) {
                Ok(f) => {
                    let url = client.config().url.clone();
                    if let Some(cache) = &self.cache
                        && let Err(e) = cache.put(tile, &url, &f.bytes)
                    {
                        // The tile is still good for this run; only the next run refetches.
                        tracing::warn!(%tile, error = %e, "cannot write the tile cache");
                        self.failed(SourceKind::Cache, &e.to_string());
                    }
                    return Ok(TileData {
                        ways: f.extract.ways,
                        origin: TileOrigin::Online(url),
                    });
                }
                Err(e) => {
                    tracing::warn!(%tile, error = %e, "tile fetch failed");
                    self.failed(SourceKind::Overpass, &e.to_string());
                    notes.push(e.to_string());
                    return Err((TileState::Failed, notes.join("; ")));
                }
            }
        }
        if notes.is_empty() {
            Err((
                TileState::Missing,
                format!(
                    "tile {tile} is in no local source{}",
                    if self.extract.is_some() || self.config.tile_dir.is_some() {
                        " and online fetching is off"
                    } else {
                        " (none configured) and online fetching is off"
                    }
                ),
            ))
        } else {
            Err((TileState::Failed, notes.join("; ")))
        }
    }

    /// Drops present tiles beyond the memory bound: unwanted ones, farthest from the fix first.
    fn trim(&self, st: &mut State) {
        let max = self.config.max_tiles_in_memory;
        let mut present: Vec<TileId> = st
            .entries
            .iter()
            .filter(|(t, e)| {
                matches!(&e.slot, Slot::Present(d) if !matches!(d.origin, TileOrigin::Extract(_)))
                    && !st.wanted.contains(t)
            })
            .map(|(t, _)| *t)
            .collect();
        let total = st
            .entries
            .values()
            .filter(|e| matches!(&e.slot, Slot::Present(d) if !matches!(d.origin, TileOrigin::Extract(_))))
            .count();
        if total <= max {
            return;
        }
        let Some(fix) = st.latest_fix else { return };
        let (fx, fy) = tiles::tile_xy(fix, self.config.zoom);
        let dist = |t: &TileId| (f64::from(t.x) + 0.5 - fx).hypot(f64::from(t.y) + 0.5 - fy);
        present.sort_by(|a, b| dist(b).total_cmp(&dist(a)));
        for t in present.into_iter().take(total - max) {
            st.entries.remove(&t);
        }
    }
}

fn worker(shared: Arc<Shared>) {
    loop {
        let tile = {
            let mut st = shared.lock();
            loop {
                if shared.stop.load(Ordering::Relaxed) {
                    return;
                }
                if let Some(t) = st.queue.pop_front() {
                    if let Some(e) = st.entries.get_mut(&t)
                        && matches!(e.slot, Slot::Queued)
                    {
                        e.slot = Slot::InFlight;
                        e.attempts += 1;
                        break t;
                    }
                    continue;
                }
                st = shared.cv.wait(st).unwrap_or_else(|p| p.into_inner());
            }
        };
        // A panic while resolving (a parser bug on some tile's data) must settle the tile as
        // failed: a worker that died with the slot in flight would leave it pending forever.
        let outcome =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| shared.resolve(tile)))
                .unwrap_or_else(|_| {
                    Err((
                        TileState::Failed,
                        "resolving the tile panicked (a bug; the tile is left out)".to_owned(),
                    ))
                });
        let mut st = shared.lock();
        let e = st.entries.entry(tile).or_insert(Entry {
            slot: Slot::Missing,
            last_error: None,
            attempts: 1,
            settled_at: None,
        });
        e.settled_at = Some(Instant::now());
        match outcome {
            Ok(data) => {
                tracing::debug!(%tile, ways = data.ways.len(), origin = ?data.origin, "tile present");
                e.slot = Slot::Present(Arc::new(data));
                e.last_error = None;
            }
            Err((state, reason)) => {
                e.slot = if state == TileState::Missing {
                    Slot::Missing
                } else {
                    Slot::Failed
                };
                e.last_error = Some(reason);
            }
        }
        shared.trim(&mut st);
        shared.cv.notify_all();
    }
}

impl TileManager {
    /// Sets up the sources (loading and cutting the extract now) and starts the workers.
    pub fn new(config: TileSourceConfig, prior: OsmPriorConfig) -> Result<Self, TileError> {
        if config.zoom > MAX_ZOOM {
            return Err(TileError::BadConfig(format!(
                "zoom {} is above {MAX_ZOOM}",
                config.zoom
            )));
        }
        if prior.thickness_cells == 0 || prior.thickness_cells > 1000 {
            return Err(TileError::Raster(OsmError::BadThickness(
                prior.thickness_cells,
            )));
        }
        if !(config.lookahead_m.is_finite() && config.lookahead_m >= 0.0) {
            return Err(TileError::BadConfig(format!(
                "look-ahead {} m is not a distance",
                config.lookahead_m
            )));
        }
        let highways: HashSet<String> = prior.highways.iter().cloned().collect();
        let extract = match &config.extract {
            Some(path) => {
                let x = extract::load(path, &highways).map_err(TileError::Extract)?;
                Some(cut_extract(path.clone(), x.ways, config.zoom)?)
            }
            None => None,
        };
        let client = config.online.clone().map(OverpassClient::new).transpose()?;
        let cache_dir = match &config.cache_dir {
            Some(d) => Some(d.clone()),
            None if client.is_some() => {
                let d = DiskCache::default_dir();
                if d.is_none() {
                    tracing::warn!("no XDG_CACHE_HOME or HOME: online tiles are not cached");
                }
                d
            }
            None => None,
        };
        let cache = cache_dir.map(|d| DiskCache::new(d, config.cache_max_bytes));
        let threads = config.fetch_threads.max(1);
        let shared = Arc::new(Shared {
            config,
            highways,
            extract,
            cache,
            client,
            state: Mutex::new(State::default()),
            cv: Condvar::new(),
            stop: Arc::new(AtomicBool::new(false)),
            counters: Mutex::new(Default::default()),
        });
        let mut workers = Vec::with_capacity(threads);
        for i in 0..threads {
            let s = Arc::clone(&shared);
            let h = std::thread::Builder::new()
                .name(format!("osm-tiles-{i}"))
                .spawn(move || worker(s))
                .map_err(|e| TileError::BadConfig(format!("cannot start a tile worker: {e}")))?;
            workers.push(h);
        }
        Ok(Self {
            shared,
            prior,
            workers,
            union: Mutex::new(None),
        })
    }

    /// The source settings.
    pub fn config(&self) -> &TileSourceConfig {
        &self.shared.config
    }

    /// The disk cache, when one is used.
    pub fn cache(&self) -> Option<&DiskCache> {
        self.shared.cache.as_ref()
    }

    /// The tiles a raster around `pose` in `grid` touches: the grid's circumscribed circle plus
    /// the stroke margin, at any heading; nearest first.
    pub fn patch_tiles(&self, pose: &EgoPose, grid: &BevGrid) -> Vec<TileId> {
        tiles::tiles_in_circle(
            LatLon::new(pose.lat_deg, pose.lon_deg),
            query_radius(grid, self.prior.thickness_cells),
            self.shared.config.zoom,
        )
    }

    /// The tiles prefetch wants for `pose`: the patch ring, then rings along the heading up to
    /// the look-ahead distance, in that order.
    pub fn wanted_tiles(&self, pose: &EgoPose, grid: &BevGrid) -> Vec<TileId> {
        let r = query_radius(grid, self.prior.thickness_cells);
        let fix = LatLon::new(pose.lat_deg, pose.lon_deg);
        let mut out = self.patch_tiles(pose, grid);
        let frame = EnuFrame::at(fix);
        let (s, c) = pose.yaw_rad.sin_cos();
        let ahead = self.shared.config.lookahead_m;
        // Circles of the patch radius every patch radius along the heading overlap, so the
        // tiles between them are covered too.
        let steps = (ahead / r).ceil() as usize;
        for k in 1..=steps {
            let d = (k as f64 * r).min(ahead);
            let (lat, lon, _) = frame.to_geodetic(&Vector3::new(c * d, s * d, 0.0));
            for t in tiles::tiles_in_circle(LatLon::new(lat, lon), r, self.shared.config.zoom) {
                if !out.contains(&t) {
                    out.push(t);
                }
            }
        }
        out
    }

    /// Tells the manager where the vehicle is: queues the patch ring first and then the tiles
    /// ahead; queued tiles no longer wanted are dropped from the queue. Never blocks.
    pub fn update_fix(&self, pose: &EgoPose, grid: &BevGrid) {
        if pose.validate().is_err() {
            return;
        }
        let wanted = self.wanted_tiles(pose, grid);
        let sh = &self.shared;
        let mut st = sh.lock();
        st.latest_fix = Some(LatLon::new(pose.lat_deg, pose.lon_deg));
        let keep: HashSet<TileId> = wanted.iter().copied().collect();
        let stale: Vec<TileId> = st
            .queue
            .iter()
            .filter(|t| !keep.contains(t))
            .copied()
            .collect();
        for t in stale {
            st.entries.remove(&t);
        }
        st.queue.clear();
        st.wanted = keep;
        for t in &wanted {
            sh.want(&mut st, *t, false);
        }
        // `want` leaves tiles already queued where they were: rebuild the order from scratch.
        let order: Vec<TileId> = wanted
            .iter()
            .filter(|t| matches!(st.entries.get(t).map(|e| &e.slot), Some(Slot::Queued)))
            .copied()
            .collect();
        st.queue = order.into();
        sh.cv.notify_all();
    }

    /// Asks for `tiles` now, ahead of the prefetch queue. Never blocks.
    pub fn request(&self, tiles: &[TileId]) {
        let mut st = self.shared.lock();
        for t in tiles.iter().rev() {
            self.shared.want(&mut st, *t, true);
        }
    }

    /// Waits until none of `tiles` is pending (asking for them first); false on timeout.
    pub fn wait_for(&self, tiles: &[TileId], timeout: Duration) -> bool {
        self.request(tiles);
        let end = Instant::now() + timeout;
        let mut st = self.shared.lock();
        loop {
            let pending = tiles.iter().any(|t| {
                matches!(
                    st.entries.get(t).map(|e| &e.slot),
                    Some(Slot::Queued | Slot::InFlight)
                )
            });
            if !pending {
                return true;
            }
            let now = Instant::now();
            if now >= end {
                return false;
            }
            st = self
                .shared
                .cv
                .wait_timeout(st, end - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    /// Waits until the tiles of the patch around `pose` are settled; false on timeout.
    pub fn wait_for_patch(&self, pose: &EgoPose, grid: &BevGrid, timeout: Duration) -> bool {
        self.wait_for(&self.patch_tiles(pose, grid), timeout)
    }

    fn status_of(st: &State, tile: TileId) -> TileStatus {
        let Some(e) = st.entries.get(&tile) else {
            return TileStatus {
                tile,
                state: TileState::Missing,
                origin: None,
                ways: 0,
                last_error: Some("not requested".into()),
                attempts: 0,
            };
        };
        let (state, origin, ways) = match &e.slot {
            Slot::Queued | Slot::InFlight => (TileState::Pending, None, 0),
            Slot::Present(d) => (TileState::Present, Some(d.origin.clone()), d.ways.len()),
            Slot::Failed => (TileState::Failed, None, 0),
            Slot::Missing => (TileState::Missing, None, 0),
        };
        TileStatus {
            tile,
            state,
            origin,
            ways,
            last_error: e.last_error.clone(),
            attempts: e.attempts,
        }
    }

    /// The status of one tile.
    pub fn tile_status(&self, tile: TileId) -> TileStatus {
        Self::status_of(&self.shared.lock(), tile)
    }

    /// The status of every tile the manager knows, sorted by tile.
    pub fn status(&self) -> Vec<TileStatus> {
        let st = self.shared.lock();
        let mut tiles: Vec<TileId> = st.entries.keys().copied().collect();
        tiles.sort_unstable();
        tiles.into_iter().map(|t| Self::status_of(&st, t)).collect()
    }

    /// Counts of the known tiles by state.
    pub fn summary(&self) -> TileSummary {
        let mut s = TileSummary::default();
        for t in self.status() {
            match t.state {
                TileState::Present => s.present += 1,
                TileState::Pending => s.pending += 1,
                TileState::Missing => s.missing += 1,
                TileState::Failed => s.failed += 1,
            }
        }
        s
    }

    /// What each configured source has done, in the order they are asked.
    pub fn sources(&self) -> Vec<SourceReport> {
        let sh = &self.shared;
        let mut present = [0usize; 4];
        for e in sh.lock().entries.values() {
            if let Slot::Present(d) = &e.slot {
                present[d.origin.kind() as usize] += 1;
            }
        }
        let counters = sh
            .counters
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        SourceKind::ALL
            .into_iter()
            .filter_map(|kind| {
                let location = match kind {
                    SourceKind::Extract => sh.config.extract.as_ref()?.display().to_string(),
                    SourceKind::TileDir => sh.config.tile_dir.as_ref()?.display().to_string(),
                    SourceKind::Cache => sh.cache.as_ref()?.root().display().to_string(),
                    SourceKind::Overpass => sh.client.as_ref()?.config().url.clone(),
                };
                let c = &counters[kind as usize];
                Some(SourceReport {
                    kind,
                    location,
                    present: present[kind as usize],
                    failures: c.failures,
                    last_error: c.last_error.clone(),
                    last_failure_at: c.last_failure_at,
                })
            })
            .collect()
    }

    /// The prior raster around `pose` from the tiles present now (asking for the others);
    /// flagged partial when a tile of the patch is not present. Never waits on a source.
    pub fn rasterize(&self, pose: &EgoPose, grid: &BevGrid) -> Result<TiledRaster, TileError> {
        pose.validate().map_err(TileError::Raster)?;
        let tiles = self.patch_tiles(pose, grid);
        self.request(&tiles);
        let mut present = Vec::new();
        let mut missing = Vec::new();
        {
            let st = self.shared.lock();
            for t in &tiles {
                match st.entries.get(t).map(|e| &e.slot) {
                    Some(Slot::Present(d)) => present.push((*t, Arc::clone(d))),
                    _ => missing.push(Self::status_of(&st, *t)),
                }
            }
        }
        let map = self.union_map(&present);
        let raster = map
            .rasterize(pose, grid, self.prior.thickness_cells)
            .map_err(TileError::Raster)?;
        let unknown = (!missing.is_empty()).then(|| {
            let gone: HashSet<TileId> = missing.iter().map(|s| s.tile).collect();
            cells_in_tiles(pose, grid, self.shared.config.zoom, &gone)
        });
        Ok(TiledRaster {
            raster,
            partial: !missing.is_empty(),
            tiles,
            missing,
            unknown,
        })
    }

    /// One map of the ways of `present`, deduplicated by way id and sorted by it like an
    /// extract's, so the raster equals the one drawn from a single extract.
    fn union_map(&self, present: &[(TileId, Arc<TileData>)]) -> Arc<OsmMap> {
        let mut key: UnionKey = present
            .iter()
            .map(|(t, d)| (*t, Arc::as_ptr(d) as usize))
            .collect();
        key.sort_unstable();
        let mut cached = self.union.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((k, m)) = cached.as_ref()
            && *k == key
        {
            return Arc::clone(m);
        }
        let mut by_id: HashMap<i64, &OsmWay> = HashMap::new();
        for (_, d) in present {
            for w in &d.ways {
                by_id.entry(w.id).or_insert(w);
            }
        }
        let mut ways: Vec<OsmWay> = by_id.into_values().cloned().collect();
        ways.sort_by_key(|w| w.id);
        let map = Arc::new(OsmMap::from_ways(ways));
        *cached = Some((key, Arc::clone(&map)));
        map
    }
}

impl Drop for TileManager {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        {
            // Notify under the lock so no worker misses it between its check and its wait.
            let _st = self.shared.lock();
            self.shared.cv.notify_all();
        }
        for h in self.workers.drain(..) {
            // A request in flight ends within its timeout; back-off waits end at once.
            let _ = h.join();
        }
    }
}

/// Per cell of `grid` around `pose` (raster layout), whether its centre lies in one of `tiles`.
///
/// Tile coordinates are affine in the ego plane to well under a millimetre over a grid's
/// extent (Mercator's scale changes by ~1e-5 per 60 m), so one Jacobian at the fix maps every
/// cell centre to its tile.
fn cells_in_tiles(pose: &EgoPose, grid: &BevGrid, z: u8, tiles: &HashSet<TileId>) -> Vec<bool> {
    let fix = LatLon::new(pose.lat_deg, pose.lon_deg);
    let frame = EnuFrame::at(fix);
    let at = |x: f64, y: f64| {
        let (e, n) = super::geodesy::ego_to_enu(x, y, pose.yaw_rad);
        let (lat, lon, _) = frame.to_geodetic(&Vector3::new(e, n, 0.0));
        tiles::tile_xy(LatLon::new(lat, lon), z)
    };
    // Central differences over ±10 m.
    let (t0, px, mx, py, my) = (
        at(0.0, 0.0),
        at(10.0, 0.0),
        at(-10.0, 0.0),
        at(0.0, 10.0),
        at(0.0, -10.0),
    );
    let dx = ((px.0 - mx.0) / 20.0, (px.1 - mx.1) / 20.0);
    let dy = ((py.0 - my.0) / 20.0, (py.1 - my.1) / 20.0);
    let n = i64::from(tiles::tiles_per_axis(z));
    let mut out = Vec::with_capacity(grid.len());
    for r in 0..grid.rows {
        for c in 0..grid.cols {
            let (x, y) = grid.cell_center(r, c);
            let tx = (t0.0 + dx.0 * x + dy.0 * y).floor() as i64;
            let ty = (t0.1 + dx.1 * x + dy.1 * y).floor() as i64;
            let tile = TileId::new(z, tx.rem_euclid(n) as u32, ty.clamp(0, n - 1) as u32);
            out.push(tile.is_some_and(|t| tiles.contains(&t)));
        }
    }
    out
}

/// Cuts the extract's ways into tiles and notes the tile range its bounding box spans.
fn cut_extract(path: PathBuf, ways: Vec<OsmWay>, z: u8) -> Result<ExtractTiles, TileError> {
    let mut lo = (u32::MAX, u32::MAX);
    let mut hi = (0u32, 0u32);
    for c in ways.iter().flat_map(|w| &w.coords) {
        let t = TileId::containing(*c, z);
        lo = (lo.0.min(t.x), lo.1.min(t.y));
        hi = (hi.0.max(t.x), hi.1.max(t.y));
    }
    let cut = tiles::cut_into_tiles(&ways, z, tiles::DEFAULT_MAX_TILES)
        .map_err(|e| TileError::BadConfig(format!("extract {}: {e}", path.display())))?;
    let tiles: HashMap<TileId, Arc<TileData>> = cut
        .into_iter()
        .map(|(t, ways)| {
            (
                t,
                Arc::new(TileData {
                    ways,
                    origin: TileOrigin::Extract(path.clone()),
                }),
            )
        })
        .collect();
    tracing::info!(file = %path.display(), tiles = tiles.len(), z, "extract cut into tiles");
    Ok(ExtractTiles {
        tiles,
        range: (lo.0, hi.0, lo.1, hi.1),
        empty: Arc::new(TileData {
            ways: Vec::new(),
            origin: TileOrigin::Extract(path),
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_extract_cut_into_tiles_gives_the_single_extract_raster() {
        let path = PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/osm/helsinki.osm.pbf"
        ));
        let prior = OsmPriorConfig::default();
        let single = OsmMap::load(&path, &prior.highways).unwrap();
        let m = TileManager::new(
            TileSourceConfig {
                extract: Some(path),
                ..TileSourceConfig::default()
            },
            prior,
        )
        .unwrap();
        let grid = BevGrid::default();
        // Drive east along 60.1699 N over the tile border at 24.9499512 E, then south over the
        // one at 60.1688416 N, next to the corner where four tiles meet, turning as we go.
        let fixes = [
            (60.1699, 24.9480),
            (60.1699, 24.9497),
            (60.1699, 24.9502),
            (60.1691, 24.9500),
            (60.16886, 24.94993),
            (60.1680, 24.9510),
        ];
        let mut touched = HashSet::new();
        for (i, (lat, lon)) in fixes.iter().enumerate() {
            let pose = EgoPose::new(*lat, *lon, 0.7 * i as f64);
            let t = m.rasterize(&pose, &grid).unwrap();
            assert!(!t.partial, "{:?}", t.missing);
            touched.extend(t.tiles.iter().copied());
            let r = single.rasterize(&pose, &grid, 5).unwrap();
            assert!(
                r.road_cells() > 500,
                "fix {i}: {} road cells",
                r.road_cells()
            );
            assert_eq!(t.raster.data, r.data, "fix {i}");
        }
        assert_eq!(touched.len(), 4);
        assert_eq!(m.summary().present, 4);
    }

    /// A tile folder holding the Helsinki extract's tiles except `skip`.
    fn folder_without(dir: &std::path::Path, skip: TileId) -> OsmMap {
        let path = PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/osm/helsinki.osm.pbf"
        ));
        let map = OsmMap::load(&path, &OsmPriorConfig::default().highways).unwrap();
        for (t, ways) in tiles::cut_into_tiles(map.ways(), 15, 100_000).unwrap() {
            if t == skip {
                continue;
            }
            let file = dir.join(format!("{}/{}/{}.osm", t.z, t.x, t.y));
            std::fs::create_dir_all(file.parent().unwrap()).unwrap();
            std::fs::write(&file, tiles::ways_to_osm_xml(&ways)).unwrap();
        }
        map
    }

    #[test]
    fn cells_of_a_missing_tile_are_unknown_and_only_those() {
        let tmp = tempfile::tempdir().unwrap();
        // Next to the corner where four tiles meet (see the test above), heading north-east.
        let pose = EgoPose::new(60.16886, 24.94993, 0.9);
        let gone = TileId::containing(LatLon::new(60.1692, 24.9490), 15);
        folder_without(tmp.path(), gone);
        let m = TileManager::new(
            TileSourceConfig {
                tile_dir: Some(tmp.path().to_path_buf()),
                ..TileSourceConfig::default()
            },
            OsmPriorConfig::default(),
        )
        .unwrap();
        let grid = BevGrid::default();
        assert!(m.wait_for_patch(&pose, &grid, Duration::from_secs(20)));
        let t = m.rasterize(&pose, &grid).unwrap();
        assert!(t.partial);
        assert_eq!(t.missing.iter().map(|s| s.tile).collect::<Vec<_>>(), [gone]);
        assert_eq!(t.missing[0].state, TileState::Missing);
        let unknown = t.unknown.expect("a partial raster has its unknown cells");
        // Every cell's own geodetic position, exactly, against the mask.
        let frame = EnuFrame::at(LatLon::new(pose.lat_deg, pose.lon_deg));
        let mut inside = 0;
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let (x, y) = grid.cell_center(r, c);
                let (e, n) = super::super::geodesy::ego_to_enu(x, y, pose.yaw_rad);
                let (lat, lon, _) = frame.to_geodetic(&Vector3::new(e, n, 0.0));
                let want = TileId::containing(LatLon::new(lat, lon), 15) == gone;
                assert_eq!(unknown[r * grid.cols + c], want, "cell ({r}, {c})");
                inside += usize::from(want);
            }
        }
        assert!(
            inside > 1000 && inside < grid.len() / 2,
            "{inside} cells in the tile"
        );
    }

    #[test]
    fn a_failing_source_is_asked_ever_less_often() {
        let tmp = tempfile::tempdir().unwrap();
        let tile = TileId::containing(LatLon::new(60.17, 24.94), 15);
        let file = tmp.path().join(format!("15/{}/{}.osm", tile.x, tile.y));
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(&file, "<osm><way id=").unwrap();
        let retry = Duration::from_millis(40);
        let m = TileManager::new(
            TileSourceConfig {
                tile_dir: Some(tmp.path().to_path_buf()),
                retry_failed_after: retry,
                ..TileSourceConfig::default()
            },
            OsmPriorConfig::default(),
        )
        .unwrap();
        // Asked for every 5 ms for 600 ms: a fixed 40 ms wait would try it about 15 times;
        // waits of 40, 80, 160, 320 ms give at most 5 tries.
        let end = Instant::now() + Duration::from_millis(600);
        while Instant::now() < end {
            m.request(&[tile]);
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(m.wait_for(&[tile], Duration::from_secs(5)));
        let s = m.tile_status(tile);
        assert_eq!(s.state, TileState::Failed);
        // One more try may start while waiting for the last to settle.
        assert!((2..=6).contains(&s.attempts), "{} attempts", s.attempts);
        let folder = &m.sources()[0];
        assert_eq!(folder.kind, SourceKind::TileDir);
        assert_eq!(u64::from(s.attempts), folder.failures);
        assert!(
            folder
                .last_error
                .as_deref()
                .unwrap_or_default()
                .contains(&file.display().to_string()),
            "{:?}",
            folder.last_error
        );
    }
}
