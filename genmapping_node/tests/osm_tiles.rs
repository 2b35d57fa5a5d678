//! OSM tiles end to end: a hand-written Overpass stand-in on 127.0.0.1 serving the Helsinki
//! extract (© OpenStreetMap contributors, ODbL), the disk cache, faults, and the CLI.
//!
//! Every address used here is 127.0.0.1: no test contacts anything off this machine.

// Shared with the workspace's node tests, which use the parts these tests do not.
#[allow(dead_code)]
#[path = "common/overpass.rs"]
mod overpass;

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

use genmapping::grid::BevGrid;
use genmapping::osm::overpass::OverpassConfig;
use genmapping::osm::tile_cache::{CacheLookup, DiskCache};
use genmapping::osm::{
    EgoPose, OsmMap, OsmPriorConfig, SourceKind, TileId, TileManager, TileOrigin, TileSourceConfig,
    TileState,
};

use overpass::{Mode, Server};

fn extract_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/osm/helsinki.osm.pbf")
}

fn start_server() -> Server {
    Server::start(single().ways().to_vec())
}

fn online(url: &str, cache: &Path, lookahead_m: f64) -> TileSourceConfig {
    TileSourceConfig {
        online: Some(OverpassConfig {
            timeout: Duration::from_millis(1500),
            retries: 1,
            backoff: Duration::from_millis(20),
            ..OverpassConfig::new(url)
        }),
        cache_dir: Some(cache.to_path_buf()),
        lookahead_m,
        ..TileSourceConfig::default()
    }
}

fn single() -> OsmMap {
    OsmMap::load(extract_path(), &OsmPriorConfig::default().highways).unwrap()
}

/// Fixes driving across the tile border at 24.9499512 E and the one at 60.1688416 N.
const DRIVE: [(f64, f64, f64); 6] = [
    (60.1699, 24.9480, 0.0),
    (60.1699, 24.9497, 0.3),
    (60.1699, 24.9502, -0.4),
    (60.1691, 24.9500, -1.5),
    (60.16886, 24.94993, -1.6),
    (60.1680, 24.9510, -0.8),
];

fn cache_files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let c = DiskCache::new(dir, u64::MAX);
    let mut v: Vec<_> = c
        .entries()
        .unwrap()
        .into_iter()
        .map(|e| {
            let b = std::fs::read(&e.path).unwrap();
            (e.path, b)
        })
        .collect();
    v.sort();
    v
}

#[test]
fn online_tiles_give_the_single_extract_rasters_and_fill_the_cache() {
    let server = start_server();
    let dir = tempfile::tempdir().unwrap();
    let grid = BevGrid::default();
    let map = single();
    let m = TileManager::new(
        online(&server.url, dir.path(), 1000.0),
        OsmPriorConfig::default(),
    )
    .unwrap();
    let mut patch_tiles = std::collections::BTreeSet::new();
    for (i, (lat, lon, yaw)) in DRIVE.iter().enumerate() {
        let pose = EgoPose::new(*lat, *lon, *yaw);
        m.update_fix(&pose, &grid);
        assert!(m.wait_for_patch(&pose, &grid, Duration::from_secs(20)));
        let t = m.rasterize(&pose, &grid).unwrap();
        assert!(!t.partial, "fix {i}: {:?}", t.missing);
        patch_tiles.extend(t.tiles.iter().copied());
        let r = map.rasterize(&pose, &grid, 5).unwrap();
        assert!(r.road_cells() > 500);
        assert_eq!(
            t.raster.data, r.data,
            "fix {i} differs from the single extract"
        );
    }
    assert_eq!(patch_tiles.len(), 4);
    // Prefetch ran ahead of the patches: wait for it, then the cache holds one file per tile.
    let wanted = m.wanted_tiles(&EgoPose::new(60.1680, 24.9510, -0.8), &grid);
    assert!(m.wait_for(&wanted, Duration::from_secs(20)));
    // Look-ahead requests of earlier fixes may still be in flight: count once none is pending.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while m.summary().pending > 0 {
        assert!(
            std::time::Instant::now() < deadline,
            "prefetch never settled"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let fetched: Vec<TileId> = m
        .status()
        .into_iter()
        .filter(|s| matches!(s.origin, Some(TileOrigin::Online(_))))
        .map(|s| s.tile)
        .collect();
    assert!(fetched.len() > patch_tiles.len(), "{fetched:?}");
    let files = cache_files(dir.path());
    assert_eq!(files.len(), fetched.len());
    let cache = DiskCache::new(dir.path(), u64::MAX);
    for t in &fetched {
        assert!(matches!(cache.get(*t).unwrap(), CacheLookup::Hit(_)), "{t}");
    }
    assert_eq!(server.requests.load(Ordering::SeqCst), fetched.len());
    assert!(
        server
            .agents
            .lock()
            .unwrap()
            .iter()
            .all(|a| a.starts_with("genmapping/0.") && a.contains("(+http"))
    );
    drop(m);

    // A later run with the server gone reads everything from the cache, same rasters.
    let gone = TcpListener::bind("127.0.0.1:0").unwrap();
    let dead = format!("http://127.0.0.1:{}/api", gone.local_addr().unwrap().port());
    drop(gone);
    let m = TileManager::new(online(&dead, dir.path(), 0.0), OsmPriorConfig::default()).unwrap();
    for (lat, lon, yaw) in DRIVE {
        let pose = EgoPose::new(lat, lon, yaw);
        assert!(m.wait_for_patch(&pose, &grid, Duration::from_secs(10)));
        let t = m.rasterize(&pose, &grid).unwrap();
        assert!(!t.partial);
        assert_eq!(t.raster.data, map.rasterize(&pose, &grid, 5).unwrap().data);
    }
    assert!(
        m.status()
            .iter()
            .all(|s| matches!(s.origin, Some(TileOrigin::Cache(_))))
    );
}

#[test]
fn faults_are_diagnosed_and_leave_the_cache_intact() {
    let server = start_server();
    let grid = BevGrid::default();
    // 14 m west of the border at 24.9499512 E: tiles A (west) and B (east).
    let pose = EgoPose::new(60.1699, 24.9497, 0.0);
    let a = TileId::new(15, 18654, 9484).unwrap();
    let b = TileId::new(15, 18655, 9484).unwrap();
    let gone = TcpListener::bind("127.0.0.1:0").unwrap();
    let dead = format!("http://127.0.0.1:{}/api", gone.local_addr().unwrap().port());
    drop(gone);
    let cases: [(Option<Mode>, &str); 6] = [
        (Some(Mode::Sleep(Duration::from_secs(3))), "timed out"),
        (Some(Mode::Status500), "HTTP 500"),
        (Some(Mode::Truncated), "not usable OSM data"),
        (Some(Mode::Html), "expected <osm>"),
        (Some(Mode::NotOsm), "expected <osm>"),
        (None, "refused"),
    ];
    for (mode, why) in cases {
        let dir = tempfile::tempdir().unwrap();
        server.set(Mode::Ok);
        let m = TileManager::new(
            online(&server.url, dir.path(), 0.0),
            OsmPriorConfig::default(),
        )
        .unwrap();
        assert!(m.wait_for(&[a], Duration::from_secs(10)));
        assert_eq!(m.tile_status(a).state, TileState::Present);
        let before = cache_files(dir.path());
        assert_eq!(before.len(), 1);
        drop(m);
        let url = match mode {
            Some(mode) => {
                server.set(mode);
                server.url.clone()
            }
            None => dead.clone(),
        };
        let m = TileManager::new(online(&url, dir.path(), 0.0), OsmPriorConfig::default()).unwrap();
        assert!(m.wait_for_patch(&pose, &grid, Duration::from_secs(20)));
        let s = m.tile_status(b);
        assert_eq!(s.state, TileState::Failed, "{mode:?}: {s:?}");
        let err = s.last_error.unwrap_or_default();
        assert!(
            err.to_lowercase().contains(&why.to_lowercase()),
            "{mode:?}: {err}"
        );
        assert!(err.contains("15/18655/9484"), "{err}");
        assert_eq!(m.tile_status(a).state, TileState::Present);
        // The Overpass source's own report names the failure; the cache served tile A.
        let sources = m.sources();
        let online = sources
            .iter()
            .find(|s| s.kind == SourceKind::Overpass)
            .unwrap();
        assert!(online.failures >= 1, "{mode:?}: {online:?}");
        assert!(
            online
                .last_error
                .as_deref()
                .unwrap_or_default()
                .contains("15/18655/9484"),
            "{online:?}"
        );
        let cache = sources
            .iter()
            .find(|s| s.kind == SourceKind::Cache)
            .unwrap();
        assert_eq!(cache.present, 1, "{cache:?}");
        // Rasters go on from the cached tile, flagged partial.
        let t = m.rasterize(&pose, &grid).unwrap();
        assert!(t.partial);
        assert_eq!(t.missing.len(), 1);
        assert_eq!(t.missing[0].tile, b);
        assert!(t.raster.road_cells() > 0);
        assert_eq!(
            cache_files(dir.path()),
            before,
            "{mode:?} changed the cache"
        );
    }
}

#[test]
fn a_cache_that_cannot_be_written_is_reported_and_the_tiles_still_serve() {
    let server = start_server();
    let grid = BevGrid::default();
    let pose = EgoPose::new(60.1699, 24.9480, 0.0);
    let tmp = tempfile::tempdir().unwrap();
    // A regular file where the cache folder should be: every write fails, as on a full disk.
    let blocked = tmp.path().join("cache");
    std::fs::write(&blocked, "not a folder").unwrap();
    let m = TileManager::new(
        online(&server.url, &blocked, 0.0),
        OsmPriorConfig::default(),
    )
    .unwrap();
    assert!(m.wait_for_patch(&pose, &grid, Duration::from_secs(20)));
    let t = m.rasterize(&pose, &grid).unwrap();
    assert!(!t.partial, "{:?}", t.missing);
    assert_eq!(
        t.raster.data,
        single().rasterize(&pose, &grid, 5).unwrap().data
    );
    let sources = m.sources();
    let cache = sources
        .iter()
        .find(|s| s.kind == SourceKind::Cache)
        .unwrap();
    assert!(cache.failures >= 1, "{cache:?}");
    assert!(
        cache
            .last_error
            .as_deref()
            .unwrap_or_default()
            .contains(&blocked.display().to_string()),
        "{cache:?}"
    );
    assert_eq!(std::fs::read(&blocked).unwrap(), b"not a folder");
}

#[test]
fn a_damaged_cache_file_is_discarded_and_fetched_again() {
    let server = start_server();
    let dir = tempfile::tempdir().unwrap();
    let a = TileId::new(15, 18654, 9484).unwrap();
    let m = TileManager::new(
        online(&server.url, dir.path(), 0.0),
        OsmPriorConfig::default(),
    )
    .unwrap();
    assert!(m.wait_for(&[a], Duration::from_secs(10)));
    drop(m);
    let path = DiskCache::new(dir.path(), u64::MAX).path_of(a);
    let good = std::fs::read(&path).unwrap();
    let damage: [(&str, Vec<u8>); 2] = [
        ("truncated", good[..good.len() * 2 / 3].to_vec()),
        ("flipped", {
            let mut b = good.clone();
            let i = b.len() / 2;
            b[i] ^= 0x01;
            b
        }),
    ];
    for (what, bytes) in damage {
        std::fs::write(&path, &bytes).unwrap();
        let before = server.requests.load(Ordering::SeqCst);
        let m = TileManager::new(
            online(&server.url, dir.path(), 0.0),
            OsmPriorConfig::default(),
        )
        .unwrap();
        assert!(m.wait_for(&[a], Duration::from_secs(10)));
        let s = m.tile_status(a);
        assert_eq!(s.state, TileState::Present, "{what}");
        assert!(
            matches!(s.origin, Some(TileOrigin::Online(_))),
            "{what}: {s:?}"
        );
        assert_eq!(server.requests.load(Ordering::SeqCst), before + 1);
        // The refetched file is whole again (same payload; only the fetch time differs).
        let CacheLookup::Hit(h) = DiskCache::new(dir.path(), u64::MAX).get(a).unwrap() else {
            panic!("{what}: not cached again")
        };
        assert!(h.payload.starts_with(b"<?xml"));
    }
}

#[test]
fn lru_eviction_keeps_the_cache_under_its_bound() {
    let dir = tempfile::tempdir().unwrap();
    let payload = vec![b'x'; 1000];
    let t = |y| TileId::new(15, 100, y).unwrap();
    // Measure one file, then allow three.
    let probe = DiskCache::new(dir.path(), u64::MAX);
    probe.put(t(0), "http://127.0.0.1/", &payload).unwrap();
    let one = probe.total_bytes().unwrap();
    probe.discard(&probe.path_of(t(0))).unwrap();
    let c = DiskCache::new(dir.path(), 3 * one + one / 2);
    for y in 1..=3 {
        c.put(t(y), "http://127.0.0.1/", &payload).unwrap();
    }
    assert_eq!(c.entries().unwrap().len(), 3);
    // Use tile 1: tile 2 is now the least recently used and goes when tile 4 arrives.
    assert!(matches!(c.get(t(1)).unwrap(), CacheLookup::Hit(_)));
    c.put(t(4), "http://127.0.0.1/", &payload).unwrap();
    assert!(c.total_bytes().unwrap() <= c.max_bytes());
    assert_eq!(c.get(t(2)).unwrap(), CacheLookup::Miss);
    for y in [1, 3, 4] {
        assert!(
            matches!(c.get(t(y)).unwrap(), CacheLookup::Hit(_)),
            "tile {y}"
        );
    }
    // The reads above touched 1, 3, 4 in that order: tile 1 is now the oldest.
    c.put(t(5), "http://127.0.0.1/", &payload).unwrap();
    assert_eq!(c.get(t(1)).unwrap(), CacheLookup::Miss);
    assert_eq!(c.entries().unwrap().len(), 3);
}

#[test]
fn cli_tiles_and_online_give_the_same_png_as_the_extract() {
    let bin = env!("CARGO_BIN_EXE_genmapping");
    let dir = tempfile::tempdir().unwrap();
    let tiles = dir.path().join("tiles");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(bin).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let map = extract_path();
    let map = map.to_str().unwrap();
    run(&[
        "osm-tiles",
        "--map",
        map,
        "--out",
        tiles.to_str().unwrap(),
        "--z",
        "15",
    ]);
    assert!(tiles.join("15/18654/9484.osm").is_file());
    let fix = ["--lat", "60.16886", "--lon", "24.94993", "--yaw-deg", "-75"];
    let png = |name: &str| dir.path().join(name).to_str().unwrap().to_owned();
    let (a, b, c) = (png("map.png"), png("tiles.png"), png("online.png"));
    run(&[&["osm", "--map", map, "--out", &a][..], &fix[..]].concat());
    run(&[
        &["osm", "--tiles", tiles.to_str().unwrap(), "--out", &b][..],
        &fix[..],
    ]
    .concat());
    let server = start_server();
    let cache = dir.path().join("cache");
    run(&[
        &[
            "osm",
            "--online",
            &server.url,
            "--cache",
            cache.to_str().unwrap(),
            "--timeout",
            "20",
            "--out",
            &c,
        ][..],
        &fix[..],
    ]
    .concat());
    let (a, b, c) = (
        std::fs::read(a).unwrap(),
        std::fs::read(b).unwrap(),
        std::fs::read(c).unwrap(),
    );
    assert_eq!(a, b);
    assert_eq!(a, c);
    // The fix is next to the corner where four tiles meet: four fetched, four cached.
    assert_eq!(cache_files(&cache).len(), 4);
}
