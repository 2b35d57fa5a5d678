//! Drawing the centrelines near a fix into the BEV grid.

use nalgebra::Matrix2x3;
use tiny_skia::{FillRule, LineCap, LineJoin, Mask, PathBuilder, Stroke, Transform};

use super::geodesy::{EnuFrame, LatLon};
use super::map::OsmMap;
use super::{EgoPose, OsmError};
use crate::grid::BevGrid;

/// Value of a road cell in the raster.
pub const ROAD: u8 = 255;

/// The OSM prior around one fix: 0 or [`ROAD`] per cell, in the [`BevGrid`] layout.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmRaster {
    /// The grid the raster covers.
    pub grid: BevGrid,
    /// Row-major cells, `grid.rows × grid.cols`, row 0 at `y_min` (the OccupancyGrid layout).
    pub data: Vec<u8>,
    /// Number of distinct ways whose segment boxes met the query circle.
    pub ways_near: usize,
    /// Number of segments stroked (after clipping to the grid).
    pub segments_drawn: usize,
}

impl OsmRaster {
    /// A raster with no road on `grid` (no map at hand).
    pub fn empty(grid: BevGrid) -> Self {
        Self {
            grid,
            data: vec![0; grid.len()],
            ways_near: 0,
            segments_drawn: 0,
        }
    }

    /// The value of cell (`row`, `col`); panics outside the grid like slice indexing.
    pub fn get(&self, row: usize, col: usize) -> u8 {
        self.data[row * self.grid.cols + col]
    }

    /// The value of the cell containing ego point (x, y), or `None` outside the grid.
    pub fn at_point(&self, x: f64, y: f64) -> Option<u8> {
        self.grid.cell_of(x, y).map(|(r, c)| self.get(r, c))
    }

    /// Number of road cells.
    pub fn road_cells(&self) -> usize {
        self.data.iter().filter(|&&v| v == ROAD).count()
    }

    /// The raster as a grayscale image, `cols` wide and `rows` tall, row 0 on top (unflipped).
    pub fn to_image(&self) -> image::GrayImage {
        image::GrayImage::from_fn(self.grid.cols as u32, self.grid.rows as u32, |c, r| {
            image::Luma([self.get(r as usize, c as usize)])
        })
    }
}

/// Radius around the ego origin that covers every cell of `grid`, plus the stroke's half width.
pub(crate) fn query_radius(grid: &BevGrid, thickness_cells: u32) -> f64 {
    let corner = grid.far_corner_m();
    // A centreline just outside the circle still paints cells within half the stroke of it;
    // one more cell covers rounding at the edge.
    corner + (f64::from(thickness_cells) / 2.0 + 1.0) * grid.resolution
}

/// Clips segment `a`–`b` to the rectangle [lo, hi]² per axis (Liang–Barsky); `None` if outside.
pub(crate) fn clip(
    a: [f64; 2],
    b: [f64; 2],
    lo: [f64; 2],
    hi: [f64; 2],
) -> Option<([f64; 2], [f64; 2])> {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..2 {
        for (p, q) in [(-d[k], a[k] - lo[k]), (d[k], hi[k] - a[k])] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
    }
    (t0 <= t1).then(|| {
        (
            [a[0] + t0 * d[0], a[1] + t0 * d[1]],
            [a[0] + t1 * d[0], a[1] + t1 * d[1]],
        )
    })
}

/// Rasterizes the ways of `map` near `pose` into `grid`, `thickness_cells` wide.
pub(crate) fn rasterize(
    map: &OsmMap,
    pose: &EgoPose,
    grid: &BevGrid,
    thickness_cells: u32,
) -> Result<OsmRaster, OsmError> {
    pose.validate()?;
    if thickness_cells == 0 || thickness_cells > 1000 {
        return Err(OsmError::BadThickness(thickness_cells));
    }
    let (w, h) = (grid.cols as u32, grid.rows as u32);
    let mut mask = Mask::new(w, h).ok_or(OsmError::BadGrid {
        cols: grid.cols,
        rows: grid.rows,
    })?;
    let fix = LatLon::new(pose.lat_deg, pose.lon_deg);
    let mut segs = map.segments_near(fix, query_radius(grid, thickness_cells));
    let mut ways: Vec<u32> = segs.iter().map(|s| s.way).collect();
    ways.sort_unstable();
    ways.dedup();
    // Sorted by first node, consecutive segments of a way follow each other and become one
    // polyline; the index returns them in tree order.
    segs.sort_unstable_by_key(|s| s.first);

    // ECEF → ENU at the fix → ego → pixel units, as one 2×3 matrix applied to (p − fix).
    let frame = EnuFrame::at(fix);
    let origin = frame.origin_ecef();
    let rot = frame.rotation();
    let (s, c) = pose.yaw_rad.sin_cos();
    let ego = nalgebra::Matrix2::new(c, s, -s, c) * rot.fixed_rows::<2>(0);
    let to_px: Matrix2x3<f64> = ego / grid.resolution;
    let px_origin = [-grid.x_min / grid.resolution, -grid.y_min / grid.resolution];
    let project = |k: u32| {
        let v = to_px * (map.ecef[k as usize] - origin);
        [v.x + px_origin[0], v.y + px_origin[1]]
    };
    // Clip a little outside the raster so caps of clipped ends stay invisible, and f32 pixel
    // coordinates stay small and exact enough.
    let margin = f64::from(thickness_cells) + 2.0;
    let lo = [-margin, -margin];
    let hi = [f64::from(w) + margin, f64::from(h) + margin];

    let mut pb = PathBuilder::new();
    let mut drawn = 0;
    // End of the last drawn segment when it was not clipped: (its last node, point).
    let mut open: Option<u32> = None;
    for seg in &segs {
        let (a, b) = (project(seg.first), project(seg.first + 1));
        let Some((ca, cb)) = clip(a, b, lo, hi) else {
            open = None;
            continue;
        };
        if open != Some(seg.first) || ca != a {
            pb.move_to(ca[0] as f32, ca[1] as f32);
        }
        pb.line_to(cb[0] as f32, cb[1] as f32);
        drawn += 1;
        open = (cb == b).then_some(seg.first + 1);
    }
    if let Some(path) = pb.finish() {
        let stroke = Stroke {
            width: thickness_cells as f32,
            line_cap: LineCap::Round,
            line_join: LineJoin::Round,
            ..Stroke::default()
        };
        if let Some(outline) = path.stroke(&stroke, 1.0) {
            // Aliased fill: a cell is road exactly when its centre lies in the stroke.
            mask.fill_path(&outline, FillRule::Winding, false, Transform::identity());
        }
    }
    let data = mask
        .data()
        .iter()
        .map(|&v| if v >= 128 { ROAD } else { 0 })
        .collect();
    tracing::trace!(ways = ways.len(), segments = drawn, "OSM prior rasterized");
    Ok(OsmRaster {
        grid: *grid,
        data,
        ways_near: ways.len(),
        segments_drawn: drawn,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::osm::OsmWay;
    use crate::osm::geodesy::ego_to_enu;
    use nalgebra::Vector3;

    /// A way through the given ego points (metres) for a fix at `fix` with yaw 0.
    fn way_through(id: i64, fix: LatLon, pts: &[(f64, f64)]) -> OsmWay {
        let f = EnuFrame::at(fix);
        let coords = pts
            .iter()
            .map(|&(x, y)| {
                let (e, n) = ego_to_enu(x, y, 0.0);
                let (lat, lon, _) = f.to_geodetic(&Vector3::new(e, n, 0.0));
                LatLon::new(lat, lon)
            })
            .collect::<Vec<_>>();
        OsmWay {
            id,
            highway: "residential".into(),
            name: None,
            node_ids: (0..coords.len() as i64).collect(),
            coords,
        }
    }

    const FIX: LatLon = LatLon::new(60.17, 24.94);

    fn pose(yaw_deg: f64) -> EgoPose {
        EgoPose::new(FIX.lat_deg, FIX.lon_deg, yaw_deg.to_radians())
    }

    #[test]
    fn a_line_along_x_is_exactly_five_rows_thick() {
        // y = 0.075 is the centre of row 100 of the default grid.
        let map = OsmMap::from_ways(vec![way_through(
            1,
            FIX,
            &[(-100.0, 0.075), (100.0, 0.075)],
        )]);
        let g = BevGrid::default();
        let r = rasterize(&map, &pose(0.0), &g, 5).unwrap();
        assert_eq!(r.ways_near, 1);
        for col in 0..g.cols {
            for row in 0..g.rows {
                let expected = if (98..=102).contains(&row) { ROAD } else { 0 };
                assert_eq!(r.get(row, col), expected, "row {row} col {col}");
            }
        }
        assert_eq!(r.road_cells(), 5 * 400);
        assert!(r.data.iter().all(|&v| v == 0 || v == ROAD));
    }

    #[test]
    fn caps_and_joins_are_round_and_crossings_filled() {
        // An L: along x from (−10, 0) to (0, 0), then along y to (0, 10); plus a crossing line.
        let map = OsmMap::from_ways(vec![
            way_through(1, FIX, &[(-10.0, 0.0), (0.0, 0.0), (0.0, 10.0)]),
            way_through(2, FIX, &[(5.0, -5.0), (15.0, 5.0)]),
            way_through(3, FIX, &[(15.0, -5.0), (5.0, 5.0)]),
        ]);
        let g = BevGrid::default();
        let r = rasterize(&map, &pose(0.0), &g, 9).unwrap();
        let on = |x, y| r.at_point(x, y) == Some(ROAD);
        assert!(on(-5.0, 0.0) && on(0.0, 5.0) && on(0.0, 0.0));
        // Half the stroke is 0.675 m: on the outer side of the corner a cell centre 0.53 m from
        // the vertex along the diagonal is in, one 0.95 m away (inside a miter) is out.
        assert!(on(0.38, -0.38));
        assert!(!on(0.62, -0.62));
        // Round cap at (−10, 0): its edge is 0.675 m beyond the end along x.
        assert!(on(-10.5, 0.0) && !on(-10.75, 0.0));
        // The X crossing is filled (winding, both strokes the same orientation).
        assert!(on(10.0, 0.0));
        assert!(!on(10.0, 2.0));
    }

    #[test]
    fn yaw_turns_the_road_into_the_ego_frame() {
        // A road running north through the fix.
        let map = OsmMap::from_ways(vec![way_through(1, FIX, &[(-0.0, -100.0), (0.0, 100.0)])]);
        let g = BevGrid::default();
        // Heading north: the road is along ego x.
        let r = rasterize(&map, &pose(90.0), &g, 5).unwrap();
        assert!((-29..29).all(|x| r.at_point(f64::from(x), 0.0) == Some(ROAD)));
        assert_eq!(r.at_point(0.0, 5.0), Some(0));
        // Heading east: along ego y.
        let r = rasterize(&map, &pose(0.0), &g, 5).unwrap();
        assert!((-14..14).all(|y| r.at_point(0.0, f64::from(y)) == Some(ROAD)));
        assert_eq!(r.at_point(5.0, 0.0), Some(0));
        // Heading 45° (north-east): the road (north) is 45° to the left of x.
        let r = rasterize(&map, &pose(45.0), &g, 5).unwrap();
        assert_eq!(r.at_point(10.0, 10.0), Some(ROAD));
        assert_eq!(r.at_point(10.0, -10.0), Some(0));
    }

    #[test]
    fn far_roads_are_not_queried_and_bad_input_is_refused() {
        let map = OsmMap::from_ways(vec![way_through(1, FIX, &[(200.0, 0.0), (300.0, 0.0)])]);
        let g = BevGrid::default();
        let r = rasterize(&map, &pose(0.0), &g, 5).unwrap();
        assert_eq!((r.ways_near, r.road_cells()), (0, 0));
        assert!(matches!(
            rasterize(&map, &EgoPose::new(f64::NAN, 24.0, 0.0), &g, 5),
            Err(OsmError::BadFix { .. })
        ));
        assert!(matches!(
            rasterize(&map, &EgoPose::new(60.0, 24.0, f64::INFINITY), &g, 5),
            Err(OsmError::BadFix { .. })
        ));
        assert!(matches!(
            rasterize(&map, &pose(0.0), &g, 0),
            Err(OsmError::BadThickness(0))
        ));
    }

    #[test]
    fn the_query_circle_reaches_the_grid_corners_and_no_further() {
        let g = BevGrid::default();
        // The corner cell's centre is 33.46 m from the fix; the circle is 33.54 m + 3.5 cells.
        let corner = way_through(1, FIX, &[(29.5, 14.925), (29.925, 14.925)]);
        // 38 m away along the diagonal: outside the circle, so not even queried.
        let beyond = way_through(2, FIX, &[(34.0, 17.0), (34.0, 17.1)]);
        let map = OsmMap::from_ways(vec![corner, beyond]);
        let r = rasterize(&map, &pose(0.0), &g, 5).unwrap();
        assert_eq!(r.ways_near, 1);
        assert_eq!(r.get(199, 399), ROAD);
        assert!((query_radius(&g, 5) - (33.541 + 3.5 * 0.15)).abs() < 1e-3);
    }

    #[test]
    fn clip_keeps_the_inside_part() {
        let r = clip([-10.0, 5.0], [20.0, 5.0], [0.0, 0.0], [10.0, 10.0]).unwrap();
        assert_eq!(r, ([0.0, 5.0], [10.0, 5.0]));
        assert!(clip([-10.0, 15.0], [20.0, 15.0], [0.0, 0.0], [10.0, 10.0]).is_none());
        let inside = ([1.0, 1.0], [2.0, 3.0]);
        assert_eq!(
            clip(inside.0, inside.1, [0.0, 0.0], [10.0, 10.0]),
            Some(inside)
        );
    }
}
