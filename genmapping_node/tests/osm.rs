//! The OSM prior on real data: the bundled Helsinki extract and XML/PBF fixtures cut from it.
//!
//! Expected values come from the files themselves through other tools (osmium-tool, Python's
//! xml.etree over `osmium cat` output, or osmpbf iterated directly here), never from the loader.

use std::path::{Path, PathBuf};

use genmapping::grid::BevGrid;
use genmapping::osm::{
    EgoPose, LatLon, MapFormat, OsmError, OsmMap, OsmPrior, OsmPriorConfig, ROAD,
};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn helsinki() -> PathBuf {
    repo().join("params/osm/helsinki.osm.pbf")
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn default_highways() -> Vec<String> {
    OsmPriorConfig::default().highways
}

/// Annankatu (way 21081120, `highway=residential`), its straight 110 m segment between nodes
/// 292859324 and 3395239427. Coordinates read with
/// `osmium getid -f osm params/osm/helsinki.osm.pbf n292859324 n3395239427 w21081120`;
/// [`segment_coordinates_are_the_files`] re-reads them from the PBF with osmpbf directly. The
/// segment was picked (Python over `osmium cat` output) because no other drivable way comes
/// within 5–15 m of it sideways over ±30 m along it.
const ANNANKATU_WAY: i64 = 21081120;
const SEG_A: (i64, f64, f64) = (292859324, 60.165196, 24.939259);
const SEG_B: (i64, f64, f64) = (3395239427, 60.1660127, 24.938112);

/// The segment in a local east/north approximation of its own (sphere, R = 6371 km), kept
/// independent of the module's geodesy: (midpoint, bearing counter-clockwise from east, length).
fn annankatu_segment() -> (LatLon, f64, f64) {
    let (_, lat_a, lon_a) = SEG_A;
    let (_, lat_b, lon_b) = SEG_B;
    let r = 6_371_000.0f64;
    let lat_m = (lat_a + lat_b) / 2.0;
    let east = (lon_b - lon_a).to_radians() * r * lat_m.to_radians().cos();
    let north = (lat_b - lat_a).to_radians() * r;
    let mid = LatLon::new(lat_m, (lon_a + lon_b) / 2.0);
    (mid, north.atan2(east), east.hypot(north))
}

#[test]
fn segment_coordinates_are_the_files() {
    use osmpbf::{Element, ElementReader};
    let mut found = Vec::new();
    let mut refs = Vec::new();
    ElementReader::from_path(helsinki())
        .unwrap()
        .for_each(|e| match e {
            Element::DenseNode(n) if n.id() == SEG_A.0 || n.id() == SEG_B.0 => {
                found.push((n.id(), n.lat(), n.lon()))
            }
            Element::Way(w) if w.id() == ANNANKATU_WAY => refs = w.refs().collect(),
            _ => {}
        })
        .unwrap();
    found.sort_by_key(|f| f.0);
    assert_eq!(found.len(), 2);
    for (id, lat, lon) in [SEG_A, SEG_B] {
        let f = found.iter().find(|f| f.0 == id).unwrap();
        assert!(
            (f.1 - lat).abs() < 1e-7 && (f.2 - lon).abs() < 1e-7,
            "{f:?}"
        );
    }
    // Consecutive in the way, so the segment really is one straight piece of it.
    let i = refs.iter().position(|&r| r == SEG_A.0).unwrap();
    assert_eq!(refs[i + 1], SEG_B.0);
}

#[test]
fn helsinki_loads_with_the_counts_of_the_file() {
    let map = OsmMap::load(helsinki(), &default_highways()).unwrap();
    let s = map.stats();
    // osmium fileinfo -e: 24260 nodes, 5130 ways. Python over `osmium cat` XML, same filter:
    // 965 ways with ≥ 2 nodes in the file, 186 references to absent nodes, 37 ways left < 2.
    assert_eq!((s.nodes_read, s.ways_read), (24260, 5130));
    assert_eq!(
        (s.ways_kept, s.missing_node_refs, s.ways_too_short),
        (965, 186, 37)
    );
    assert_eq!(map.format(), Some(MapFormat::Pbf));
    let w = map.ways().iter().find(|w| w.id == ANNANKATU_WAY).unwrap();
    assert_eq!(w.name.as_deref(), Some("Annankatu"));
    assert_eq!(w.highway, "residential");
    let i = w.node_ids.iter().position(|&n| n == SEG_A.0).unwrap();
    assert_eq!(w.coords[i], LatLon::new(SEG_A.1, SEG_A.2));
    assert_eq!(w.node_ids[i + 1], SEG_B.0);
    assert_eq!(w.coords[i + 1], LatLon::new(SEG_B.1, SEG_B.2));
}

/// Number of road cells in column `col`.
fn column_count(r: &genmapping::osm::OsmRaster, col: usize) -> usize {
    (0..r.grid.rows)
        .filter(|&row| r.get(row, col) == ROAD)
        .count()
}

/// Number of road cells in row `row`.
fn row_count(r: &genmapping::osm::OsmRaster, row: usize) -> usize {
    (0..r.grid.cols)
        .filter(|&col| r.get(row, col) == ROAD)
        .count()
}

#[test]
fn annankatu_lies_along_x_when_heading_along_it_and_along_y_when_turned() {
    let prior = OsmPrior::load(helsinki(), &OsmPriorConfig::default()).unwrap();
    let (mid, bearing, len) = annankatu_segment();
    assert!(len > 100.0, "segment length {len}");
    let g = BevGrid::default();

    let r = prior
        .rasterize(&EgoPose::new(mid.lat_deg, mid.lon_deg, bearing), &g)
        .unwrap();
    assert!(r.ways_near >= 1);
    // The segment spans ±55 m along x, beyond the grid: every column crosses it near y = 0
    // (rows 99–101 are within ±0.23 m of it), with the 5-cell stroke and nothing else there.
    for col in 0..g.cols {
        for row in 99..=101 {
            assert_eq!(r.get(row, col), ROAD, "row {row} col {col}");
        }
        let n = column_count(&r, col);
        assert!((4..=6).contains(&n), "col {col}: {n} road cells");
    }
    // y = ±10 m: no road (rows 33 and 166).
    for y in [-10.0, 10.0] {
        let (row, _) = g.cell_of(0.0, y).unwrap();
        assert_eq!(row_count(&r, row), 0, "y = {y}");
    }

    // Heading 90° to the left of the street: it now runs along y through x = 0.
    let r = prior
        .rasterize(
            &EgoPose::new(
                mid.lat_deg,
                mid.lon_deg,
                bearing + std::f64::consts::FRAC_PI_2,
            ),
            &g,
        )
        .unwrap();
    for row in 0..g.rows {
        for col in 199..=201 {
            assert_eq!(r.get(row, col), ROAD, "row {row} col {col}");
        }
        let n = row_count(&r, row);
        assert!((4..=6).contains(&n), "row {row}: {n} road cells");
    }
    for x in [-10.0, 10.0] {
        let (_, col) = g.cell_of(x, 0.0).unwrap();
        assert_eq!(column_count(&r, col), 0, "x = {x}");
    }
}

#[test]
fn xml_and_pbf_of_the_same_data_give_identical_maps_and_rasters() {
    let xml = OsmMap::load(fixture("helsinki_annankatu.osm"), &default_highways()).unwrap();
    let pbf = OsmMap::load(fixture("helsinki_annankatu.osm.pbf"), &default_highways()).unwrap();
    assert_eq!(xml.format(), Some(MapFormat::Xml));
    assert_eq!(pbf.format(), Some(MapFormat::Pbf));
    assert_eq!(xml.ways(), pbf.ways());
    assert_eq!(xml.stats(), pbf.stats());
    // Python over the XML fixture: 327 nodes, 113 ways, 64 kept, 16 absent refs, 3 too short.
    let s = xml.stats();
    assert_eq!(
        (
            s.nodes_read,
            s.ways_read,
            s.ways_kept,
            s.missing_node_refs,
            s.ways_too_short
        ),
        (327, 113, 64, 16, 3)
    );

    let full = OsmMap::load(helsinki(), &default_highways()).unwrap();
    let (mid, bearing, _) = annankatu_segment();
    let g = BevGrid::default();
    let mut drawn = 0;
    for (dlat, dlon) in [
        (0.0, 0.0),
        (0.0003, -0.0006),
        (-0.0004, 0.001),
        (0.0002, 0.002),
    ] {
        for yaw in [bearing, 0.3, -2.0] {
            let pose = EgoPose::new(mid.lat_deg + dlat, mid.lon_deg + dlon, yaw);
            let a = xml.rasterize(&pose, &g, 5).unwrap();
            let b = pbf.rasterize(&pose, &g, 5).unwrap();
            assert_eq!(a, b, "{pose:?}");
            drawn += a.road_cells();
            // The cut holds every way near its middle, so the full extract agrees there.
            if dlat == 0.0 {
                assert_eq!(a.data, full.rasterize(&pose, &g, 5).unwrap().data);
            }
        }
    }
    assert!(drawn > 10_000, "the fixes see roads: {drawn} cells");
}

#[test]
fn the_highway_filter_is_honoured() {
    let (mid, bearing, _) = annankatu_segment();
    let pose = EgoPose::new(mid.lat_deg, mid.lon_deg, bearing);
    let g = BevGrid::default();
    let all = OsmMap::load(helsinki(), &default_highways()).unwrap();
    let no_res: Vec<String> = default_highways()
        .into_iter()
        .filter(|h| h != "residential")
        .collect();
    let without = OsmMap::load(helsinki(), &no_res).unwrap();
    // Python over the XML: 231 of the 965 kept ways are residential.
    assert_eq!(all.ways().len() - without.ways().len(), 231);
    assert!(without.ways().iter().all(|w| w.highway != "residential"));
    let a = all.rasterize(&pose, &g, 5).unwrap();
    let b = without.rasterize(&pose, &g, 5).unwrap();
    // Annankatu is residential and alone here: the raster empties.
    assert!(a.road_cells() > 1500);
    assert_eq!(b.road_cells(), 0);
    // Removing a class only ever removes cells.
    assert!(a.data.iter().zip(&b.data).all(|(x, y)| x >= y));

    let primary_only = OsmMap::load(helsinki(), &["primary".to_string()]).unwrap();
    assert!(primary_only.ways().iter().all(|w| w.highway == "primary"));
    assert!(!primary_only.ways().is_empty());
}

#[test]
fn a_fix_far_from_any_road_gives_an_empty_raster() {
    let map = OsmMap::load(helsinki(), &default_highways()).unwrap();
    let g = BevGrid::default();
    // The Gulf of Finland 7 km south of the extract, and the other side of the world.
    for (lat, lon) in [(60.10, 24.95), (0.0, 0.0), (-60.17, -155.06)] {
        let r = map.rasterize(&EgoPose::new(lat, lon, 1.0), &g, 5).unwrap();
        assert_eq!((r.ways_near, r.road_cells()), (0, 0));
        assert_eq!(r.data.len(), 80_000);
    }
    let e = map
        .rasterize(&EgoPose::new(60.17, f64::NAN, 0.0), &g, 5)
        .unwrap_err();
    assert!(matches!(e, OsmError::BadFix { .. }));
}

fn expect_err_naming(path: &Path) -> OsmError {
    let e = OsmMap::load(path, &default_highways()).expect_err("should fail");
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    assert!(e.to_string().contains(&name), "{e} does not name {name}");
    e
}

#[test]
fn missing_truncated_and_garbage_files_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = expect_err_naming(&dir.path().join("no_such_map.osm.pbf"));
    assert!(matches!(e, OsmError::Io { .. }), "{e}");

    let bytes = std::fs::read(helsinki()).unwrap();
    for n in [
        0,
        3,
        10,
        100,
        1000,
        bytes.len() / 3,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let p = dir.path().join(format!("helsinki_first_{n}.osm.pbf"));
        std::fs::write(&p, &bytes[..n]).unwrap();
        let e = expect_err_naming(&p);
        assert!(
            matches!(e, OsmError::Pbf { .. } | OsmError::Format { .. }),
            "{n}: {e}"
        );
    }

    let xml = std::fs::read(fixture("helsinki_annankatu.osm")).unwrap();
    let p = dir.path().join("half.osm");
    std::fs::write(&p, &xml[..xml.len() / 2]).unwrap();
    assert!(matches!(expect_err_naming(&p), OsmError::Xml { .. }));
    let p = dir.path().join("unclosed.osm");
    let unclosed = String::from_utf8_lossy(&xml).replace("</osm>", "");
    std::fs::write(&p, unclosed).unwrap();
    let e = expect_err_naming(&p);
    assert!(e.to_string().contains("still open"), "{e}");
    let p = dir.path().join("garbage.osm");
    std::fs::write(
        &p,
        b"<osm><node id=\"1\" lat=60 lon=\"x\"/>\x00\xff garbage",
    )
    .unwrap();
    assert!(matches!(expect_err_naming(&p), OsmError::Xml { .. }));
}

#[test]
fn no_cut_or_corruption_of_the_pbf_panics() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("helsinki_annankatu.osm.pbf")).unwrap();
    let p = dir.path().join("mangled.osm.pbf");
    // Deterministic pseudo-random positions (xorshift), so a failure reproduces.
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut errors = 0;
    for i in 0..120 {
        let mut b = bytes.clone();
        if i % 2 == 0 {
            b.truncate((next() % bytes.len() as u64) as usize);
        } else {
            for _ in 0..4 {
                let k = (next() % b.len() as u64) as usize;
                b[k] ^= (next() & 0xFF) as u8 | 1;
            }
        }
        std::fs::write(&p, &b).unwrap();
        // Either outcome is fine; a panic is not.
        if OsmMap::load(&p, &default_highways()).is_err() {
            errors += 1;
        }
    }
    assert!(errors > 60, "only {errors} of 120 mangled files refused");
}
