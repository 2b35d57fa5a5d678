use std::path::Path;

use super::*;
use crate::classes::ElementClass;
use crate::ipm::IpmCache;
use crate::osm::{OsmPrior, OsmPriorConfig, ROAD};

fn nuscenes_small() -> Rig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml");
    let rig = Rig::load(&path).unwrap();
    rig.resized(&vec![(160, 90); rig.cameras.len()]).unwrap()
}

/// A predictor that maps brightness through the real IPM: bright cells are "divider", the
/// rest background, and (to see the prior arrive) road cells of the OSM raster add to
/// "boundary". It stands for the network in tests of what the pipeline does around it.
struct BrightnessModel {
    grid: BevGrid,
    cache: IpmCache,
    saw_prior: Option<usize>,
}

impl MapPredictor for BrightnessModel {
    fn grid(&self) -> BevGrid {
        self.grid
    }

    fn set_grid(&mut self, grid: BevGrid, _plane_height: f64) {
        self.grid = grid;
    }

    fn predict(
        &mut self,
        rig: &Rig,
        images: &[Option<RgbView<'_>>],
        osm: Option<&OsmRaster>,
    ) -> Result<Prediction, PipelineError> {
        self.saw_prior = osm.map(|r| r.road_cells());
        let ipm = self
            .cache
            .get(rig, &self.grid, 0.0)
            .apply_rgb(images)
            .map_err(|e| PipelineError::Model(e.to_string()))?;
        let n = self.grid.len();
        let mut probs = vec![0.0f32; NUM_CLASSES * n];
        for i in 0..n {
            let b = f32::from(ipm.rgb[i * 3]) / 255.0;
            let road = osm.map_or(0.0, |r| f32::from(u8::from(r.data[i] == ROAD)));
            let boundary = 0.3 * road;
            probs[n + i] = b * (1.0 - boundary);
            probs[3 * n + i] = boundary;
            probs[i] = 1.0 - probs[n + i] - boundary;
        }
        Ok(Prediction {
            drivable: None,
            probs,
            ipm,
            prepare_ms: 0.0,
            forward_ms: 0.0,
        })
    }
}

fn pipeline(osm: Option<OsmPrior>) -> Pipeline {
    Pipeline::with_model(
        Box::new(BrightnessModel {
            grid: BevGrid::default(),
            cache: IpmCache::new(),
            saw_prior: None,
        }),
        PipelineConfig {
            osm: osm.map(Into::into),
            vectorize: VectorizeConfig::default(),
        },
    )
}

/// Images with a bright vertical stripe in the lower middle: a line on the road ahead.
fn stripe_images(rig: &Rig) -> Vec<Vec<u8>> {
    rig.cameras
        .iter()
        .map(|c| {
            let (w, h) = (c.model.width as usize, c.model.height as usize);
            let mut d = vec![20u8; w * h * 3];
            for v in h / 2..h {
                for u in w / 2 - 3..w / 2 + 3 {
                    d[(v * w + u) * 3..(v * w + u) * 3 + 3].copy_from_slice(&[250, 250, 250]);
                }
            }
            d
        })
        .collect()
}

fn views<'a>(rig: &Rig, data: &'a [Vec<u8>]) -> Vec<Option<RgbView<'a>>> {
    rig.cameras
        .iter()
        .zip(data)
        .map(|(c, d)| {
            Some(RgbView {
                width: c.model.width as usize,
                height: c.model.height as usize,
                data: d,
            })
        })
        .collect()
}

#[test]
fn argmax_takes_the_largest_class_and_background_where_unseen() {
    // Three cells: divider wins, boundary wins, unseen.
    let probs = [
        0.1, 0.1, 0.1, // background
        0.7, 0.2, 0.1, // divider
        0.1, 0.1, 0.1, // ped_crossing
        0.1, 0.6, 0.7, // boundary
    ];
    assert_eq!(argmax_classes(&probs, &[1, 2, 0], 3), vec![1, 3, 0]);
    // Ties keep the lower class.
    assert_eq!(argmax_classes(&[0.5, 0.5, 0.0, 0.0], &[1], 1), vec![0]);
}

#[test]
fn a_frame_becomes_classes_elements_and_timings() {
    let rig = nuscenes_small();
    let data = stripe_images(&rig);
    let mut p = pipeline(None);
    let out = p
        .run(&Frame {
            stamp_ns: 42,
            rig: &rig,
            images: views(&rig, &data),
            fix: None,
            yaw: None,
        })
        .unwrap();
    let n = out.grid.len();
    assert_eq!(out.stamp_ns, 42);
    assert_eq!(
        (out.probs.len(), out.ipm.count.len(), out.classes.len()),
        (4 * n, n, n)
    );
    // The stripe ahead of the front camera is a divider; cells nobody sees are background.
    assert!(out.classes.iter().filter(|&&c| c == 1).count() > 50);
    for i in 0..n {
        if !out.is_seen(i) {
            assert_eq!(out.classes[i], 0);
        }
    }
    assert!(
        out.elements
            .iter()
            .any(|e| e.class == ElementClass::Divider)
    );
    assert_eq!(out.prior, PriorState::NoMap);
    assert!(out.missing_cameras.is_empty());
    assert!(out.times.total_ms >= out.times.model_ms);
    assert_eq!(out.class_probs(1).len(), n);
    assert!(out.class_probs(7).is_empty());
    // The same frame again gives the same map (the node and offline runs must agree).
    let again = p
        .run(&Frame {
            stamp_ns: 42,
            rig: &rig,
            images: views(&rig, &data),
            fix: None,
            yaw: None,
        })
        .unwrap();
    assert_eq!(again.probs, out.probs);
    assert_eq!(again.elements, out.elements);
    assert_eq!(p.frames(), 2);
}

#[test]
fn a_missing_camera_is_named_and_its_cells_go_unseen() {
    let rig = nuscenes_small();
    let data = stripe_images(&rig);
    let mut p = pipeline(None);
    let full = p
        .run(&Frame {
            stamp_ns: 1,
            rig: &rig,
            images: views(&rig, &data),
            fix: None,
            yaw: None,
        })
        .unwrap();
    let mut images = views(&rig, &data);
    images[1] = None;
    let out = p
        .run(&Frame {
            stamp_ns: 2,
            rig: &rig,
            images,
            fix: None,
            yaw: None,
        })
        .unwrap();
    assert_eq!(out.missing_cameras, vec![rig.cameras[1].model.name.clone()]);
    let seen = |o: &MapOutput| o.ipm.count.iter().filter(|&&c| c > 0).count();
    assert!(seen(&out) < seen(&full));
}

#[test]
fn bad_frames_are_errors_not_panics() {
    let rig = nuscenes_small();
    let data = stripe_images(&rig);
    let mut p = pipeline(None);
    let mut images = views(&rig, &data);
    images.pop();
    assert!(matches!(
        p.run(&Frame {
            stamp_ns: 0,
            rig: &rig,
            images,
            fix: None,
            yaw: None
        }),
        Err(PipelineError::CameraCount { .. })
    ));
    assert!(matches!(
        p.run(&Frame {
            stamp_ns: 0,
            rig: &rig,
            images: vec![None; rig.cameras.len()],
            fix: None,
            yaw: None
        }),
        Err(PipelineError::NoImages)
    ));
}

#[test]
fn the_prior_needs_a_map_a_fix_and_a_heading() {
    let osm_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/helsinki_annankatu.osm");
    let prior = OsmPrior::load(&osm_path, &OsmPriorConfig::default()).unwrap();
    let (lat, lon) = {
        let w = &prior.map().ways()[0];
        (w.coords[0].lat_deg, w.coords[0].lon_deg)
    };
    let rig = nuscenes_small();
    let data = stripe_images(&rig);
    let mut p = pipeline(Some(prior));
    let mut run = |fix: Option<LatLon>, yaw: Option<f64>| {
        p.run(&Frame {
            stamp_ns: 0,
            rig: &rig,
            images: views(&rig, &data),
            fix,
            yaw,
        })
        .unwrap()
        .prior
    };
    assert_eq!(run(None, Some(0.0)), PriorState::NoFix);
    let fix = Some(LatLon::new(lat, lon));
    assert_eq!(run(fix, None), PriorState::NoHeading);
    assert!(matches!(run(fix, Some(0.3)), PriorState::Used { road_cells, .. } if road_cells > 0));
    assert!(matches!(
        run(Some(LatLon::new(f64::NAN, lon)), Some(0.0)),
        PriorState::Failed(_)
    ));
}

#[test]
fn the_drivable_edge_is_drawn_five_cells_wide_along_seen_edges_only() {
    let (rows, cols) = (20, 30);
    // A road of rows 6..=13 across the whole grid, every cell seen.
    let drivable: Vec<f32> = (0..rows * cols)
        .map(|i| {
            if (6..=13).contains(&(i / cols)) {
                0.9
            } else {
                0.1
            }
        })
        .collect();
    let seen = vec![1u8; rows * cols];
    let edge = drivable_edge(&drivable, &seen, rows, cols);
    let row = |e: &[f32], r: usize| e[r * cols + 7];
    assert!(edge.iter().all(|e| (0.0..=1.0).contains(e)));
    // Across the edge one side is drivable and the other not: 0.9·0.9 + 0.1·0.1 = 0.82. The
    // edges lie between rows 5|6 and 13|14, drawn from rows 5 and 13 and five rows around them;
    // within the road or beyond it, two cells alike still differ with 0.9·0.1 + 0.1·0.9 = 0.18.
    for r in 0..rows {
        let near = (3..=7).contains(&r) || (11..=15).contains(&r);
        let want = if near { 0.82 } else { 0.18 };
        assert!(
            (row(&edge, r) - want).abs() < 1e-5,
            "row {r}: {}",
            row(&edge, r)
        );
    }
    // Against unseen cells there is no edge, and unseen cells get none.
    let mut half = seen.clone();
    for v in &mut half[..6 * cols] {
        *v = 0;
    }
    let edge = drivable_edge(&drivable, &half, rows, cols);
    assert!((0..6).all(|r| row(&edge, r) == 0.0));
    assert!((row(&edge, 7) - 0.18).abs() < 1e-5 && (row(&edge, 13) - 0.82).abs() < 1e-5);
    // A certain road and a certain verge: the edge is certain, the rest 0.
    let sure: Vec<f32> = drivable.iter().map(|&p| p.round()).collect();
    let edge = drivable_edge(&sure, &seen, rows, cols);
    assert_eq!(row(&edge, 5), 1.0);
    assert_eq!(row(&edge, 9), 0.0);
}
