//! Lanelet2 worlds: the Karlsruhe example map gives all three classes and a drivable route.

use std::path::PathBuf;

use genmapping::classes::ElementClass;
use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::osm::{OsmPrior, OsmPriorConfig};
use genmapping::sim::osm_out::{OsmErrorModel, write_osm_xml};
use genmapping::sim::world::Surface;
use genmapping::sim::{Simulator, lanelet2};

fn map() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../params/osm/lanelet2_karlsruhe_mapping_example.osm")
}

#[test]
fn karlsruhe_world_has_every_class_and_the_ego_stays_on_the_road() {
    let world = lanelet2::load_world(&map(), 1).unwrap();
    for class in [
        ElementClass::Divider,
        ElementClass::PedCrossing,
        ElementClass::Boundary,
    ] {
        let n = world.elements.iter().filter(|e| e.class == class).count();
        assert!(n > 5, "{} {} elements", n, class.name());
    }
    assert!(
        world
            .elements
            .iter()
            .filter(|e| e.class == ElementClass::PedCrossing)
            .all(|e| e.closed)
    );
    let rig = Rig {
        name: "none".into(),
        source: String::new(),
        cameras: vec![],
    };
    let sim = Simulator::new(world, &rig, BevGrid::default(), 0.5, 1, None);
    let max = sim.max_frames();
    assert!(max >= 40, "route allows only {max} frames");
    for k in (0..max).step_by(5) {
        let p = sim.pose(k);
        assert_eq!(
            sim.world().surface_at(p.x, p.y),
            Surface::Road,
            "frame {k} off the road"
        );
    }
    let (gt, _) = sim.ground_truth(10);
    for id in [1u8, 3] {
        assert!(
            gt.iter().filter(|&&c| c == id).count() > 100,
            "class {id} missing at frame 10"
        );
    }
}

#[test]
fn karlsruhe_osm_extract_loads() {
    let world = lanelet2::load_world(&map(), 2).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("osm.osm");
    std::fs::write(&path, write_osm_xml(&world, 2, &OsmErrorModel::default())).unwrap();
    let prior = OsmPrior::load(&path, &OsmPriorConfig::default()).unwrap();
    assert!(prior.map().ways().len() >= 2);
}

#[test]
fn missing_or_broken_maps_are_typed_errors() {
    let e = lanelet2::load_world(std::path::Path::new("/nonexistent.osm"), 0).unwrap_err();
    assert!(e.to_string().contains("/nonexistent.osm"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.osm");
    std::fs::write(&p, "<osm><node id='1' lat='x' lon='2'/></osm>").unwrap();
    let e = lanelet2::load_world(&p, 0).unwrap_err();
    assert!(
        e.to_string().contains("bad.osm") && e.to_string().contains("lat/lon"),
        "{e}"
    );
}

#[test]
fn the_same_map_and_seed_give_the_same_world_to_the_last_bit() {
    // The weights are rebuilt from renders of this map, so a load must not depend on the
    // order a hash map happens to visit the nodes in.
    let a = lanelet2::load_world(&map(), 101).unwrap();
    for _ in 0..3 {
        let b = lanelet2::load_world(&map(), 101).unwrap();
        assert_eq!(
            (
                a.geo_origin.lat_deg.to_bits(),
                a.geo_origin.lon_deg.to_bits()
            ),
            (
                b.geo_origin.lat_deg.to_bits(),
                b.geo_origin.lon_deg.to_bits()
            )
        );
        assert_eq!(a.elements, b.elements);
        assert_eq!(a.ego_path, b.ego_path);
    }
}
