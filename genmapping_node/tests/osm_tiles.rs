//! OSM tiles end to end: a hand-written Overpass stand-in on 127.0.0.1 serving the Helsinki
//! extract (© OpenStreetMap contributors, ODbL), the disk cache, faults, and the CLI.
//!
//! Every address used here is 127.0.0.1: no test contacts anything off this machine.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use genmapping::grid::BevGrid;
use genmapping::osm::overpass::OverpassConfig;
use genmapping::osm::tile_cache::{CacheLookup, DiskCache};
use genmapping::osm::{
    EgoPose, OsmMap, OsmPriorConfig, OsmWay, TileId, TileManager, TileOrigin, TileSourceConfig,
    TileState,
};

fn extract_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/osm/helsinki.osm.pbf")
}

/// What the stand-in server does with the next requests.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Ok,
    Sleep(Duration),
    Status500,
    Truncated,
    Html,
    NotOsm,
}

struct Server {
    url: String,
    mode: Arc<Mutex<Mode>>,
    requests: Arc<AtomicUsize>,
    agents: Arc<Mutex<Vec<String>>>,
}

impl Server {
    fn set(&self, m: Mode) {
        *self.mode.lock().unwrap() = m;
    }
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                let hex = std::str::from_utf8(&b[i + 1..i + 3]).unwrap();
                out.push(u8::from_str_radix(hex, 16).unwrap());
                i += 2;
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8(out).unwrap()
}

/// S, W, N, E from `way["highway"](S,W,N,E)` of an Overpass query.
fn query_bbox(q: &str) -> [f64; 4] {
    let inner = q
        .split("way[\"highway\"](")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap_or_else(|| panic!("no bbox in {q}"));
    let v: Vec<f64> = inner
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    [v[0], v[1], v[2], v[3]]
}

/// The ways with a segment whose lat/lon box overlaps the bbox, and their nodes, as OSM XML
/// (written here independently of the library's writer).
fn cut_xml(ways: &[OsmWay], [s, w, n, e]: [f64; 4]) -> String {
    let mut nodes = std::collections::BTreeMap::new();
    let mut body = String::new();
    for way in ways {
        let hit = way.coords.windows(2).any(|p| {
            let (la0, la1) = (
                p[0].lat_deg.min(p[1].lat_deg),
                p[0].lat_deg.max(p[1].lat_deg),
            );
            let (lo0, lo1) = (
                p[0].lon_deg.min(p[1].lon_deg),
                p[0].lon_deg.max(p[1].lon_deg),
            );
            la1 >= s && la0 <= n && lo1 >= w && lo0 <= e
        });
        if !hit {
            continue;
        }
        body.push_str(&format!("<way id=\"{}\">", way.id));
        for (id, c) in way.node_ids.iter().zip(&way.coords) {
            nodes.insert(*id, *c);
            body.push_str(&format!("<nd ref=\"{id}\"/>"));
        }
        body.push_str(&format!(
            "<tag k=\"highway\" v=\"{}\"/></way>\n",
            way.highway
        ));
    }
    let mut xml = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"test\">\n",
    );
    for (id, c) in nodes {
        xml.push_str(&format!(
            "<node id=\"{id}\" lat=\"{:.7}\" lon=\"{:.7}\"/>\n",
            c.lat_deg, c.lon_deg
        ));
    }
    xml.push_str(&body);
    xml.push_str("</osm>\n");
    xml
}

fn respond(mut s: TcpStream, status: &str, ctype: &str, body: &[u8]) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = s.write_all(head.as_bytes());
    let _ = s.write_all(body);
}

fn handle(mut s: TcpStream, ways: &[OsmWay], mode: Mode, agents: &Mutex<Vec<String>>) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        let n = s.read(&mut chunk).unwrap_or(0);
        if n == 0 {
            return;
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let header = |name: &str| {
        head.lines()
            .find(|l| l.to_ascii_lowercase().starts_with(&format!("{name}:")))
            .map(|l| l[name.len() + 1..].trim().to_owned())
    };
    let len: usize = header("content-length").map_or(0, |v| v.parse().unwrap());
    while buf.len() < head_end + len {
        let n = s.read(&mut chunk).unwrap_or(0);
        if n == 0 {
            break;
        }
        buf.extend_from_slice(&chunk[..n]);
    }
    agents
        .lock()
        .unwrap()
        .push(header("user-agent").unwrap_or_default());
    let request_line = head.lines().next().unwrap_or_default();
    let form = if request_line.starts_with("POST") {
        String::from_utf8_lossy(&buf[head_end..]).into_owned()
    } else {
        request_line
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.split_once('?'))
            .map(|(_, q)| q.to_owned())
            .unwrap_or_default()
    };
    let data = form
        .split('&')
        .find_map(|kv| kv.strip_prefix("data="))
        .map(percent_decode)
        .unwrap_or_default();
    match mode {
        Mode::Ok => {
            let xml = cut_xml(ways, query_bbox(&data));
            respond(s, "200 OK", "application/osm3s+xml", xml.as_bytes());
        }
        Mode::Sleep(d) => {
            std::thread::sleep(d);
            respond(s, "200 OK", "application/osm3s+xml", b"<osm></osm>");
        }
        Mode::Status500 => respond(s, "500 Internal Server Error", "text/plain", b"oops"),
        Mode::Truncated => {
            let xml = cut_xml(ways, query_bbox(&data));
            respond(
                s,
                "200 OK",
                "application/osm3s+xml",
                &xml.as_bytes()[..xml.len() / 2],
            );
        }
        Mode::Html => respond(
            s,
            "200 OK",
            "text/html",
            b"<html><body><h1>429 Too Many Requests</h1></body></html>",
        ),
        Mode::NotOsm => respond(
            s,
            "200 OK",
            "application/xml",
            b"<?xml version=\"1.0\"?><gpx version=\"1.1\"><trk/></gpx>",
        ),
    }
}

fn start_server() -> Server {
    let ways = Arc::new(
        OsmMap::load(extract_path(), &OsmPriorConfig::default().highways)
            .unwrap()
            .ways()
            .to_vec(),
    );
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!(
        "http://127.0.0.1:{}/api/interpreter",
        listener.local_addr().unwrap().port()
    );
    let mode = Arc::new(Mutex::new(Mode::Ok));
    let requests = Arc::new(AtomicUsize::new(0));
    let agents = Arc::new(Mutex::new(Vec::new()));
    let (m, r, a) = (mode.clone(), requests.clone(), agents.clone());
    std::thread::spawn(move || {
        for s in listener.incoming() {
            let Ok(s) = s else { continue };
            r.fetch_add(1, Ordering::SeqCst);
            let (ways, mode, agents) = (ways.clone(), *m.lock().unwrap(), a.clone());
            std::thread::spawn(move || handle(s, &ways, mode, &agents));
        }
    });
    Server {
        url,
        mode,
        requests,
        agents,
    }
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
