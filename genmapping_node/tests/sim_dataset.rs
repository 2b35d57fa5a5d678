//! The dataset writer and reader, the written OSM extract, and the corruptions.

use std::path::PathBuf;

use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::osm::{EgoPose, OsmPrior, OsmPriorConfig};
use genmapping::sim::corrupt::ALL_KINDS;
use genmapping::sim::osm_out::{OsmErrorModel, write_osm_xml};
use genmapping::sim::{
    Corruption, CorruptionContext, Dataset, DatasetWriter, Manifest, Severity, Simulator,
    procedural,
};

fn small_rig() -> Rig {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml");
    Rig::load(&path).unwrap().resized(&[(160, 90); 6]).unwrap()
}

fn manifest(rig: &Rig, sim: &Simulator) -> Manifest {
    let origin = sim.world().geo_origin;
    Manifest {
        world: "procedural".into(),
        seed: 4,
        frame_period_s: 0.5,
        ..Manifest::new(rig, BevGrid::default(), [origin.lat_deg, origin.lon_deg])
    }
}

#[test]
fn written_osm_loads_and_has_roads_near_the_ego() {
    let world = procedural::generate(4, 80.0);
    let xml = write_osm_xml(&world, 4, &OsmErrorModel::default());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("osm.osm");
    std::fs::write(&path, xml).unwrap();
    let prior = OsmPrior::load(&path, &OsmPriorConfig::default()).unwrap();
    assert!(!prior.map().ways().is_empty());
    let sim = Simulator::new(world, &small_rig(), BevGrid::default(), 0.5, 4, None);
    let f = sim.frame(3);
    let raster = prior
        .rasterize(
            &EgoPose::new(f.gps.lat, f.gps.lon, f.pose.yaw),
            &BevGrid::default(),
        )
        .unwrap();
    assert!(
        raster.road_cells() > 1000,
        "{} road cells",
        raster.road_cells()
    );
    // The ego's road passes within a few metres of the ego (map offset ≤ 3 m, GPS σ 0.5 m).
    let near = (-3..=3).flat_map(|i| (-40..=40).map(move |j| (i as f64, j as f64 * 0.1)));
    let hits = near
        .filter(|&(x, y)| raster.at_point(x, y) == Some(255))
        .count();
    assert!(hits > 0, "no road within 4 m of the ego");
}

#[test]
fn dataset_round_trip_and_interrupted_run_keeps_only_whole_frames() {
    let rig = small_rig();
    let sim = Simulator::new(
        procedural::generate(4, 80.0),
        &rig,
        BevGrid::default(),
        0.5,
        4,
        None,
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let xml = write_osm_xml(sim.world(), 4, &OsmErrorModel::default());
    let mut w = DatasetWriter::create(&out, manifest(&rig, &sim), &rig, Some(&xml)).unwrap();
    let frames: Vec<_> = (0..2).map(|k| sim.frame(k)).collect();
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    // The third frame fails half-way (an image buffer too short for its size): an error, as a
    // crash mid-frame would be.
    let mut broken = sim.frame(2);
    broken.images[3].rgb.truncate(10);
    assert!(w.write_frame(&broken).is_err());
    // A ground truth or drivable area of another size than the grid is refused, by name,
    // before anything of the frame is written.
    for what in ["ground truth", "drivable area"] {
        let mut bad = sim.frame(2);
        match what {
            "ground truth" => bad.gt.truncate(10),
            _ => bad.drivable.truncate(10),
        }
        let e = w.write_frame(&bad).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{what} of 10 cells for a 400×200 grid")),
            "{e}"
        );
    }
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 2);
    assert_eq!(ds.manifest().frames.len(), 2);
    let names: Vec<String> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut names = names;
    names.sort();
    assert_eq!(names, ["000000", "000001"], "only complete frames remain");
    let back = ds.frame(1).unwrap();
    assert!(
        back.images == frames[1].images,
        "images differ after reading back"
    );
    assert!(back.gt == frames[1].gt, "ground truth differs");
    assert!(
        back.perspective_gt == frames[1].perspective_gt,
        "perspective GT differs"
    );
    assert!(back.elements == frames[1].elements, "polylines differ");
    assert!(
        back.drivable == frames[1].drivable && back.drivable.contains(&1),
        "drivable area differs"
    );
    assert_eq!(back.pose, frames[1].pose);
    assert_eq!(ds.rig().cameras.len(), 6);
    assert_eq!(ds.rig().cameras[0].model.width, 160);
    // The calibration file keeps the rig's attribution and licence.
    assert_eq!(ds.rig().source, rig.source);
    assert!(ds.rig().source.contains("nuScenes"), "{}", ds.rig().source);
    // A second writer into the same folder is refused.
    assert!(DatasetWriter::create(&out, manifest(&rig, &sim), &rig, Some(&xml)).is_err());
    // A frame without drivable.png (a real scene's) reads with an empty plane; a plane of
    // other values, or of another size, is an error naming the file.
    let drv = out.join("frames/000001/drivable.png");
    std::fs::remove_file(&drv).unwrap();
    assert!(ds.frame(1).unwrap().drivable.is_empty());
    let g = BevGrid::default();
    image::GrayImage::from_raw(g.cols as u32, g.rows as u32, vec![7; g.len()])
        .unwrap()
        .save(&drv)
        .unwrap();
    let err = ds.frame(1).unwrap_err().to_string();
    assert!(
        err.contains("drivable.png") && err.contains("value 7"),
        "{err}"
    );
    image::GrayImage::from_raw(4, 3, vec![0; 12])
        .unwrap()
        .save(&drv)
        .unwrap();
    let err = ds.frame(1).unwrap_err().to_string();
    assert!(err.contains("drivable.png") && err.contains("4×3"), "{err}");
}

fn mad(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn hard_corruptions_change_images_more_than_easy_and_are_deterministic() {
    let rig = small_rig();
    let sim = Simulator::new(
        procedural::generate(6, 80.0),
        &rig,
        BevGrid::default(),
        0.5,
        6,
        None,
    );
    let boxes: Vec<_> = sim
        .world()
        .boxes
        .iter()
        .map(|b| genmapping::sim::PlacedBox::at(b, 0.0))
        .collect();
    let pose = sim.pose(0);
    let light = genmapping::sim::Conditions::plain([0.3, 0.3, 0.9], 1);
    let renders: Vec<_> = (0..6)
        .map(|k| {
            sim.renderer().render_camera(
                sim.world(),
                &boxes,
                (pose.x, pose.y, pose.yaw),
                k,
                &light,
                Default::default(),
            )
        })
        .collect();
    for kind in ALL_KINDS {
        let mut score = [0.0; 2];
        for (si, severity) in [Severity::Easy, Severity::Hard].into_iter().enumerate() {
            let c = Corruption { kind, severity };
            for frame in 0..4 {
                for (k, r) in renders.iter().enumerate() {
                    let ctx = CorruptionContext {
                        seed: 9,
                        frame,
                        camera: k,
                        cameras: 6,
                    };
                    let mut a = r.rgb.clone();
                    c.apply(&mut a, r.width, r.height, Some(&r.depth), &ctx);
                    let mut b = r.rgb.clone();
                    c.apply(&mut b, r.width, r.height, Some(&r.depth), &ctx);
                    assert_eq!(a, b, "{c} is not deterministic");
                    score[si] += mad(&a, &r.rgb);
                }
            }
        }
        eprintln!(
            "{}: easy {:.2} hard {:.2}",
            kind.name(),
            score[0] / 24.0,
            score[1] / 24.0
        );
        assert!(score[0] > 0.0, "{} easy changes nothing", kind.name());
        assert!(
            score[1] > score[0],
            "{}: hard {} ≤ easy {}",
            kind.name(),
            score[1],
            score[0]
        );
    }
    assert_eq!(
        "fog:hard".parse::<Corruption>().unwrap().to_string(),
        "fog:hard"
    );
    assert!("fog:medium".parse::<Corruption>().is_err());
    assert!("smoke:easy".parse::<Corruption>().is_err());
}
