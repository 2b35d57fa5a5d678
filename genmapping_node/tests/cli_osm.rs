//! `genmapping osm` end to end: the built binary against the library.

use std::path::{Path, PathBuf};
use std::process::Command;

use genmapping::grid::BevGrid;
use genmapping::osm::{EgoPose, OsmPrior, OsmPriorConfig};

fn helsinki() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/osm/helsinki.osm.pbf")
}

fn genmapping() -> Command {
    Command::new(env!("CARGO_BIN_EXE_genmapping"))
}

// Annankatu's midpoint and bearing (see tests/osm.rs); any fix with roads would do here.
const LAT: f64 = 60.16560435;
const LON: f64 = 24.9386855;
const YAW_DEG: f64 = 114.3;

#[test]
fn writes_the_library_raster_as_a_400_by_200_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("osm.png");
    let o = genmapping()
        .args(["osm", "--map"])
        .arg(helsinki())
        .args(["--lat", &LAT.to_string(), "--lon", &LON.to_string()])
        .args(["--yaw-deg", &YAW_DEG.to_string(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let img = image::open(&out).unwrap();
    assert_eq!(img.color(), image::ColorType::L8);
    let img = img.into_luma8();
    assert_eq!(img.dimensions(), (400, 200));

    let prior = OsmPrior::load(helsinki(), &OsmPriorConfig::default()).unwrap();
    let r = prior
        .rasterize(
            &EgoPose::new(LAT, LON, YAW_DEG.to_radians()),
            &BevGrid::default(),
        )
        .unwrap();
    // Unflipped: PNG row 0 is grid row 0 (y_min).
    assert_eq!(img.as_raw(), &r.data);
    assert!(r.road_cells() > 1000);
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    assert!(
        stdout.contains(&format!("{} road cells", r.road_cells())),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("{} ways near", r.ways_near)),
        "{stdout}"
    );
}

#[test]
fn grid_and_thickness_options_shape_the_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("small.png");
    let o = genmapping()
        .args(["osm", "--map"])
        .arg(helsinki())
        .args(["--lat", &LAT.to_string(), "--lon", &LON.to_string()])
        .args([
            "--yaw-deg",
            "-45",
            "--thickness",
            "3",
            "--range-x",
            "-10,20",
        ])
        .args(["--range-y", "-5,5", "--resolution", "0.5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).unwrap().into_luma8();
    assert_eq!(img.dimensions(), (60, 20));
    let grid = BevGrid::new([-10.0, 20.0], [-5.0, 5.0], 0.5).unwrap();
    let prior = OsmPrior::load(
        helsinki(),
        &OsmPriorConfig {
            thickness_cells: 3,
            ..OsmPriorConfig::default()
        },
    )
    .unwrap();
    let r = prior
        .rasterize(&EgoPose::new(LAT, LON, (-45f64).to_radians()), &grid)
        .unwrap();
    assert_eq!(img.as_raw(), &r.data);
}

#[test]
fn a_missing_map_fails_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.osm.pbf");
    let out = dir.path().join("osm.png");
    let o = genmapping()
        .args(["osm", "--map"])
        .arg(&missing)
        .args([
            "--lat",
            "60.17",
            "--lon",
            "24.94",
            "--yaw-deg",
            "0",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("nowhere.osm.pbf"), "{stderr}");
    assert!(!out.exists());
}
