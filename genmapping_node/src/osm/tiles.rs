//! Slippy-map tiles (z/x/y, Web Mercator): lat/lon ↔ tile, tile bounding boxes, the ring of
//! tiles a BEV grid can reach, cutting ways into tiles and writing a tile as OSM XML.

use std::collections::{BTreeMap, HashMap};
use std::f64::consts::PI;
use std::fmt;
use std::io::Write;

use super::OsmWay;
use super::geodesy::{LatLon, WGS84_A, WGS84_E2};

/// Default zoom level of the tile scheme (≈ 1.2 km × 1.2 km at the equator, 0.6 km at 60° N).
pub const DEFAULT_ZOOM: u8 = 15;

/// Highest zoom accepted: 2^24 tiles per axis still fits the arithmetic comfortably.
pub const MAX_ZOOM: u8 = 24;

/// Web Mercator stops at this latitude (the square world of the slippy scheme).
pub const MAX_MERCATOR_LAT: f64 = 85.051_128_779_806_6;

/// One slippy-map tile: zoom, column (west → east) and row (north → south).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TileId {
    /// Zoom level.
    pub z: u8,
    /// Column, 0 at 180° W.
    pub x: u32,
    /// Row, 0 at the northern Mercator limit.
    pub y: u32,
}

/// A tile's extent in degrees (WGS84), in the order Overpass wants: south, west, north, east.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileBbox {
    /// Southern latitude.
    pub south: f64,
    /// Western longitude.
    pub west: f64,
    /// Northern latitude.
    pub north: f64,
    /// Eastern longitude.
    pub east: f64,
}

impl TileBbox {
    /// Whether `p` lies inside or on the border.
    pub fn contains(&self, p: LatLon) -> bool {
        (self.south..=self.north).contains(&p.lat_deg)
            && (self.west..=self.east).contains(&p.lon_deg)
    }
}

impl fmt::Display for TileId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}/{}", self.z, self.x, self.y)
    }
}

/// Number of tiles per axis at zoom `z`.
pub fn tiles_per_axis(z: u8) -> u32 {
    1u32 << z.min(MAX_ZOOM)
}

/// Fractional tile coordinates (x, y) of `p` at zoom `z`; the latitude is clamped to Mercator.
pub fn tile_xy(p: LatLon, z: u8) -> (f64, f64) {
    let n = f64::from(tiles_per_axis(z));
    let lat = p
        .lat_deg
        .clamp(-MAX_MERCATOR_LAT, MAX_MERCATOR_LAT)
        .to_radians();
    let x = (p.lon_deg + 180.0) / 360.0 * n;
    // y = (1 − ln(tan φ + sec φ)/π)/2 · n, written with asinh(tan φ) = ln(tan φ + sec φ).
    let y = (1.0 - lat.tan().asinh() / PI) / 2.0 * n;
    (x, y)
}

/// Latitude in degrees of the northern edge of tile row `y` (fractional rows allowed).
fn row_lat(y: f64, z: u8) -> f64 {
    let n = f64::from(tiles_per_axis(z));
    (PI * (1.0 - 2.0 * y / n)).sinh().atan().to_degrees()
}

impl TileId {
    /// A tile; `None` when `z` exceeds [`MAX_ZOOM`] or x/y are outside the zoom level.
    pub fn new(z: u8, x: u32, y: u32) -> Option<Self> {
        let n = tiles_per_axis(z);
        (z <= MAX_ZOOM && x < n && y < n).then_some(Self { z, x, y })
    }

    /// The tile containing `p` at zoom `z` (longitude wrapped, latitude clamped to Mercator).
    pub fn containing(p: LatLon, z: u8) -> Self {
        let z = z.min(MAX_ZOOM);
        let n = tiles_per_axis(z);
        let (x, y) = tile_xy(p, z);
        Self {
            z,
            x: wrap(x.floor() as i64, n),
            y: (y.floor().max(0.0) as u32).min(n - 1),
        }
    }

    /// The tile's extent in degrees.
    pub fn bbox(&self) -> TileBbox {
        let n = f64::from(tiles_per_axis(self.z));
        TileBbox {
            south: row_lat(f64::from(self.y) + 1.0, self.z),
            west: f64::from(self.x) / n * 360.0 - 180.0,
            north: row_lat(f64::from(self.y), self.z),
            east: (f64::from(self.x) + 1.0) / n * 360.0 - 180.0,
        }
    }

    /// The tile's centre.
    pub fn centre(&self) -> LatLon {
        let n = f64::from(tiles_per_axis(self.z));
        LatLon::new(
            row_lat(f64::from(self.y) + 0.5, self.z),
            (f64::from(self.x) + 0.5) / n * 360.0 - 180.0,
        )
    }
}

fn wrap(x: i64, n: u32) -> u32 {
    x.rem_euclid(i64::from(n)) as u32
}

/// Metres on the ground per tile unit at latitude `lat_deg`, the smaller of the two axes.
///
/// Mercator is conformal, so locally one tile unit is the same length east and north up to the
/// ellipsoid's two radii of curvature; taking the smaller one (the meridian radius) makes every
/// distance converted to tile units come out a little long, i.e. on the safe side.
fn metres_per_tile(lat_deg: f64, z: u8) -> f64 {
    let lat = lat_deg
        .clamp(-MAX_MERCATOR_LAT, MAX_MERCATOR_LAT)
        .to_radians();
    let s2 = lat.sin().powi(2);
    let meridian = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2).powf(1.5);
    meridian * lat.cos() * 2.0 * PI / f64::from(tiles_per_axis(z))
}

/// Every tile with a point within `radius_m` of `centre` (conservatively: a 1 % margin covers the
/// change of scale across the circle), nearest first.
pub fn tiles_in_circle(centre: LatLon, radius_m: f64, z: u8) -> Vec<TileId> {
    let z = z.min(MAX_ZOOM);
    let n = tiles_per_axis(z);
    let (cx, cy) = tile_xy(centre, z);
    let r = radius_m.max(0.0) * 1.01 / metres_per_tile(centre.lat_deg, z);
    let mut out: Vec<(f64, TileId)> = Vec::new();
    let (x0, x1) = ((cx - r).floor() as i64, (cx + r).floor() as i64);
    let (y0, y1) = (
        ((cy - r).floor().max(0.0)) as i64,
        ((cy + r).floor() as i64).min(i64::from(n) - 1),
    );
    for ty in y0..=y1 {
        for tx in x0..=x1 {
            // Distance from the centre to the nearest point of the tile square, in tile units.
            let dx = (tx as f64 - cx).max(0.0).max(cx - (tx as f64 + 1.0));
            let dy = (ty as f64 - cy).max(0.0).max(cy - (ty as f64 + 1.0));
            let d = dx.hypot(dy);
            if d <= r {
                // The tile under the centre comes first even when the centre is on a border.
                let d = if (tx, ty) == (cx.floor() as i64, cy.floor() as i64) {
                    -1.0
                } else {
                    d
                };
                let t = TileId {
                    z,
                    x: wrap(tx, n),
                    y: ty as u32,
                };
                if !out.iter().any(|(_, o)| *o == t) {
                    out.push((d, t));
                }
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    out.into_iter().map(|(_, t)| t).collect()
}

/// Whether segment `a`–`b` (tile units) meets the square of tile (`tx`, `ty`) grown by `eps`.
fn segment_meets_tile(a: (f64, f64), b: (f64, f64), tx: f64, ty: f64, eps: f64) -> bool {
    let (lo, hi) = ([tx - eps, ty - eps], [tx + 1.0 + eps, ty + 1.0 + eps]);
    super::raster::clip([a.0, a.1], [b.0, b.1], lo, hi).is_some()
}

/// The tiles at zoom `z` that the segments of `way` touch.
///
/// A segment is straight in ECEF and the raster draws it so, but nearly straight in Mercator at
/// way-segment lengths; tiles are grown by a thousandth of a tile (≈ 0.6 m at z = 15 and 60° N)
/// so a segment grazing a border lands on both sides rather than on neither. The walk goes
/// column by column along each segment, so its cost is the number of tiles crossed, not the
/// area of the segment's bounding box (a segment across the world is 2¹⁵ columns at z = 15,
/// its box 2³⁰ tiles).
pub fn tiles_of_way(way: &OsmWay, z: u8) -> Vec<TileId> {
    let z = z.min(MAX_ZOOM);
    let n = tiles_per_axis(z);
    let mut out = Vec::new();
    let pts: Vec<(f64, f64)> = way.coords.iter().map(|c| tile_xy(*c, z)).collect();
    const EPS: f64 = 1e-3;
    for s in pts.windows(2) {
        let (a, b) = (s[0], s[1]);
        let (x_lo, x_hi) = (a.0.min(b.0), a.0.max(b.0));
        let (xa, xb) = ((x_lo - EPS).floor(), (x_hi + EPS).floor());
        // y of the segment at x (a vertical segment: its whole extent).
        let y_at = |x: f64| -> (f64, f64) {
            if (b.0 - a.0).abs() < 1e-12 {
                (a.1.min(b.1), a.1.max(b.1))
            } else {
                let t = ((x - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
                let y = a.1 + t * (b.1 - a.1);
                (y, y)
            }
        };
        let mut tx = xa;
        while tx <= xb {
            let (c0, c1) = ((tx - EPS).max(x_lo), (tx + 1.0 + EPS).min(x_hi));
            let (p0, p1) = (y_at(c0), y_at(c1));
            let (y_lo, y_hi) = (p0.0.min(p1.0), p0.1.max(p1.1));
            let mut ty = (y_lo - EPS).floor().max(0.0);
            let y_end = (y_hi + EPS).floor().min(f64::from(n) - 1.0);
            while ty <= y_end {
                if segment_meets_tile(a, b, tx, ty, EPS) {
                    out.push(TileId {
                        z,
                        x: wrap(tx as i64, n),
                        y: ty as u32,
                    });
                }
                ty += 1.0;
            }
            tx += 1.0;
        }
    }
    if out.is_empty() {
        // A way of one repeated point still belongs to the tile under it.
        if let Some(c) = way.coords.first() {
            out.push(TileId::containing(*c, z));
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// Most tiles an extract may be cut into by default (z = 15 tiles are about a kilometre
/// across: this is a country, far more than a vehicle needs around it).
pub const DEFAULT_MAX_TILES: usize = 250_000;

/// Cutting would make more tiles than allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the ways span more than {max} tiles at zoom {z} (a way across a continent?)")]
pub struct TooManyTiles {
    /// The cap.
    pub max: usize,
    /// The zoom.
    pub z: u8,
}

/// Cuts `ways` into tiles at zoom `z`: each way goes into every tile its segments touch; more
/// than `max_tiles` tiles is an error.
pub fn cut_into_tiles(
    ways: &[OsmWay],
    z: u8,
    max_tiles: usize,
) -> Result<BTreeMap<TileId, Vec<OsmWay>>, TooManyTiles> {
    let mut tiles: BTreeMap<TileId, Vec<OsmWay>> = BTreeMap::new();
    for w in ways {
        let of_way = tiles_of_way(w, z);
        if of_way.len() > max_tiles {
            return Err(TooManyTiles { max: max_tiles, z });
        }
        for t in of_way {
            tiles.entry(t).or_default().push(w.clone());
        }
        if tiles.len() > max_tiles {
            return Err(TooManyTiles { max: max_tiles, z });
        }
    }
    for ways in tiles.values_mut() {
        ways.sort_by_key(|w| w.id);
    }
    Ok(tiles)
}

/// Appends `s` to `out` with the five XML special characters escaped.
fn escape_into(out: &mut String, s: &str) {
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
}

/// The ways (and their nodes) as an OSM XML document, with the ODbL attribution in the root.
///
/// Coordinates are written with 7 decimals, the precision both readers normalise to, so reading
/// the document back gives bit-identical coordinates.
pub fn ways_to_osm_xml<'a>(ways: impl IntoIterator<Item = &'a OsmWay>) -> Vec<u8> {
    let ways: Vec<&OsmWay> = ways.into_iter().collect();
    let mut nodes: HashMap<i64, LatLon> = HashMap::new();
    for w in &ways {
        for (id, c) in w.node_ids.iter().zip(&w.coords) {
            nodes.insert(*id, *c);
        }
    }
    let mut node_list: Vec<(i64, LatLon)> = nodes.into_iter().collect();
    node_list.sort_unstable_by_key(|n| n.0);
    let mut s = String::with_capacity(64 * node_list.len() + 128 * ways.len() + 256);
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(concat!(
        "<osm version=\"0.6\" generator=\"genmapping/",
        env!("CARGO_PKG_VERSION"),
        "\" copyright=\"OpenStreetMap and contributors\" ",
        "attribution=\"http://www.openstreetmap.org/copyright\" ",
        "license=\"http://opendatacommons.org/licenses/odbl/1-0/\">\n"
    ));
    for (id, c) in &node_list {
        s.push_str(&format!(
            "  <node id=\"{id}\" lat=\"{:.7}\" lon=\"{:.7}\"/>\n",
            c.lat_deg, c.lon_deg
        ));
    }
    for w in &ways {
        s.push_str(&format!("  <way id=\"{}\">\n", w.id));
        for id in &w.node_ids {
            s.push_str(&format!("    <nd ref=\"{id}\"/>\n"));
        }
        s.push_str("    <tag k=\"highway\" v=\"");
        escape_into(&mut s, &w.highway);
        s.push_str("\"/>\n");
        if let Some(name) = &w.name {
            s.push_str("    <tag k=\"name\" v=\"");
            escape_into(&mut s, name);
            s.push_str("\"/>\n");
        }
        s.push_str("  </way>\n");
    }
    s.push_str("</osm>\n");
    let mut out = Vec::with_capacity(s.len());
    // Writing into a Vec cannot fail.
    let _ = out.write_all(s.as_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::osm::geodesy::EnuFrame;
    use nalgebra::Vector3;

    /// The tiles of `way` by scanning every tile of each segment's bounding box.
    fn tiles_by_box_scan(way: &OsmWay, z: u8) -> Vec<TileId> {
        let n = tiles_per_axis(z);
        let pts: Vec<(f64, f64)> = way.coords.iter().map(|c| tile_xy(*c, z)).collect();
        let mut out = Vec::new();
        for s in pts.windows(2) {
            let (a, b) = (s[0], s[1]);
            let (xa, xb) = ((a.0.min(b.0) - 1e-3).floor(), (a.0.max(b.0) + 1e-3).floor());
            let (ya, yb) = ((a.1.min(b.1) - 1e-3).floor(), (a.1.max(b.1) + 1e-3).floor());
            let mut ty = ya.max(0.0);
            while ty <= yb.min(f64::from(n) - 1.0) {
                let mut tx = xa;
                while tx <= xb {
                    if segment_meets_tile(a, b, tx, ty, 1e-3) {
                        out.push(TileId {
                            z,
                            x: wrap(tx as i64, n),
                            y: ty as u32,
                        });
                    }
                    tx += 1.0;
                }
                ty += 1.0;
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    #[test]
    fn the_column_walk_finds_the_tiles_a_box_scan_finds() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..300 {
            let coords: Vec<LatLon> = (0..2 + k % 4)
                .map(|_| LatLon::new(60.15 + 0.06 * next(), 24.90 + 0.12 * next()))
                .collect();
            let w = OsmWay {
                id: k as i64,
                highway: "primary".into(),
                name: None,
                node_ids: (0..coords.len() as i64).collect(),
                coords,
            };
            let z = 13 + (k % 4) as u8;
            let walked = tiles_of_way(&w, z);
            if walked.len() > 1 || w.coords.len() > 1 {
                assert_eq!(walked, tiles_by_box_scan(&w, z), "way {k} at z {z}");
            }
        }
    }

    #[test]
    fn a_way_across_the_world_costs_its_tiles_not_its_box_and_hits_the_cap() {
        let w = OsmWay {
            id: 1,
            highway: "primary".into(),
            name: None,
            node_ids: vec![1, 2],
            coords: vec![LatLon::new(-60.0, -179.0), LatLon::new(60.0, 179.0)],
        };
        let t0 = std::time::Instant::now();
        let tiles = tiles_of_way(&w, 15);
        // About one tile per column and row crossed, of the 2³⁰ in its box.
        assert!(
            tiles.len() > 32_000 && tiles.len() < 70_000,
            "{}",
            tiles.len()
        );
        assert!(t0.elapsed() < std::time::Duration::from_secs(5));
        assert_eq!(
            cut_into_tiles(std::slice::from_ref(&w), 15, 10_000).unwrap_err(),
            TooManyTiles { max: 10_000, z: 15 }
        );
    }

    #[test]
    fn helsinki_point_at_z15_matches_the_slippy_formula_by_hand() {
        // Senate Square area, 60.1699 N 24.9384 E, z = 15 (n = 32768):
        //   x = (24.9384 + 180) / 360 · 32768 = 204.9384 / 360 · 32768 = 18653.9486 → 18653
        //   φ = 1.0501698 rad, tan φ = 1.7439733, sec φ = 2.0103341,
        //   ln(tan φ + sec φ) = ln 3.7543074 = 1.3229038, / π = 0.4210944,
        //   y = (1 − 0.4210944) / 2 · 32768 = 9484.8063 → 9484
        let p = LatLon::new(60.1699, 24.9384);
        let (x, y) = tile_xy(p, 15);
        assert!((x - 18_653.948_586_7).abs() < 1e-6, "{x}");
        assert!((y - 9_484.806_334_2).abs() < 1e-6, "{y}");
        let t = TileId::containing(p, 15);
        assert_eq!(t, TileId::new(15, 18653, 9484).unwrap());
        assert_eq!(t.to_string(), "15/18653/9484");
        // West/east edges: 18653/32768 · 360 − 180 and 18654/32768 · 360 − 180.
        // North/south: atan(sinh(π (1 − 2 · 9484 / 32768))) and the same for row 9485.
        let b = t.bbox();
        assert!((b.west - 24.927_978_515_625).abs() < 1e-12);
        assert!((b.east - 24.938_964_843_75).abs() < 1e-12);
        assert!((b.north - 60.174_306_261_926).abs() < 1e-9);
        assert!((b.south - 60.168_841_613_740).abs() < 1e-9);
        assert!(b.contains(p));
        // The whole world at z = 0; the corners of the scheme.
        assert_eq!(
            TileId::containing(LatLon::new(0.0, 0.0), 0),
            TileId::new(0, 0, 0).unwrap()
        );
        assert_eq!(
            TileId::containing(LatLon::new(-89.0, 179.9999), 2),
            TileId::new(2, 3, 3).unwrap()
        );
        assert_eq!(TileId::new(2, 4, 0), None);
    }

    #[test]
    fn bbox_round_trips_through_the_tile_of_its_points() {
        for t in [
            TileId::new(15, 18653, 9484).unwrap(),
            TileId::new(15, 0, 0).unwrap(),
            TileId::new(12, 4095, 4095).unwrap(),
            TileId::new(18, 123_456, 77_777).unwrap(),
        ] {
            let b = t.bbox();
            assert!(b.south < b.north && b.west < b.east);
            assert_eq!(TileId::containing(t.centre(), t.z), t);
            // Points just inside each corner belong to the tile.
            let dy = (b.north - b.south) * 1e-6;
            let dx = (b.east - b.west) * 1e-6;
            for (lat, lon) in [
                (b.north - dy, b.west + dx),
                (b.north - dy, b.east - dx),
                (b.south + dy, b.west + dx),
                (b.south + dy, b.east - dx),
            ] {
                assert_eq!(TileId::containing(LatLon::new(lat, lon), t.z), t);
            }
            // The fractional coordinates of the corners are the tile's integer edges.
            let (x, y) = tile_xy(LatLon::new(b.north, b.west), t.z);
            assert!((x - f64::from(t.x)).abs() < 1e-6 && (y - f64::from(t.y)).abs() < 1e-6);
        }
    }

    #[test]
    fn ring_covers_the_whole_grid_circle_at_any_yaw() {
        let grid = crate::grid::BevGrid::default();
        let radius = crate::osm::raster::query_radius(&grid, 5);
        // Fixes in a tile's interior, 5 m from a corner where four tiles meet, and on an edge.
        let t = TileId::new(15, 18653, 9484).unwrap();
        let b = t.bbox();
        let fixes = [
            t.centre(),
            LatLon::new(b.north - 0.000_045, b.east - 0.000_09),
            LatLon::new((b.north + b.south) / 2.0, b.west),
        ];
        for fix in fixes {
            let ring = tiles_in_circle(fix, radius, 15);
            assert_eq!(ring[0], TileId::containing(fix, 15));
            let frame = EnuFrame::at(fix);
            // The grid rotated to every heading in 1° steps: all four corners and the circle.
            for deg in 0..360 {
                let yaw = f64::from(deg).to_radians();
                let (s, c) = yaw.sin_cos();
                for (x, y) in [
                    (grid.x_min, grid.y_min),
                    (grid.x_max(), grid.y_min),
                    (grid.x_min, grid.y_max()),
                    (grid.x_max(), grid.y_max()),
                    (radius * c, radius * s),
                ] {
                    let (e, n) = (c * x - s * y, s * x + c * y);
                    let (lat, lon, _) = frame.to_geodetic(&Vector3::new(e, n, 0.0));
                    let tile = TileId::containing(LatLon::new(lat, lon), 15);
                    assert!(ring.contains(&tile), "{tile} missing at yaw {deg}°");
                }
            }
        }
        // Interior fix: the circle (≈ 34 m) stays inside its ≈ 600 m tile.
        assert_eq!(tiles_in_circle(fixes[0], radius, 15), vec![t]);
        // Near the corner: all four tiles.
        assert_eq!(tiles_in_circle(fixes[1], radius, 15).len(), 4);
        // On the west edge: this tile and its western neighbour.
        let edge = tiles_in_circle(fixes[2], radius, 15);
        assert_eq!(edge.len(), 2);
        assert!(edge.contains(&TileId::new(15, 18652, 9484).unwrap()));
    }

    #[test]
    fn a_way_goes_into_every_tile_its_segments_touch() {
        let t = TileId::new(15, 18653, 9484).unwrap();
        let b = t.bbox();
        let mid_lat = (b.north + b.south) / 2.0;
        // Runs east across the east border, then a long diagonal jump two tiles north-east.
        let far = TileId::new(15, 18655, 9482).unwrap().centre();
        // OSM precision (1e-7°), so the XML round trip below is exact.
        let q = |p: LatLon| {
            LatLon::new(
                (p.lat_deg * 1e7).round() / 1e7,
                (p.lon_deg * 1e7).round() / 1e7,
            )
        };
        let w = OsmWay {
            id: 7,
            highway: "primary".into(),
            name: Some("Pohjoisesplanadi & <co>".into()),
            node_ids: vec![1, 2, 3],
            coords: vec![
                q(LatLon::new(mid_lat, b.east - 0.001)),
                q(LatLon::new(mid_lat, b.east + 0.001)),
                q(far),
            ],
        };
        let tiles = tiles_of_way(&w, 15);
        assert!(tiles.contains(&t));
        assert!(tiles.contains(&TileId::new(15, 18654, 9484).unwrap()));
        assert!(tiles.contains(&TileId::new(15, 18655, 9482).unwrap()));
        // Not the north-west neighbour the bounding box would have added.
        assert!(!tiles.contains(&TileId::new(15, 18653, 9483).unwrap()));
        let cut = cut_into_tiles(std::slice::from_ref(&w), 15, DEFAULT_MAX_TILES).unwrap();
        assert_eq!(cut.len(), tiles.len());
        // The XML of a tile reads back to the same way, bit for bit.
        let xml = ways_to_osm_xml([&w]);
        let filter = ["primary".to_string()].into_iter().collect();
        let x =
            crate::osm::extract::parse_xml(std::path::Path::new("t.osm"), &xml, &filter).unwrap();
        assert_eq!(x.ways, vec![w]);
    }
}
