//! The node fetches the map around the vehicle, on loopback only: an Overpass stand-in on
//! 127.0.0.1 serving the Helsinki extract (© OpenStreetMap contributors, ODbL), the node as its
//! own process with `osm.overpass_url` pointing at it, and this test publishing camera frames,
//! a heading (TF) and GPS fixes over DDS. `~/debug/osm_prior` must match an independent raster
//! of the same ways (tests/python/osm_raster.py); a fix in another tile gets that tile; with the
//! server stopped the maps keep coming and the prior is flagged; a restart with the server
//! gone serves the prior from the cache.

use std::path::Path;
use std::process::Command;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use genmapping::frontend::topics::QosKind;
use genmapping::osm::{LatLon, OsmMap, OsmPriorConfig, TileId};
use genmapping_msgs::diagnostic_msgs::DiagnosticArray;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::NavSatFix;
use tests::node::{ChildProcess, FramePublisher, Recording, node_args, sim_bag, small_rig};
use tests::overpass::{Server, cut_xml};
use tests::{netns, require_test_python, workspace_root};

/// Heading of base_link in the map frame the test publishes, radians from east.
const YAW: f64 = 0.6;

fn helsinki() -> OsmMap {
    OsmMap::load(
        workspace_root().join("params/osm/helsinki.osm.pbf"),
        &OsmPriorConfig::default().highways,
    )
    .expect("the Helsinki extract")
}

/// The recording's frames with `/tf` map → base_link turned to [`YAW`].
fn recording(dir: &Path) -> Recording {
    let rig = small_rig(400, 225);
    let bag = sim_bag(&dir.join("drive"), &rig, 3, 5);
    let cameras = genmapping::params::NodeParams::default().cameras;
    let mut rec = Recording::read(&bag, &cameras);
    for f in &mut rec.frames {
        let tf = f.tf.as_mut().expect("the sim bag has /tf");
        for t in &mut tf.transforms {
            t.transform.rotation.x = 0.0;
            t.transform.rotation.y = 0.0;
            t.transform.rotation.z = (YAW / 2.0).sin();
            t.transform.rotation.w = (YAW / 2.0).cos();
        }
    }
    rec
}

fn fix_at(template: &NavSatFix, p: LatLon) -> NavSatFix {
    let mut f = template.clone();
    f.latitude = p.lat_deg;
    f.longitude = p.lon_deg;
    f.status.status = genmapping_msgs::sensor_msgs::NavSatStatus::STATUS_FIX;
    f
}

/// The test's vehicle: publishes recorded frames with increasing stamps at a chosen fix and
/// collects the node's priors and divider grids for them.
struct Drive<'a> {
    publisher: &'a FramePublisher,
    rec: &'a Recording,
    priors: &'a Receiver<OccupancyGrid>,
    grids: &'a Receiver<OccupancyGrid>,
    stamp_ns: i64,
    k: usize,
}

impl Drive<'_> {
    /// Sends frames at `fix` for up to `timeout` until `done` accepts a prior of one of them;
    /// returns the priors and the divider grids received for those frames.
    fn at(
        &mut self,
        fix: LatLon,
        timeout: Duration,
        mut done: impl FnMut(&OccupancyGrid) -> bool,
    ) -> (Vec<OccupancyGrid>, Vec<OccupancyGrid>) {
        let template = self.rec.frames[0]
            .fix
            .clone()
            .expect("the sim bag has fixes");
        let msg = fix_at(&template, fix);
        let first = self.stamp_ns + 500_000_000;
        let end = Instant::now() + timeout;
        let (mut priors, mut grids) = (Vec::new(), Vec::new());
        while Instant::now() < end {
            self.stamp_ns += 500_000_000;
            self.k += 1;
            self.publisher
                .send_frame(self.rec, self.k, self.stamp_ns, &[], Some(&msg));
            let until = Instant::now() + Duration::from_millis(700);
            while let Some(left) = until.checked_duration_since(Instant::now()) {
                if let Ok(g) = self.grids.recv_timeout(left.min(Duration::from_millis(50)))
                    && g.header.stamp.as_nanos() >= first
                {
                    grids.push(g);
                }
                if let Ok(p) = self.priors.try_recv()
                    && p.header.stamp.as_nanos() >= first
                {
                    let stop = done(&p);
                    priors.push(p);
                    if stop {
                        return (priors, grids);
                    }
                }
            }
        }
        (priors, grids)
    }
}

fn unknown(g: &OccupancyGrid) -> usize {
    g.data.iter().filter(|&&v| v == -1).count()
}

fn road(g: &OccupancyGrid) -> usize {
    g.data.iter().filter(|&&v| v == 100).count()
}

/// Precision and recall of the node's road cells against the Python raster within 2 cells.
fn compare_with_python(dir: &Path, ways_xml: &Path, fix: LatLon, g: &OccupancyGrid) -> (f64, f64) {
    let grid = dir.join("grid.json");
    let cells = dir.join("cells.bin");
    std::fs::write(
        &grid,
        serde_json::json!({
            "width": g.info.width,
            "height": g.info.height,
            "resolution": g.info.resolution,
            "origin_x": g.info.origin.position.x,
            "origin_y": g.info.origin.position.y,
        })
        .to_string(),
    )
    .unwrap();
    std::fs::write(&cells, g.data.iter().map(|&v| v as u8).collect::<Vec<u8>>()).unwrap();
    let python = require_test_python();
    let out = Command::new(&python)
        .arg(workspace_root().join("tests/python/osm_raster.py"))
        .args(["--osm".as_ref(), ways_xml.as_os_str()])
        .args(["--lat", &fix.lat_deg.to_string()])
        .args(["--lon", &fix.lon_deg.to_string()])
        .args(["--yaw", &YAW.to_string()])
        .args(["--grid".as_ref(), grid.as_os_str()])
        .args(["--got".as_ref(), cells.as_os_str()])
        .output()
        .expect("running osm_raster.py");
    assert!(
        out.status.success(),
        "osm_raster.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON from osm_raster");
    eprintln!("python raster at {fix:?}: {v}");
    (
        v["precision"].as_f64().unwrap(),
        v["recall"].as_f64().unwrap(),
    )
}

/// The latest `/genmapping_node: <name>` status of the diagnostics received so far.
fn latest_status(
    rx: &Receiver<DiagnosticArray>,
    name: &str,
    timeout: Duration,
    ok: impl Fn(&genmapping_msgs::diagnostic_msgs::DiagnosticStatus) -> bool,
) -> Option<genmapping_msgs::diagnostic_msgs::DiagnosticStatus> {
    let end = Instant::now() + timeout;
    let mut last = None;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        let Ok(d) = rx.recv_timeout(left) else { break };
        if let Some(s) = d.status.into_iter().find(|s| s.name == name) {
            if ok(&s) {
                return Some(s);
            }
            last = Some(s);
        }
    }
    last
}

fn value<'a>(s: &'a genmapping_msgs::diagnostic_msgs::DiagnosticStatus, key: &str) -> &'a str {
    s.values
        .iter()
        .find(|kv| kv.key == key)
        .map_or("", |kv| kv.value.as_str())
}

/// The road node of the map nearest the centre of `tile`.
fn road_near_centre(map: &OsmMap, tile: TileId) -> LatLon {
    let c = tile.centre();
    map.ways()
        .iter()
        .flat_map(|w| w.coords.iter().copied())
        .min_by(|a, b| {
            let d = |p: &LatLon| (p.lat_deg - c.lat_deg).hypot(p.lon_deg - c.lon_deg);
            d(a).total_cmp(&d(b))
        })
        .expect("a road node")
}

/// The tiles a prior around `fix` can touch (the grid's corner radius and a margin).
fn patch(fix: LatLon) -> Vec<TileId> {
    let g = genmapping::grid::BevGrid::default();
    genmapping::osm::tiles::tiles_in_circle(fix, g.x_max().hypot(g.y_max()) + 2.0, 15)
}

/// Whether a prior is complete (no unknown cells).
fn complete(g: &OccupancyGrid) -> bool {
    unknown(g) == 0
}

/// The node's arguments for this test: weights in `dir`, the stand-in at `url`, the cache in
/// `cache`, no prefetch, a short fetch timeout and no IPM image.
fn osm_node_args(dir: &Path, url: &str, cache: &Path) -> Vec<String> {
    let weights = tests::node::weights_param(dir);
    let url = format!("osm.overpass_url:={url}");
    let cache_arg = format!("osm.cache_dir:={}", cache.display());
    let extra = [
        "-p",
        weights.as_str(),
        "-p",
        url.as_str(),
        "-p",
        cache_arg.as_str(),
        // No prefetch ahead: which tiles each fix asks for is then exactly its patch.
        "-p",
        "osm.prefetch_ahead:=0.0",
        "-p",
        "osm.timeout:=2.0",
        "-p",
        "publish.debug_ipm:=false",
    ];
    node_args(&extra)
}

/// Starts the node under test as `name`, logging into `dir`.
fn start_node(name: &str, dir: &Path, args: &[String]) -> ChildProcess {
    ChildProcess::start(
        name,
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        args,
        dir,
    )
}

/// What the test listens to: the node's priors, divider grids and diagnostics.
struct Listener {
    /// Kept alive for the subscriptions.
    _peer: genmapping::ros::peer::Peer,
    priors: Receiver<OccupancyGrid>,
    grids: Receiver<OccupancyGrid>,
    diagnostics: Receiver<DiagnosticArray>,
}

/// Subscribes to the prior, the divider grid and `/diagnostics` on loopback.
fn listen() -> Listener {
    let mut peer =
        genmapping::ros::peer::Peer::new("osm_listener", 0, &["lo".to_string()]).expect("DDS peer");
    let priors = peer
        .subscribe::<OccupancyGrid>("/genmapping_node/debug/osm_prior", QosKind::Map)
        .unwrap();
    let grids = peer
        .subscribe::<OccupancyGrid>("/genmapping_node/map/divider", QosKind::Map)
        .unwrap();
    let diagnostics = peer
        .subscribe::<DiagnosticArray>("/diagnostics", QosKind::Diagnostics)
        .unwrap();
    Listener {
        _peer: peer,
        priors,
        grids,
        diagnostics,
    }
}

/// Where the test compares against the independent raster: its scratch folder and the
/// extract's ways as XML.
struct Raster<'a> {
    dir: &'a Path,
    ways_xml: &'a Path,
}

/// A: the prior arrives from Overpass, matches the independent raster, and the osm status
/// says complete; returns it.
fn check_prior_from_overpass(
    drive: &mut Drive,
    raster: &Raster,
    diagnostics: &Receiver<DiagnosticArray>,
    node: &ChildProcess,
    a: LatLon,
) -> OccupancyGrid {
    let (seen, _) = drive.at(a, Duration::from_secs(90), complete);
    let prior_a = seen
        .last()
        .filter(|g| complete(g))
        .unwrap_or_else(|| panic!("no complete prior at A; node:\n{}", node.log()))
        .clone();
    assert_eq!(prior_a.header.frame_id, "base_link");
    assert_eq!((prior_a.info.width, prior_a.info.height), (400, 200));
    assert!(road(&prior_a) > 1000, "{} road cells at A", road(&prior_a));
    let (p, r) = compare_with_python(raster.dir, raster.ways_xml, a, &prior_a);
    assert!(p >= 0.95 && r >= 0.95, "A: precision {p}, recall {r}");
    let status = latest_status(
        diagnostics,
        "/genmapping_node: osm",
        Duration::from_secs(5),
        |s| value(s, "prior") == "complete",
    )
    .expect("an osm diagnostic");
    assert_eq!(value(&status, "prior"), "complete", "{status:?}");
    prior_a
}

/// B and C: road nodes in the south-west and north-east tiles of the extract, whose patches
/// share no tile with A's or each other's.
fn fixes_b_and_c(map: &OsmMap, a: LatLon) -> (LatLon, LatLon) {
    // The extract covers 3 × 3 tiles at z15; B is in the south-west one, C in the north-east
    // one, A on the border of the middle two.
    let b = road_near_centre(map, TileId::new(15, 18653, 9485).unwrap());
    let c = road_near_centre(map, TileId::new(15, 18655, 9483).unwrap());
    let (pa, pb, pc) = (patch(a), patch(b), patch(c));
    assert!(
        pb.iter().all(|t| !pa.contains(t)),
        "B's tiles {pb:?} overlap A's {pa:?}"
    );
    assert!(
        pc.iter().all(|t| !pa.contains(t) && !pb.contains(t)),
        "C's tiles {pc:?} overlap A's or B's"
    );
    (b, c)
}

/// B: a fix in another tile gets that tile, asked of the server, matching the raster.
fn check_another_tile(
    drive: &mut Drive,
    raster: &Raster,
    server: &Server,
    node: &ChildProcess,
    b: LatLon,
) {
    let asked_before = server.boxes.lock().unwrap().len();
    let (seen, _) = drive.at(b, Duration::from_secs(60), complete);
    let prior_b = seen
        .last()
        .filter(|g| complete(g))
        .unwrap_or_else(|| panic!("no complete prior at B {b:?}; node:\n{}", node.log()))
        .clone();
    let b_tile = TileId::containing(b, 15).bbox();
    assert!(
        server.boxes.lock().unwrap()[asked_before..]
            .iter()
            .any(|[s, w, n, e]| {
                *s <= b_tile.south + 1e-6
                    && *w <= b_tile.west + 1e-6
                    && *n >= b_tile.north - 1e-6
                    && *e >= b_tile.east - 1e-6
            }),
        "B's tile was never asked for"
    );
    let (p, r) = compare_with_python(raster.dir, raster.ways_xml, b, &prior_b);
    assert!(p >= 0.95 && r >= 0.95, "B: precision {p}, recall {r}");
}

/// C: with the server gone, maps keep coming, the prior is flagged, and the osm and overpass
/// statuses say why; then the node ends cleanly.
fn check_server_gone(
    drive: &mut Drive,
    server: &Server,
    diagnostics: &Receiver<DiagnosticArray>,
    mut node: ChildProcess,
    c: LatLon,
) {
    server.stop();
    let (seen, maps) = drive.at(c, Duration::from_secs(30), |g| unknown(g) > 0);
    assert!(
        seen.last().is_some_and(|g| unknown(g) > 0),
        "the prior at C is not flagged unknown; node:\n{}",
        node.log()
    );
    assert!(!maps.is_empty(), "no maps at C; node:\n{}", node.log());
    let status = latest_status(
        diagnostics,
        "/genmapping_node: osm",
        Duration::from_secs(5),
        |s| value(s, "prior") != "complete",
    )
    .expect("an osm diagnostic");
    assert!(
        matches!(value(&status, "prior"), "partial" | "absent"),
        "{status:?}"
    );
    let overpass = latest_status(
        diagnostics,
        "/genmapping_node: osm overpass",
        Duration::from_secs(5),
        |s| value(s, "failures") != "0",
    )
    .expect("an overpass diagnostic");
    assert_ne!(value(&overpass, "failures"), "0", "{overpass:?}");
    assert!(!value(&overpass, "last_error").is_empty(), "{overpass:?}");
    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "node:\n{}",
        node.log()
    );
}

/// D: restarted with the server gone and the cache kept, A's prior is complete again, the
/// same as from Overpass, and the cache status counts its tiles; then the node ends cleanly.
fn check_prior_from_cache(
    drive: &mut Drive,
    diagnostics: &Receiver<DiagnosticArray>,
    mut node: ChildProcess,
    a: LatLon,
    prior_a: &OccupancyGrid,
) {
    assert!(drive.publisher.wait_for_node(Duration::from_secs(60)));
    drive.publisher.send_tf_static(&drive.rec.tf_static);
    let (seen, _) = drive.at(a, Duration::from_secs(60), complete);
    let again = seen
        .last()
        .filter(|g| complete(g))
        .unwrap_or_else(|| panic!("no complete prior from the cache; node:\n{}", node.log()));
    assert_eq!(again.data, prior_a.data, "the cached prior differs");
    let cache_status = latest_status(
        diagnostics,
        "/genmapping_node: osm cache",
        Duration::from_secs(5),
        |s| value(s, "tiles_present") != "0",
    )
    .expect("a cache diagnostic");
    assert_ne!(
        value(&cache_status, "tiles_present"),
        "0",
        "{cache_status:?}"
    );
    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(20)),
        "node:\n{}",
        node.log()
    );
}

#[test]
fn the_node_fetches_caches_and_flags_the_map_around_the_vehicle() {
    if !netns::isolate(
        module_path!(),
        "the_node_fetches_caches_and_flags_the_map_around_the_vehicle",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let map = helsinki();
    let ways_xml = tmp.path().join("helsinki_ways.osm");
    std::fs::write(&ways_xml, cut_xml(map.ways(), [-90.0, -180.0, 90.0, 180.0])).unwrap();
    let server = Server::start(map.ways().to_vec());
    let rec = recording(tmp.path());

    let args = osm_node_args(tmp.path(), &server.url, &tmp.path().join("tile_cache"));
    let publisher = FramePublisher::new("osm_test_inputs", &rec.cameras);
    let listener = listen();

    let node = start_node("node", tmp.path(), &args);
    assert!(
        publisher.wait_for_node(Duration::from_secs(60)),
        "node:\n{}",
        node.log()
    );
    publisher.send_tf_static(&rec.tf_static);
    let mut drive = Drive {
        publisher: &publisher,
        rec: &rec,
        priors: &listener.priors,
        grids: &listener.grids,
        stamp_ns: 1_700_000_000_000_000_000,
        k: 0,
    };
    let raster = Raster {
        dir: tmp.path(),
        ways_xml: &ways_xml,
    };
    let diagnostics = &listener.diagnostics;

    let a = LatLon::new(60.1699, 24.9480);
    let prior_a = check_prior_from_overpass(&mut drive, &raster, diagnostics, &node, a);
    let (b, c) = fixes_b_and_c(&map, a);
    check_another_tile(&mut drive, &raster, &server, &node, b);
    check_server_gone(&mut drive, &server, diagnostics, node, c);
    let node = start_node("node_restarted", tmp.path(), &args);
    check_prior_from_cache(&mut drive, diagnostics, node, a, &prior_a);
}
