//! A [`MapOutput`] as the node's output messages: the class grids, the element and marker
//! arrays, the IPM and OSM-prior debug images and the timing record (docs/DESIGN.md, Topics and
//! parameters).

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::genmapping::{MapElement, MapElementArray, Timing};
use genmapping_msgs::geometry_msgs::{Point, Pose, Vector3};
use genmapping_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use genmapping_msgs::sensor_msgs::Image;
use genmapping_msgs::std_msgs::{ColorRGBA, Header};
use genmapping_msgs::visualization_msgs::{Marker, MarkerArray};

use super::tracker::Assignment;
use crate::classes::{self, ElementClass};
use crate::grid::BevGrid;
use crate::ipm::IpmImage;
use crate::pipeline::MapOutput;

/// Width of the marker lines, metres.
pub const MARKER_WIDTH_M: f64 = 0.2;

/// The colour of a class's markers, the class colour of every picture.
pub fn class_color(class: u8) -> ColorRGBA {
    let [r, g, b] = classes::class_color(class).map(|v| f32::from(v) / 255.0);
    ColorRGBA { r, g, b, a: 1.0 }
}

/// A header in `frame_id` at `stamp_ns`.
pub fn header(stamp_ns: i64, frame_id: &str) -> Header {
    Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: frame_id.to_string(),
    }
}

/// Grid metadata: the BEV grid as `nav_msgs/OccupancyGrid` places it (origin at its corner).
pub fn map_info(grid: &BevGrid, plane_height: f64) -> MapMetaData {
    MapMetaData {
        map_load_time: Time::default(),
        resolution: grid.resolution as f32,
        width: grid.cols as u32,
        height: grid.rows as u32,
        origin: Pose {
            position: Point {
                x: grid.x_min,
                y: grid.y_min,
                z: plane_height,
            },
            ..Pose::default()
        },
    }
}

/// Cell values of the frame's OSM prior: 100 on road, 0 elsewhere, −1 where it is unknown (a
/// tile of the patch was not there, or there was no prior: no fix or no heading).
pub fn prior_cells(out: &MapOutput) -> Vec<i8> {
    let n = out.grid.len();
    let Some(raster) = out.prior_raster.as_ref().filter(|r| r.len() == n) else {
        return vec![-1; n];
    };
    let unknown = out.prior_unknown.as_ref().filter(|u| u.len() == n);
    (0..n)
        .map(|i| {
            if unknown.is_some_and(|u| u[i]) {
                -1
            } else if raster[i] == crate::osm::ROAD {
                100
            } else {
                0
            }
        })
        .collect()
}

/// `~/debug/osm_prior`: the rasterized prior of the frame on the map layers' grid.
pub fn prior_grid(out: &MapOutput, frame_id: &str, plane_height: f64) -> OccupancyGrid {
    OccupancyGrid {
        header: header(out.stamp_ns, frame_id),
        info: map_info(&out.grid, plane_height),
        data: prior_cells(out),
    }
}

/// Cell values of one class: probability × 100 rounded, −1 where no camera sees.
pub fn grid_cells(out: &MapOutput, class: usize) -> Vec<i8> {
    let probs = out.class_probs(class);
    (0..out.grid.len())
        .map(|i| {
            if !out.is_seen(i) {
                return -1;
            }
            let p = probs.get(i).copied().unwrap_or(0.0);
            // NaN (a broken model) reads as 0, not as some arbitrary cast value.
            let p = if p.is_finite() { p } else { 0.0 };
            (p * 100.0).round().clamp(0.0, 100.0) as i8
        })
        .collect()
}

/// The OccupancyGrid of class `class` (1 divider, 2 ped_crossing, 3 boundary).
pub fn occupancy_grid(
    out: &MapOutput,
    class: usize,
    frame_id: &str,
    plane_height: f64,
) -> OccupancyGrid {
    OccupancyGrid {
        header: header(out.stamp_ns, frame_id),
        info: map_info(&out.grid, plane_height),
        data: grid_cells(out, class),
    }
}

/// The elements with their tracked ids.
pub fn element_array(
    out: &MapOutput,
    ids: &Assignment,
    frame_id: &str,
    plane_height: f64,
) -> MapElementArray {
    MapElementArray {
        header: header(out.stamp_ns, frame_id),
        elements: out
            .elements
            .iter()
            .zip(&ids.ids)
            .map(|(e, &id)| {
                element_msg(e.class, id, e.confidence, e.closed, &e.points, plane_height)
            })
            .collect(),
    }
}

/// One element as a `genmapping/MapElement`, its ground-plane points lifted to height `z`.
pub fn element_msg(
    class: ElementClass,
    id: u32,
    confidence: f32,
    closed: bool,
    points: &[[f64; 2]],
    z: f64,
) -> MapElement {
    MapElement {
        class_id: class.id(),
        id,
        confidence,
        closed,
        points: points
            .iter()
            .map(|p| Point {
                x: p[0],
                y: p[1],
                z,
            })
            .collect(),
    }
}

/// One LINE_STRIP per element (closed outlines end where they start), then a DELETE per
/// vanished id; an empty frame gives an empty array.
pub fn marker_array(elements: &MapElementArray, vanished: &[(ElementClass, u32)]) -> MarkerArray {
    let mut markers: Vec<Marker> = elements
        .elements
        .iter()
        .map(|e| {
            let mut points = e.points.clone();
            if e.closed
                && let Some(first) = points.first().copied()
            {
                points.push(first);
            }
            Marker {
                header: elements.header.clone(),
                ns: classes::class_name(e.class_id).to_string(),
                id: e.id as i32,
                r#type: Marker::LINE_STRIP,
                action: Marker::ADD,
                pose: Pose::default(),
                scale: Vector3 {
                    x: MARKER_WIDTH_M,
                    y: 0.0,
                    z: 0.0,
                },
                color: class_color(e.class_id),
                points,
                ..Marker::default()
            }
        })
        .collect();
    markers.extend(vanished.iter().map(|&(class, id)| Marker {
        header: elements.header.clone(),
        ns: class.name().to_string(),
        id: id as i32,
        action: Marker::DELETE,
        pose: Pose::default(),
        ..Marker::default()
    }));
    MarkerArray { markers }
}

/// The IPM image as rgb8, one pixel per cell, in the grid layout (row 0 at y_min).
pub fn ipm_image(ipm: &IpmImage, stamp_ns: i64, frame_id: &str) -> Image {
    Image {
        header: header(stamp_ns, frame_id),
        height: ipm.grid.rows as u32,
        width: ipm.grid.cols as u32,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: (ipm.grid.cols * 3) as u32,
        data: ipm.rgb.clone(),
    }
}

/// Stage times of one frame; `latency_ms` from the image stamp to `now_ns`.
pub fn timing(
    out: &MapOutput,
    frame_id: &str,
    decode_ms: f64,
    publish_ms: f64,
    now_ns: i64,
) -> Timing {
    Timing {
        header: header(out.stamp_ns, frame_id),
        decode_ms,
        ipm_ms: (out.times.model_ms - out.times.forward_ms).max(0.0),
        model_ms: out.times.forward_ms,
        vectorize_ms: out.times.vectorize_ms,
        publish_ms,
        total_ms: decode_ms + out.times.total_ms + publish_ms,
        latency_ms: (now_ns - out.stamp_ns) as f64 / 1e6,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontend::tracker::ElementTracker;
    use crate::pipeline::{PriorState, StageTimes};
    use crate::vectorize::VectorElement;

    fn output() -> MapOutput {
        let grid = BevGrid::new([0.0, 0.3], [0.0, 0.15], 0.15).unwrap();
        // Two cells: the first seen (divider 0.626, boundary 0.2), the second unseen.
        let probs = vec![0.1, 0.0, 0.626, 0.0, 0.074, 0.0, 0.2, 0.0];
        MapOutput {
            stamp_ns: 1_500_000_000,
            grid,
            probs,
            classes: vec![1, 0],
            drivable: None,
            elements: vec![
                VectorElement {
                    class: ElementClass::Divider,
                    points: vec![[0.0, 0.0], [1.0, 0.0]],
                    closed: false,
                    confidence: 0.6,
                },
                VectorElement {
                    class: ElementClass::PedCrossing,
                    points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
                    closed: true,
                    confidence: 0.5,
                },
            ],
            ipm: IpmImage {
                grid,
                rgb: vec![1, 2, 3, 4, 5, 6],
                mask: vec![255, 0],
                count: vec![2, 0],
            },
            prior: PriorState::NoMap,
            prior_raster: None,
            prior_unknown: None,
            missing_cameras: vec![],
            times: StageTimes {
                model_ms: 30.0,
                forward_ms: 20.0,
                vectorize_ms: 5.0,
                total_ms: 36.0,
                ..StageTimes::default()
            },
        }
    }

    #[test]
    fn the_prior_grid_is_road_not_road_and_unknown() {
        let mut out = output();
        // No prior (no fix or heading): every cell unknown.
        let g = prior_grid(&out, "base_link", 0.0);
        assert_eq!(g.data, [-1, -1]);
        assert_eq!(g.info, map_info(&out.grid, 0.0));
        out.prior_raster = Some(vec![crate::osm::ROAD, 0]);
        assert_eq!(prior_cells(&out), [100, 0]);
        // A tile that was not there: its cells are unknown, whatever the raster says.
        out.prior_unknown = Some(vec![false, true]);
        assert_eq!(prior_cells(&out), [100, -1]);
        out.prior_unknown = Some(vec![true, false]);
        assert_eq!(prior_cells(&out), [-1, 0]);
    }

    #[test]
    fn grids_hold_percent_and_minus_one_where_unseen() {
        let out = output();
        let g = occupancy_grid(&out, 1, "base_link", 0.0);
        assert_eq!(g.data, vec![63, -1]);
        assert_eq!(occupancy_grid(&out, 3, "base_link", 0.0).data, vec![20, -1]);
        assert_eq!((g.info.width, g.info.height), (2, 1));
        assert_eq!(g.info.origin.orientation.w, 1.0);
        assert_eq!(g.header.stamp.sec, 1);
        assert_eq!(g.header.stamp.nanosec, 500_000_000);
        assert_eq!(g.header.frame_id, "base_link");
        // The default grid's metadata is that of docs/DESIGN.md, BEV grid.
        let info = map_info(&BevGrid::default(), 0.0);
        assert_eq!((info.width, info.height), (400, 200));
        assert_eq!(
            (info.origin.position.x, info.origin.position.y),
            (-30.0, -15.0)
        );
    }

    #[test]
    fn markers_are_line_strips_per_element_and_deletes_for_vanished_ids() {
        let out = output();
        let mut tracker = ElementTracker::default();
        let ids = tracker.assign(&out.elements);
        let elements = element_array(&out, &ids, "base_link", 0.0);
        assert_eq!(elements.elements.len(), 2);
        assert_eq!(elements.elements[1].class_id, MapElement::PED_CROSSING);
        let m = marker_array(&elements, &[(ElementClass::Boundary, 9)]);
        assert_eq!(m.markers.len(), 3);
        assert_eq!(m.markers[0].r#type, Marker::LINE_STRIP);
        assert_eq!(m.markers[0].ns, "divider");
        assert_eq!(m.markers[0].id, ids.ids[0] as i32);
        assert_eq!(m.markers[0].color, class_color(1));
        // A closed outline returns to its start.
        assert_eq!(m.markers[1].points.len(), 4);
        assert_eq!(m.markers[1].points[0], m.markers[1].points[3]);
        assert_eq!(m.markers[1].ns, "ped_crossing");
        assert_eq!(
            (
                m.markers[2].action,
                m.markers[2].ns.as_str(),
                m.markers[2].id
            ),
            (Marker::DELETE, "boundary", 9)
        );
        let empty = MapElementArray::default();
        assert!(marker_array(&empty, &[]).markers.is_empty());
    }

    #[test]
    fn ipm_and_timing_messages() {
        let out = output();
        let img = ipm_image(&out.ipm, out.stamp_ns, "base_link");
        assert_eq!((img.width, img.height, img.step), (2, 1, 6));
        assert_eq!(img.encoding, "rgb8");
        assert_eq!(img.data.len(), 6);
        let t = timing(&out, "base_link", 4.0, 2.0, 1_600_000_000);
        assert_eq!((t.model_ms, t.ipm_ms, t.vectorize_ms), (20.0, 10.0, 5.0));
        assert_eq!(t.total_ms, 42.0);
        assert!((t.latency_ms - 100.0).abs() < 1e-9);
    }
}
