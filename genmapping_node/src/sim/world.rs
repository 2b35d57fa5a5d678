//! A simulated world: map elements (what the ground truth is made of) plus render geometry
//! (road surface, paint, raised sidewalks, boxes), all in the world `map` frame (ENU, metres).

use serde::{Deserialize, Serialize};

use crate::classes::ElementClass;
use crate::geometry::polyline::{BucketIndex, V2, in_convex_quad, in_polygon, seg_distance};
use crate::osm::LatLon;

/// One map element instance: a polyline (closed for crossings) with an id stable in its world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapElement {
    /// Id, unique and stable within the world.
    pub id: u32,
    /// Class.
    pub class: ElementClass,
    /// Vertices, metres (world frame, or `base_link` once transformed).
    pub points: Vec<[f64; 2]>,
    /// Whether the last vertex connects back to the first (crossing outlines).
    pub closed: bool,
}

/// What the ground is at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Asphalt at z = 0.
    Road,
    /// Raised paving at the curb height.
    Sidewalk,
    /// Raised grass/verge at the curb height.
    Grass,
}

/// A road corridor: asphalt within `half_width` of the centreline, sidewalk beyond it.
#[derive(Debug, Clone)]
pub struct Corridor {
    /// Centreline vertices.
    pub points: Vec<V2>,
    /// Half-width of the asphalt, metres.
    pub half_width: f64,
    /// Width of the sidewalk band beyond the curb, metres.
    pub sidewalk: f64,
}

/// A raised island inside the asphalt of a corridor world (a median, a splitter or refuge
/// island, the centre of a roundabout): its outline is a curb, like the corridor edges.
#[derive(Debug, Clone)]
pub struct Island {
    /// Outline vertices (closed: the last connects back to the first).
    pub outline: Vec<V2>,
    /// What its top is: paving or grass.
    pub surface: Surface,
}

/// How the road surface is described.
#[derive(Debug, Clone)]
pub enum SurfaceModel {
    /// Union of corridors (procedural worlds).
    Corridors(Vec<Corridor>),
    /// Polygons (Lanelet2 maps): asphalt inside any `road` polygon (lanelets, parking areas),
    /// else grass inside any `grass` polygon (vegetation areas), else raised paving.
    Polygons {
        /// Asphalt at z = 0.
        road: Vec<Vec<V2>>,
        /// Raised grass verges.
        grass: Vec<Vec<V2>>,
    },
}

/// A convex painted quad on the road (a dash, a piece of solid line, a zebra stripe).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaintQuad {
    /// Corners in order (world xy).
    pub corners: [[f64; 2]; 4],
    /// Paint reflectance 0–1 (white ≈ 0.85, worn lower).
    pub brightness: f32,
}

/// What a box stands for (its colours and shading).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxKind {
    /// A car, parked or moving.
    Vehicle,
    /// A pedestrian.
    Pedestrian,
    /// A building beyond the sidewalk.
    Building,
    /// Street furniture: a pole, a tree's trunk or crown, a barrier or fence segment.
    Fixture,
}

/// How a box moves: along a path at constant speed from arc length `s0` at t = 0.
#[derive(Debug, Clone)]
pub struct Motion {
    /// Path vertices (world).
    pub path: Vec<V2>,
    /// Arc lengths of the path vertices.
    pub s: Vec<f64>,
    /// Arc length at t = 0.
    pub s0: f64,
    /// Speed, m/s (negative drives the path backwards).
    pub speed: f64,
}

/// An oriented 3-D box standing on z = `z0`: a vehicle, a pedestrian or a building.
#[derive(Debug, Clone)]
pub struct SimBox {
    /// Centre of the footprint at t = 0 (world xy).
    pub center: V2,
    /// Bottom height, metres.
    pub z0: f64,
    /// Length (along yaw), width, height, metres.
    pub size: [f64; 3],
    /// Heading of the length axis, radians CCW from east.
    pub yaw: f64,
    /// Base colour, linear 0–1 RGB.
    pub color: [f32; 3],
    /// Kind.
    pub kind: BoxKind,
    /// Motion, if it moves.
    pub motion: Option<Motion>,
}

impl SimBox {
    /// Centre and heading at time `t` (seconds).
    pub fn pose_at(&self, t: f64) -> (V2, f64) {
        match &self.motion {
            None => (self.center, self.yaw),
            Some(m) => {
                let (p, d) = crate::geometry::polyline::point_at(&m.path, &m.s, m.s0 + m.speed * t);
                let yaw = d.y.atan2(d.x)
                    + if m.speed < 0.0 {
                        std::f64::consts::PI
                    } else {
                        0.0
                    };
                (p, yaw)
            }
        }
    }
}

/// A road as an OSM-like centreline (for `osm.osm`).
#[derive(Debug, Clone)]
pub struct RoadWay {
    /// Stable id within the world.
    pub id: u32,
    /// OSM `highway` value.
    pub highway: String,
    /// Street name.
    pub name: String,
    /// Centreline vertices (world).
    pub points: Vec<V2>,
}

/// Colours of the ground materials, chosen per world.
#[derive(Debug, Clone, Copy)]
pub struct Palette {
    /// Asphalt reflectance.
    pub asphalt: [f32; 3],
    /// Sidewalk paving.
    pub sidewalk: [f32; 3],
    /// Grass verge.
    pub grass: [f32; 3],
    /// Curb stone face.
    pub curb: [f32; 3],
    /// Sky at the horizon.
    pub sky: [f32; 3],
    /// Strength of the asphalt texture noise (0–1).
    pub asphalt_noise: f32,
}

/// A complete world: ground truth elements, render geometry, roads and the ego's route.
#[derive(Debug, Clone)]
pub struct World {
    /// `procedural` or `lanelet2`.
    pub kind: String,
    /// Seed it was made from.
    pub seed: u64,
    /// WGS84 point at the world origin (ENU tangent plane there).
    pub geo_origin: LatLon,
    /// Map elements in the world frame.
    pub elements: Vec<MapElement>,
    /// Road surface.
    pub surface: SurfaceModel,
    /// Curb / sidewalk height, metres.
    pub curb_height: f64,
    /// Painted quads.
    pub paint: Vec<PaintQuad>,
    /// Boxes (static and moving).
    pub boxes: Vec<SimBox>,
    /// OSM-like road centrelines (exact; errors are added when writing `osm.osm`).
    pub roads: Vec<RoadWay>,
    /// The ego's route (centre of its lane), world xy.
    pub ego_path: Vec<V2>,
    /// Arc length on `ego_path` at frame 0.
    pub ego_s0: f64,
    /// Ego speed, m/s.
    pub ego_speed: f64,
    /// Material colours.
    pub palette: Palette,
    /// Raised islands on the asphalt with their bounds (corridor worlds; empty for polygons,
    /// whose islands are holes between road polygons).
    islands: Vec<(Island, V2, V2)>,
    paint_index: BucketIndex,
    surface_index: BucketIndex,
    /// Per surface-index item: (corridor or polygon index, segment index; for polygons 0 for
    /// road and 1 for grass).
    surface_items: Vec<(u32, u32)>,
}

impl World {
    /// Assembles a world and builds its spatial indices.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        kind: &str,
        seed: u64,
        geo_origin: LatLon,
        elements: Vec<MapElement>,
        surface: SurfaceModel,
        paint: Vec<PaintQuad>,
        boxes: Vec<SimBox>,
        roads: Vec<RoadWay>,
        ego_path: Vec<V2>,
        ego_s0: f64,
        ego_speed: f64,
        palette: Palette,
    ) -> Self {
        let paint_boxes: Vec<(V2, V2)> = paint
            .iter()
            .map(|q| {
                let pts = q.corners.iter().map(|c| V2::new(c[0], c[1]));
                crate::geometry::polyline::bounds(pts).unwrap_or_default()
            })
            .collect();
        let paint_index = BucketIndex::build(&paint_boxes, 1.0);
        let mut items = Vec::new();
        let mut boxes_s = Vec::new();
        // Fewer, longer segments make the per-pixel surface test cheap; 2 cm is far below a pixel.
        let surface = match surface {
            SurfaceModel::Corridors(cs) => SurfaceModel::Corridors(
                cs.into_iter()
                    .map(|c| Corridor {
                        points: crate::geometry::polyline::simplify(&c.points, 0.02),
                        ..c
                    })
                    .collect(),
            ),
            other => other,
        };
        match &surface {
            SurfaceModel::Corridors(cs) => {
                for (ci, c) in cs.iter().enumerate() {
                    let r = c.half_width + c.sidewalk + 0.5;
                    for (si, w) in c.points.windows(2).enumerate() {
                        let lo = w[0].inf(&w[1]) - V2::new(r, r);
                        let hi = w[0].sup(&w[1]) + V2::new(r, r);
                        boxes_s.push((lo, hi));
                        items.push((ci as u32, si as u32));
                    }
                }
            }
            SurfaceModel::Polygons { road, grass } => {
                for (kind, ps) in [road, grass].into_iter().enumerate() {
                    for (pi, p) in ps.iter().enumerate() {
                        if let Some(b) = crate::geometry::polyline::bounds(p.iter().copied()) {
                            boxes_s.push(b);
                            items.push((pi as u32, kind as u32));
                        }
                    }
                }
            }
        }
        let surface_index = BucketIndex::build(&boxes_s, 2.0);
        Self {
            kind: kind.into(),
            seed,
            geo_origin,
            elements,
            surface,
            curb_height: 0.15,
            paint,
            boxes,
            roads,
            ego_path,
            ego_s0,
            ego_speed,
            palette,
            islands: Vec::new(),
            paint_index,
            surface_index,
            surface_items: items,
        }
    }

    /// The same world with raised `islands` on its asphalt.
    pub fn with_islands(mut self, islands: Vec<Island>) -> Self {
        self.islands = islands
            .into_iter()
            .filter_map(|i| {
                let (lo, hi) = crate::geometry::polyline::bounds(i.outline.iter().copied())?;
                Some((i, lo, hi))
            })
            .collect();
        self
    }

    /// The raised islands on the asphalt.
    pub fn islands(&self) -> impl Iterator<Item = &Island> {
        self.islands.iter().map(|(i, _, _)| i)
    }

    /// What road point `p`, `margin` metres inside the corridors, is once the islands are
    /// counted: an island's raised surface (margin 0), or road with the margin shrunk to the
    /// nearest island's outline.
    fn on_islands(&self, p: V2, margin: f64) -> (Surface, f64) {
        let mut margin = margin;
        for (island, lo, hi) in &self.islands {
            if p.x < lo.x - margin
                || p.y < lo.y - margin
                || p.x > hi.x + margin
                || p.y > hi.y + margin
            {
                continue;
            }
            if in_polygon(p, &island.outline) {
                return (island.surface, 0.0);
            }
            let n = island.outline.len();
            for k in 0..n {
                let d = seg_distance(p, island.outline[k], island.outline[(k + 1) % n]);
                margin = margin.min(d);
            }
        }
        (Surface::Road, margin)
    }

    /// What the ground is at (x, y).
    #[inline]
    pub fn surface_at(&self, x: f64, y: f64) -> Surface {
        self.surface_and_margin(x, y).0
    }

    /// What the ground is at (x, y), and how far inside the road it is: every point closer
    /// than the margin (metres) is also road. The margin is 0 off the road and for polygon
    /// worlds, so callers that use it to skip a second query stay exact.
    #[inline]
    pub fn surface_and_margin(&self, x: f64, y: f64) -> (Surface, f64) {
        let p = V2::new(x, y);
        let cand = self.surface_index.query(x, y);
        match &self.surface {
            SurfaceModel::Corridors(cs) => {
                let mut best = f64::INFINITY;
                let mut walk = 0.0;
                for &k in cand {
                    let (ci, si) = self.surface_items[k as usize];
                    let c = &cs[ci as usize];
                    let si = si as usize;
                    let d = seg_distance(p, c.points[si], c.points[si + 1]) - c.half_width;
                    if d < best {
                        best = d;
                        walk = c.sidewalk;
                    }
                }
                // min over corridors of (distance − half-width) is 1-Lipschitz.
                if best < 0.0 {
                    self.on_islands(p, -best)
                } else if best < walk {
                    (Surface::Sidewalk, 0.0)
                } else {
                    (Surface::Grass, 0.0)
                }
            }
            SurfaceModel::Polygons { road, grass } => {
                let inside = |kind: u32| {
                    let ps = if kind == 0 { road } else { grass };
                    cand.iter().any(|&k| {
                        let (pi, kk) = self.surface_items[k as usize];
                        kk == kind && in_polygon(p, &ps[pi as usize])
                    })
                };
                // Road first: a lanelet drawn over a vegetation area is still asphalt.
                if inside(0) {
                    (Surface::Road, 0.0)
                } else if inside(1) {
                    (Surface::Grass, 0.0)
                } else {
                    (Surface::Sidewalk, 0.0)
                }
            }
        }
    }

    /// Paint reflectance at (x, y), if any paint is there.
    #[inline]
    pub fn paint_at(&self, x: f64, y: f64) -> Option<f32> {
        self.paint_index
            .query(x, y)
            .iter()
            .map(|&k| &self.paint[k as usize])
            .find(|q| in_convex_quad([x, y], &q.corners))
            .map(|q| q.brightness)
    }

    /// Ego pose (x, y, yaw) in the world at time `t` seconds.
    pub fn ego_pose_at(&self, t: f64) -> (f64, f64, f64) {
        let s = crate::geometry::polyline::arc_lengths(&self.ego_path);
        let (p, d) = crate::geometry::polyline::point_at(
            &self.ego_path,
            &s,
            self.ego_s0 + self.ego_speed * t,
        );
        (p.x, p.y, d.y.atan2(d.x))
    }

    /// Number of frames of `period` seconds the ego can drive before its route ends (minus a margin).
    pub fn max_frames(&self, period: f64) -> usize {
        let s = crate::geometry::polyline::arc_lengths(&self.ego_path);
        let len = s.last().copied().unwrap_or(0.0) - self.ego_s0 - 35.0;
        if len <= 0.0 || self.ego_speed <= 0.0 {
            return 0;
        }
        (len / (self.ego_speed * period)).floor() as usize + 1
    }
}
