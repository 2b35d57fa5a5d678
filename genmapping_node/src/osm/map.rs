//! The loaded road map: drivable ways, their ECEF nodes and an R-tree over their segments.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use rstar::RTree;
use rstar::primitives::{GeomWithData, Rectangle};

use super::OsmError;
use super::extract::{self, LoadStats, MapFormat, OsmWay};
use super::geodesy::{EnuFrame, LatLon};

/// A segment of a way: nodes `first` and `first + 1` of the flat node array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Seg {
    /// Index of the way in [`OsmMap::ways`].
    pub way: u32,
    /// Index of the segment's first node in the flat ECEF array.
    pub first: u32,
}

type SegBox = GeomWithData<Rectangle<[f64; 3]>, Seg>;

/// Drivable OSM ways with a spatial index, ready to be queried around GPS fixes.
#[derive(Debug, Clone)]
pub struct OsmMap {
    source: Option<PathBuf>,
    format: Option<MapFormat>,
    ways: Vec<OsmWay>,
    stats: LoadStats,
    /// ECEF of every way node, way after way, so a fix's ENU is one rotation away per node.
    pub(crate) ecef: Vec<Vector3<f64>>,
    /// The index frame: ENU at the extract's centre, up kept, so box distances are exact chord
    /// distances however large the extract (a flat 2D plane would distort far from its origin).
    frame: EnuFrame,
    index: RTree<SegBox>,
}

impl OsmMap {
    /// Loads the ways of `path` (`.osm.pbf` or `.osm` XML) whose `highway` value is in `highways`.
    pub fn load(path: impl AsRef<Path>, highways: &[String]) -> Result<Self, OsmError> {
        let path = path.as_ref();
        let filter: HashSet<String> = highways.iter().cloned().collect();
        let x = extract::load(path, &filter)?;
        let mut map = Self::build(x.ways, x.stats);
        map.source = Some(path.to_path_buf());
        map.format = Some(x.format);
        tracing::info!(
            file = %path.display(),
            ways = map.ways.len(),
            segments = map.index.size(),
            missing_node_refs = map.stats.missing_node_refs,
            "OSM road map loaded"
        );
        Ok(map)
    }

    /// A map of the given ways (at least two coordinates each to be drawn), e.g. synthetic roads.
    pub fn from_ways(ways: Vec<OsmWay>) -> Self {
        let stats = LoadStats {
            ways_read: ways.len(),
            nodes_read: ways.iter().map(|w| w.coords.len()).sum(),
            ..LoadStats::default()
        };
        Self::build(ways, stats)
    }

    fn build(ways: Vec<OsmWay>, mut stats: LoadStats) -> Self {
        let ways: Vec<OsmWay> = ways
            .into_iter()
            .filter(|w| w.coords.len() >= 2 && w.coords.iter().all(LatLon::is_valid))
            .collect();
        stats.ways_kept = ways.len();
        let frame = EnuFrame::at(centre(&ways));
        let mut ecef = Vec::with_capacity(ways.iter().map(|w| w.coords.len()).sum());
        let mut boxes = Vec::with_capacity(ecef.capacity());
        for (wi, w) in ways.iter().enumerate() {
            let start = ecef.len();
            ecef.extend(w.coords.iter().map(LatLon::to_ecef));
            for k in start..ecef.len() - 1 {
                let a = frame.ecef_to_enu(&ecef[k]);
                let b = frame.ecef_to_enu(&ecef[k + 1]);
                boxes.push(GeomWithData::new(
                    Rectangle::from_corners([a.x, a.y, a.z], [b.x, b.y, b.z]),
                    Seg {
                        way: wi as u32,
                        first: k as u32,
                    },
                ));
            }
        }
        Self {
            source: None,
            format: None,
            ways,
            stats,
            ecef,
            frame,
            index: RTree::bulk_load(boxes),
        }
    }

    /// The kept ways, sorted by id.
    pub fn ways(&self) -> &[OsmWay] {
        &self.ways
    }

    /// What loading kept and dropped.
    pub fn stats(&self) -> &LoadStats {
        &self.stats
    }

    /// The file the map was loaded from, if any.
    pub fn source(&self) -> Option<&Path> {
        self.source.as_deref()
    }

    /// The format of that file, if any.
    pub fn format(&self) -> Option<MapFormat> {
        self.format
    }

    /// Number of indexed segments.
    pub fn segment_count(&self) -> usize {
        self.index.size()
    }

    /// Segments whose bounding boxes come within `radius_m` of `fix`.
    pub(crate) fn segments_near(&self, fix: LatLon, radius_m: f64) -> Vec<Seg> {
        let c = self.frame.to_enu(fix);
        self.index
            .locate_within_distance([c.x, c.y, c.z], radius_m * radius_m)
            .map(|g| g.data)
            .collect()
    }

    /// Indices into [`OsmMap::ways`] of the ways with a segment box within `radius_m` of `fix`.
    pub fn ways_near(&self, fix: LatLon, radius_m: f64) -> Vec<usize> {
        let mut w: Vec<usize> = self
            .segments_near(fix, radius_m)
            .iter()
            .map(|s| s.way as usize)
            .collect();
        w.sort_unstable();
        w.dedup();
        w
    }
}

/// The centre of the coordinates' bounding box (any point would do for exactness; a central one
/// keeps the index boxes flat).
fn centre(ways: &[OsmWay]) -> LatLon {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for c in ways.iter().flat_map(|w| &w.coords) {
        lo = [lo[0].min(c.lat_deg), lo[1].min(c.lon_deg)];
        hi = [hi[0].max(c.lat_deg), hi[1].max(c.lon_deg)];
    }
    if lo[0].is_finite() {
        LatLon::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0)
    } else {
        LatLon::new(0.0, 0.0)
    }
}
