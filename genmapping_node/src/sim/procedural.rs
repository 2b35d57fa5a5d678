//! Procedural road worlds, deterministic from a seed: a main road of straight and curved
//! pieces with T and X intersections, lane paint, zebra crossings, curbs and sidewalks,
//! parked and moving vehicles, pedestrians and buildings.

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{
    BoxKind, Corridor, Island, MapElement, Motion, PaintQuad, Palette, RoadWay, SimBox, Surface,
    SurfaceModel, World,
};
use crate::classes::ElementClass;
use crate::geometry::polyline::{
    V2, arc_lengths, densify, offset, point_at, polyline_distance, seg_distance, split_where,
};
use crate::osm::LatLon;

/// Where the ego starts on its route (metres from the start of the main road), so that the
/// grid's 30 m behind the ego is already on the road.
const EGO_START: f64 = 40.0;
/// Lanes each way of a wide-roads world's main road, drawn uniformly from this list: two and
/// three lanes are the common city arterials, one and four the ends.
const WIDE_LANES: [usize; 6] = [1, 2, 2, 3, 3, 4];

/// A lane-line paint style.
#[derive(Clone, Copy)]
struct LineStyle {
    width: f64,
    /// (dash, gap) lengths in metres, `None` for solid.
    dash: Option<(f64, f64)>,
}

/// Mutable state while a world is assembled.
struct Builder {
    rng: ChaCha8Rng,
    next_id: u32,
    elements: Vec<MapElement>,
    paint: Vec<PaintQuad>,
    paint_brightness: f32,
    islands: Vec<Island>,
}

impl Builder {
    fn id(&mut self) -> u32 {
        self.next_id += 1;
        self.next_id
    }

    /// A raised island whose curb is `outline`: a closed road boundary of the ground truth.
    fn island(&mut self, outline: Vec<V2>, surface: Surface) {
        self.element(ElementClass::Boundary, &outline, true);
        self.islands.push(Island { outline, surface });
    }

    fn element(&mut self, class: ElementClass, points: &[V2], closed: bool) {
        let id = self.id();
        self.elements.push(MapElement {
            id,
            class,
            points: points.iter().map(|p| [p.x, p.y]).collect(),
            closed,
        });
    }

    /// Paint along `line` (a divider piece) in `style`; `phase` is the dash pattern offset.
    fn paint_line(&mut self, line: &[V2], style: LineStyle, phase: f64) {
        let s = arc_lengths(line);
        let total = *s.last().unwrap_or(&0.0);
        let intervals: Vec<(f64, f64)> = match style.dash {
            None => vec![(0.0, total)],
            Some((dash, gap)) => {
                let period = dash + gap;
                let mut out = Vec::new();
                let mut a = -(phase.rem_euclid(period));
                while a < total {
                    let (lo, hi) = (a.max(0.0), (a + dash).min(total));
                    if hi - lo > 0.05 {
                        out.push((lo, hi));
                    }
                    a += period;
                }
                out
            }
        };
        for (lo, hi) in intervals {
            let n = ((hi - lo) / 1.0).ceil().max(1.0) as usize;
            let pts: Vec<(V2, V2)> = (0..=n)
                .map(|k| point_at(line, &s, lo + (hi - lo) * k as f64 / n as f64))
                .collect();
            for w in pts.windows(2) {
                self.quad_strip(w[0], w[1], style.width);
            }
        }
    }

    /// One quad of width `w` between two (point, tangent) samples.
    fn quad_strip(&mut self, a: (V2, V2), b: (V2, V2), w: f64) {
        let na = V2::new(-a.1.y, a.1.x) * (w / 2.0);
        let nb = V2::new(-b.1.y, b.1.x) * (w / 2.0);
        let c = [a.0 + na, b.0 + nb, b.0 - nb, a.0 - na];
        let jitter: f32 = self.rng.random_range(-0.05..0.05);
        self.paint.push(PaintQuad {
            corners: c.map(|p| [p.x, p.y]),
            brightness: (self.paint_brightness + jitter).clamp(0.4, 1.0),
        });
    }

    /// A zebra crossing centred at `c` with road direction `t`: stripes along `t`, `length`
    /// long, across ±`half_width`, framed by two edge bars across the road (ladder style); its
    /// outline becomes a closed `ped_crossing` element.
    fn zebra(&mut self, c: V2, t: V2, length: f64, half_width: f64) {
        let n = V2::new(-t.y, t.x);
        let (stripe, gap) = (0.5, 0.5);
        let usable = 2.0 * half_width - 0.6;
        let count = ((usable + gap) / (stripe + gap)).floor().max(1.0) as usize;
        let span = count as f64 * (stripe + gap) - gap;
        for k in 0..count {
            let off = -span / 2.0 + stripe / 2.0 + k as f64 * (stripe + gap);
            let m = c + n * off;
            self.quad_strip(
                (m - t * (length / 2.0), t),
                (m + t * (length / 2.0), t),
                stripe,
            );
        }
        // Ladder style: solid bars along both edges across the road, as in Boston and
        // Singapore, so the painted outline is what the ground truth draws.
        let bar = 0.3;
        for side in [-1.0, 1.0] {
            let m = c + t * (side * length / 2.0);
            self.quad_strip((m - n * half_width, n), (m + n * half_width, n), bar);
        }
        let h = t * (length / 2.0);
        let w = n * half_width;
        let outline = [c - h - w, c + h - w, c + h + w, c - h + w];
        self.element(ElementClass::PedCrossing, &outline, true);
    }
}

/// An intersection on the main road.
struct Junction {
    s: f64,
    side_half_width: f64,
    crossing_len: f64,
}

/// Makes a procedural world from `seed` whose ego route is at least `route_m` metres long.
pub fn generate(seed: u64, route_m: f64) -> World {
    generate_with(seed, route_m, Variety::default())
}

/// What a procedural world has beyond the plain one's straight-through roads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Variety {
    /// Raised islands: medians, splitters, refuges and central islands.
    pub islands: bool,
    /// Side roads leaving at 30–150° instead of square, and curves down to 30 m radius.
    pub oblique: bool,
    /// Parking lots behind the sidewalks, each with a driveway, stall lines and parked cars.
    pub lots: bool,
    /// Main roads of one to four lanes each way, the ego in any lane of its direction.
    pub wide: bool,
}

/// [`generate`], with the `variety` asked for. Islands: a median between the two
/// directions on some roads, splitter islands in the mouths of side roads, refuge islands at
/// mid-block crossings and a central island at crossroads where the lanes leave room.
///
/// Real road edges are not only the two curbs of a straight road: medians, islands and
/// roundabouts put curbs a metre from the ego, where a network that has only seen corridor
/// edges draws a lane line.
///
/// Oblique: real road edges cross the grid at every angle (junction corners, merges,
/// bends), while square side roads and gentle curves put nearly every edge along or across
/// the ego's heading.
///
/// Lots: a real drivable area is not only lanes. Parking lots and their driveways widen it
/// beyond the curb, their outline is road boundary 10–25 m from the lane lines, and their
/// stall lines are paint that is no divider.
///
/// Wide: the plain main road has one or two lanes each way and the ego in its outer lane
/// (or either of two), so its road edges lie at a few offsets from the ego (of the boundary
/// cells, 40 % 1.5–6 m to the right and none within 1.5 m). Real roads put the ego in any
/// lane of up to four, with the curb anywhere from 2 m to 15 m away.
///
/// Each variety draws from its own random stream, so a seed's world without it is the same
/// as [`generate`]'s.
pub fn generate_with(seed: u64, route_m: f64, variety: Variety) -> World {
    let mut st = Streams {
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_6e4d_a991),
        irng: ChaCha8Rng::seed_from_u64(seed ^ 0x151a_4d5e_ed00),
        orng: ChaCha8Rng::seed_from_u64(seed ^ 0x0b11_90e5_7a11),
        lrng: ChaCha8Rng::seed_from_u64(seed ^ 0x0010_750f_ca25),
        wrng: variety
            .wide
            .then(|| ChaCha8Rng::seed_from_u64(seed ^ 0x0000_0a1d_e1a4)),
        islands: variety.islands,
        oblique: variety.oblique,
    };
    let road = MainRoad::draw(&mut st, EGO_START + route_m + 60.0);
    let mut b = Builder {
        next_id: 0,
        elements: Vec::new(),
        paint: Vec::new(),
        paint_brightness: st.rng.random_range(0.82..0.92),
        islands: Vec::new(),
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x9a1e7),
    };
    let mut net = Network::lay_out(&road, &mut st, &mut b);
    if variety.lots {
        net.parking_lots(&road, &mut st.lrng, &mut b);
    }
    let dashed = main_dividers(&road, &net, &mut st.rng, &mut b);
    if road.median > 0.0 {
        median_islands(&road, &net, &mut b);
    }
    side_centre_lines(&net, dashed, &mut b);
    curbs(&net.corridors, &mut b);

    // Ego lane: right-hand traffic, a lane right of the centre line.
    let mut ego_lane = if road.lanes == 2 && st.rng.random_bool(0.5) {
        0.5
    } else {
        road.lanes as f64 - 0.5
    };
    if let Some(w) = st.wrng.as_mut() {
        ego_lane = w.random_range(0..road.lanes) as f64 + 0.5;
    }
    let ego_path = offset(&road.points, -road.median - ego_lane * road.lane_w);
    let ego_speed: f64 = st.rng.random_range(6.0..11.0);

    let rng = &mut st.rng;
    let mut boxes = Vec::new();
    if road.strip > 2.0 {
        parked_cars(&road, &net, rng, &mut boxes);
    }
    moving_cars(&road, (ego_lane, ego_speed), rng, &mut boxes);
    pedestrians(&road, rng, &mut boxes);
    buildings(&road, &net, rng, &mut boxes);
    if variety.lots {
        lot_stalls_and_cars(&net.lots, &mut st.lrng, &mut b, &mut boxes);
    }

    let palette = palette(rng);
    let origin = LatLon::new(rng.random_range(47.0..54.0), rng.random_range(6.0..14.0));
    World::new(
        "procedural",
        seed,
        origin,
        b.elements,
        SurfaceModel::Corridors(net.corridors),
        b.paint,
        boxes,
        net.roads,
        ego_path,
        EGO_START,
        ego_speed,
        palette,
    )
    .with_islands(b.islands)
}

/// The world's random streams: the main one, the islands', the oblique geometry's and the
/// parking lots'.
struct Streams {
    rng: ChaCha8Rng,
    irng: ChaCha8Rng,
    orng: ChaCha8Rng,
    lrng: ChaCha8Rng,
    /// The wide roads' stream, present only with them.
    wrng: Option<ChaCha8Rng>,
    /// Whether the world has islands; without, the island stream is never drawn from.
    islands: bool,
    /// Whether side roads and bends are oblique; without, its stream is never drawn from.
    oblique: bool,
}

impl Streams {
    /// Whether to place an island, with probability `p`; false, drawing nothing, without
    /// islands.
    fn island(&mut self, p: f64) -> bool {
        self.islands && self.irng.random_bool(p)
    }
}

/// The main road: its cross-section and its centreline.
struct MainRoad {
    lanes: usize,
    lane_w: f64,
    /// Width of the strip beside the outer lane (parking when wide).
    strip: f64,
    /// Half-width of the median (0: none).
    median: f64,
    /// Half-width of the asphalt.
    hw: f64,
    sidewalk: f64,
    /// Centreline, 1 m apart, and its arc lengths.
    points: Vec<V2>,
    s: Vec<f64>,
    /// Length of the centreline as drawn.
    len: f64,
    /// (start, end) arc lengths of the straight pieces.
    straights: Vec<(f64, f64)>,
}

impl MainRoad {
    /// Draws the cross-section and a centreline at least `need` metres long.
    fn draw(st: &mut Streams, need: f64) -> Self {
        let rng = &mut st.rng;
        let mut lanes: usize = if rng.random_bool(0.5) { 1 } else { 2 };
        if let Some(w) = st.wrng.as_mut() {
            lanes = WIDE_LANES[w.random_range(0..WIDE_LANES.len())];
        }
        let lane_w: f64 = rng.random_range(3.0..3.6);
        let strip = if rng.random_bool(0.6) { 2.2 } else { 0.5 };
        // The median comes from the island stream.
        let median: f64 = if st.island(0.4) {
            st.irng.random_range(0.5..2.0)
        } else {
            0.0
        };
        let rng = &mut st.rng;
        let hw = lanes as f64 * lane_w + strip + median;
        let sidewalk: f64 = rng.random_range(2.0..3.5);
        let tight = st.oblique.then_some(&mut st.orng);
        let (points, straights, len) = centreline(&mut st.rng, tight, need);
        let s = arc_lengths(&points);
        Self {
            lanes,
            lane_w,
            strip,
            median,
            hw,
            sidewalk,
            points,
            s,
            len,
            straights,
        }
    }

    /// The line `off` metres left of the centreline, with its arc lengths.
    fn lane(&self, off: f64) -> (Vec<V2>, Vec<f64>) {
        let p = offset(&self.points, off);
        let s = arc_lengths(&p);
        (p, s)
    }
}

/// Main centreline from straight and curved pieces, 1 m apart, at least `need` long; with
/// the straight pieces' arc-length spans and the length drawn. With `tight`, bend radii are
/// drawn from it down to 30 m instead.
fn centreline(
    rng: &mut ChaCha8Rng,
    mut tight: Option<&mut ChaCha8Rng>,
    need: f64,
) -> (Vec<V2>, Vec<(f64, f64)>, f64) {
    let mut pts = vec![V2::zeros()];
    let mut heading: f64 = rng.random_range(0.0..2.0 * PI);
    let mut straights: Vec<(f64, f64)> = Vec::new();
    let mut len = 0.0;
    let mut first = true;
    while len < need {
        let straight = first || rng.random_bool(0.55);
        first = false;
        let start = len;
        let mut p = *pts.last().unwrap_or(&V2::zeros());
        if straight {
            let l: f64 = if pts.len() == 1 {
                rng.random_range(120.0..170.0)
            } else {
                rng.random_range(70.0..130.0)
            };
            for _ in 0..l.round() as usize {
                p += V2::new(heading.cos(), heading.sin());
                pts.push(p);
            }
            len += l.round();
            straights.push((start, len));
        } else {
            // The plain radius is drawn even when `tight` replaces it, so the main stream,
            // and with it the rest of the world, is the plain one's.
            let mut r: f64 = rng.random_range(60.0..200.0);
            if let Some(t) = tight.as_deref_mut() {
                r = t.random_range(30.0..200.0);
            }
            let ang: f64 =
                rng.random_range(0.25..0.9) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let steps = (r * ang.abs()).round().max(1.0) as usize;
            let dh = ang / steps as f64;
            for _ in 0..steps {
                heading += dh;
                p += V2::new(heading.cos(), heading.sin()) * (r * ang.abs() / steps as f64);
                pts.push(p);
            }
            len += r * ang.abs();
        }
    }
    (pts, straights, len)
}

/// The road network around the main road: corridors, OSM ways, junctions and crossings.
struct Network {
    corridors: Vec<Corridor>,
    roads: Vec<RoadWay>,
    junctions: Vec<Junction>,
    /// (s, length) of mid-block crossings.
    crossings_s: Vec<(f64, f64)>,
    /// Side roads with the distance from the junction where their centre line starts.
    side_paths: Vec<(Vec<V2>, f64)>,
    /// Parking lots beside the main road.
    lots: Vec<Lot>,
}

/// A parking lot: a stadium of asphalt (a corridor around a straight axis parallel to the
/// main road) behind the sidewalk, joined to the road by a driveway across it.
struct Lot {
    /// Centre of the axis.
    centre: V2,
    /// Unit direction of the axis (the main road's) and unit normal away from the road.
    t: V2,
    n: V2,
    /// Half-length of the axis (the stalls' span) and half-depth of the asphalt.
    half_len: f64,
    half_depth: f64,
    /// Along the axis from the centre: the driveway's centre, and its half-width.
    drive_at: f64,
    drive_half: f64,
    /// The driveway's centre line, from the main road's centre line to the axis.
    drive: [V2; 2],
}

impl Network {
    /// Junctions and mid-block crossings on the straight pieces of `road`.
    fn lay_out(road: &MainRoad, st: &mut Streams, b: &mut Builder) -> Self {
        let mut net = Self {
            corridors: vec![Corridor {
                points: road.points.clone(),
                half_width: road.hw,
                sidewalk: road.sidewalk,
            }],
            roads: vec![RoadWay {
                id: 1,
                highway: match road.lanes {
                    1 => "residential",
                    2 => "secondary",
                    _ => "primary",
                }
                .into(),
                name: "Main Street".into(),
                points: road.points.clone(),
            }],
            junctions: Vec::new(),
            crossings_s: Vec::new(),
            side_paths: Vec::new(),
            lots: Vec::new(),
        };
        for &(a, z) in &road.straights {
            // The first junction may come soon after the start, never behind the ego.
            if z - a < 70.0 || (a + z) / 2.0 < EGO_START + 20.0 {
                continue;
            }
            let s_mid = (a + z) / 2.0 + st.rng.random_range(-5.0..5.0);
            // Oblique worlds have a junction on nearly every straight: the angles are the point.
            if st.rng.random_bool(0.75) || (st.oblique && st.orng.random_bool(0.8)) {
                net.junction(road, s_mid, st, b);
            } else if st.rng.random_bool(0.5) {
                net.mid_block_crossing(road, s_mid, st, b);
            }
        }
        net
    }

    /// A T or X junction at `s_mid`: side roads, their crossings, and maybe a central island.
    fn junction(&mut self, road: &MainRoad, s_mid: f64, st: &mut Streams, b: &mut Builder) {
        let hw = road.hw;
        let (c, t) = point_at(&road.points, &road.s, s_mid);
        let n = V2::new(-t.y, t.x);
        let kind = st.rng.random_range(0..3); // 0: T left, 1: T right, 2: X
        let side_lane: f64 = st.rng.random_range(2.9..3.4);
        let cross_len: f64 = st.rng.random_range(3.0..4.5);
        // The side road's heading off the main road's: 30–150° when oblique, else square
        // exactly (`n`, not cos(π/2)), so the plain world stays the same to the last bit.
        let (u, sin, cot) = if st.oblique {
            let angle = st.orng.random_range(PI / 6.0..5.0 * PI / 6.0);
            (
                t * angle.cos() + n * angle.sin(),
                angle.sin(),
                angle.cos() / angle.sin(),
            )
        } else {
            (n, 1.0, 0.0)
        };
        // Along the side road, where its asphalt leaves the main road's; along the main road,
        // half the side road's mouth.
        let clear = (hw + side_lane * cot.abs()) / sin;
        let mouth = hw * cot.abs() + side_lane / sin;
        for dir in [1.0, -1.0] {
            if (kind == 0 && dir < 0.0) || (kind == 1 && dir > 0.0) {
                continue;
            }
            let side_len: f64 = st.rng.random_range(50.0..90.0);
            let path = densify(&[c, c + u * dir * side_len], 1.0);
            self.corridors.push(Corridor {
                points: path.clone(),
                half_width: side_lane,
                sidewalk: road.sidewalk,
            });
            let id = self.roads.len() as u32 + 1;
            self.roads.push(RoadWay {
                id,
                highway: "residential".into(),
                name: format!("Side Street {id}"),
                points: path.clone(),
            });
            let mut line_start = clear + 1.0 + 4.5 + 0.5;
            if st.island(0.5) {
                let from = clear + 1.0 + cross_len + 1.0;
                let length: f64 = st.irng.random_range(6.0..14.0);
                let half: f64 = st.irng.random_range(0.5..1.0);
                b.island(splitter(c, u * dir, from, length, half), Surface::Sidewalk);
                line_start = line_start.max(from + length + 0.5);
            }
            self.side_paths.push((path, line_start));
            // The side road's own crossing at its mouth.
            let d = clear + 1.0 + cross_len / 2.0;
            b.zebra(c + u * dir * d, u * dir, cross_len, side_lane);
        }
        for dir in [1.0, -1.0] {
            let sc = s_mid + dir * (mouth + 1.0 + cross_len / 2.0);
            let (cc, tc) = point_at(&road.points, &road.s, sc);
            b.zebra(cc, tc, cross_len, hw);
        }
        // A central island where the inner lanes pass it with room to spare.
        if kind == 2 && st.island(0.5) {
            let room = road.median + 0.5 * road.lane_w - 1.3;
            let r = st.irng.random_range(1.5..5.0f64).min(room);
            if r >= 1.0 {
                let outline: Vec<V2> = (0..32)
                    .map(|k| {
                        let a = k as f64 * std::f64::consts::TAU / 32.0;
                        c + V2::new(a.cos(), a.sin()) * r
                    })
                    .collect();
                b.island(outline, Surface::Grass);
            }
        }
        self.junctions.push(Junction {
            s: s_mid,
            side_half_width: mouth,
            crossing_len: cross_len,
        });
    }

    /// A zebra crossing at `s_mid` between junctions, maybe with a refuge island.
    fn mid_block_crossing(
        &mut self,
        road: &MainRoad,
        s_mid: f64,
        st: &mut Streams,
        b: &mut Builder,
    ) {
        let cross_len: f64 = st.rng.random_range(3.0..4.5);
        let (cc, tc) = point_at(&road.points, &road.s, s_mid);
        b.zebra(cc, tc, cross_len, road.hw);
        self.crossings_s.push((s_mid, cross_len));
        // A refuge island on the centre line, clear of the inner lanes.
        if road.median == 0.0 && st.island(0.5) {
            let half = st
                .irng
                .random_range(0.5..1.2f64)
                .min(0.5 * road.lane_w - 1.1);
            if half >= 0.35 {
                let nc = V2::new(-tc.y, tc.x);
                let h = tc * ((cross_len + 0.8) / 2.0);
                let w = nc * half;
                let outline = vec![cc - h - w, cc + h - w, cc + h + w, cc - h + w];
                b.island(outline, Surface::Sidewalk);
            }
        }
    }

    /// Whether main-road lines run at arc length `s`: clear of junctions and crossings.
    fn keep_s(&self, s: f64) -> bool {
        self.junctions
            .iter()
            .all(|j| (s - j.s).abs() > j.side_half_width + 1.0 + j.crossing_len + 0.5)
            && self
                .crossings_s
                .iter()
                .all(|&(c, l)| (s - c).abs() > l / 2.0 + 0.5)
    }

    /// Whether arc length `s` is within `margin` of a junction or crossing.
    fn near_junction(&self, s: f64, margin: f64) -> bool {
        self.junctions
            .iter()
            .any(|j| (s - j.s).abs() < j.side_half_width + j.crossing_len + margin)
            || self
                .crossings_s
                .iter()
                .any(|&(c, l)| (s - c).abs() < l + margin)
    }

    /// Parking lots on the main road's straights, each side with its own draw, where the
    /// whole stadium keeps the sidewalk between it and the road and clears every side road
    /// and lot already placed (both sidewalks and a metre). Their long edges become curbs
    /// with the corridors'; the round ends are added here as road boundary.
    fn parking_lots(&mut self, road: &MainRoad, rng: &mut ChaCha8Rng, b: &mut Builder) {
        for &(a, z) in &road.straights {
            for side in [1.0, -1.0] {
                if !rng.random_bool(0.6) {
                    continue;
                }
                let half_depth: f64 = rng.random_range(6.0..12.0);
                let half_len: f64 = rng.random_range(6.0..20.0);
                let at: f64 = rng.random_range(a..z);
                let drive_half: f64 = rng.random_range(2.8..3.5);
                let room = half_len - drive_half - 0.5;
                let drive_at: f64 = rng.random_range(-room..room);
                // Behind the main road's sidewalk, which the driveway crosses.
                let d = road.hw + road.sidewalk + half_depth;
                let (c, t) = point_at(&road.points, &road.s, at);
                let n = V2::new(-t.y, t.x) * side;
                let centre = c + n * d;
                let axis = densify(&[centre - t * half_len, centre + t * half_len], 1.0);
                // Where the road bends towards the lot's ends, the sidewalk would be lost.
                let keeps_sidewalk = axis
                    .iter()
                    .all(|p| polyline_distance(*p, &road.points) > d - 0.05);
                let clear = self.corridors.iter().skip(1).all(|o| {
                    let need = half_depth + o.half_width + road.sidewalk + o.sidewalk + 1.0;
                    axis.iter().all(|p| polyline_distance(*p, &o.points) > need)
                });
                let drive_s = at + drive_at;
                if !keeps_sidewalk || !clear || self.near_junction(drive_s, 2.0) {
                    continue;
                }
                let (p0, _) = point_at(&road.points, &road.s, drive_s);
                let drive = [p0, p0 + n * d];
                self.corridors.push(Corridor {
                    points: axis,
                    half_width: half_depth,
                    sidewalk: road.sidewalk,
                });
                self.corridors.push(Corridor {
                    points: densify(&drive, 1.0),
                    half_width: drive_half,
                    sidewalk: road.sidewalk,
                });
                // The stadium's round ends: half circles about the axis ends, from one long
                // edge to the other.
                for dir in [1.0, -1.0] {
                    let end = centre + t * (dir * half_len);
                    let arc: Vec<V2> = (0..=16)
                        .map(|k| {
                            let a = PI * (k as f64 / 16.0 - 0.5);
                            end + (t * (dir * a.cos()) + n * a.sin()) * half_depth
                        })
                        .collect();
                    b.element(ElementClass::Boundary, &arc, false);
                }
                self.lots.push(Lot {
                    centre,
                    t,
                    n,
                    half_len,
                    half_depth,
                    drive_at,
                    drive_half,
                    drive,
                });
            }
        }
    }
}

/// Stall lines (paint, no divider) and parked cars in each lot: a row along the far edge,
/// and one along the near edge where the lot is deep enough to leave a 6 m aisle; no stall
/// in the driveway's mouth. Parked cars of the main road that block a driveway are removed.
fn lot_stalls_and_cars(
    lots: &[Lot],
    rng: &mut ChaCha8Rng,
    b: &mut Builder,
    boxes: &mut Vec<SimBox>,
) {
    /// Depth of a stall, metres.
    const STALL: f64 = 5.2;
    boxes.retain(|x| {
        x.motion.is_some()
            || x.kind != BoxKind::Vehicle
            || lots
                .iter()
                .all(|l| seg_distance(x.center, l.drive[0], l.drive[1]) > l.drive_half + 2.5)
    });
    for l in lots {
        let width: f64 = rng.random_range(2.4..2.8);
        let occupancy: f64 = rng.random_range(0.4..0.9);
        let mut rows = vec![1.0];
        if l.half_depth >= STALL + 3.0 {
            rows.push(-1.0);
        }
        let count = (2.0 * l.half_len / width).floor() as usize;
        for &row in &rows {
            // From the curb 0.2 m in, across the stall's depth.
            let outer = l.n * (row * (l.half_depth - 0.2));
            let inner = l.n * (row * (l.half_depth - STALL));
            // The driveway enters the near row (the one facing the road).
            let in_mouth = |x: f64| row < 0.0 && (x - l.drive_at).abs() < l.drive_half + 1.0;
            for k in 0..=count {
                let along = -l.half_len + k as f64 * width;
                if in_mouth(along) {
                    continue;
                }
                let base = l.centre + l.t * along;
                b.quad_strip((base + outer, l.n), (base + inner, l.n), 0.1);
                let mid = along + width / 2.0;
                if k < count && !in_mouth(mid) && rng.random_bool(occupancy) {
                    let at = l.centre + l.t * mid + l.n * (row * (l.half_depth - 2.9));
                    let nose = if rng.random_bool(0.5) { 0.0 } else { PI };
                    let yaw = l.n.y.atan2(l.n.x) + nose;
                    boxes.push(car(rng, at, yaw, None));
                }
            }
        }
    }
}

/// Main-road dividers, interrupted through junctions and crossings; returns the dashed
/// style, which the side roads use too.
fn main_dividers(
    road: &MainRoad,
    net: &Network,
    rng: &mut ChaCha8Rng,
    b: &mut Builder,
) -> LineStyle {
    let dash = if rng.random_bool(0.5) {
        (3.0, 6.0)
    } else {
        (6.0, 12.0)
    };
    let dashed = LineStyle {
        width: rng.random_range(0.10..0.13),
        dash: Some(dash),
    };
    let solid = LineStyle {
        width: rng.random_range(0.12..0.15),
        dash: None,
    };
    let centre_style = if road.lanes >= 2 || rng.random_bool(0.4) {
        solid
    } else {
        dashed
    };
    // With a median its curbs take the centre line's place.
    let mut lines: Vec<(f64, LineStyle)> = Vec::new();
    if road.median == 0.0 {
        lines.push((0.0, centre_style));
    }
    for k in 1..road.lanes {
        let off = k as f64 * road.lane_w + road.median;
        lines.push((off, dashed));
        lines.push((-off, dashed));
    }
    for (off, style) in lines {
        let line = offset(&road.points, off);
        for (p, s0) in runs_where(&line, &road.s, |s| net.keep_s(s))
            .into_iter()
            .filter(|(p, _)| p.len() >= 2)
        {
            b.element(ElementClass::Divider, &p, false);
            b.paint_line(&p, style, s0);
        }
    }
    dashed
}

/// The median between junctions and crossings, where the centre line would be.
fn median_islands(road: &MainRoad, net: &Network, b: &mut Builder) {
    let median = road.median;
    let surface = if median > 1.0 {
        Surface::Grass
    } else {
        Surface::Sidewalk
    };
    let pieces = runs_where(&road.points, &road.s, |s| net.keep_s(s));
    for (p, _) in pieces.into_iter().filter(|(p, _)| p.len() >= 5) {
        let (left, right) = (offset(&p, median), offset(&p, -median));
        let mut outline = left.clone();
        outline.extend(right.iter().rev());
        b.element(ElementClass::Boundary, &outline, true);
        // The raised ground in pieces of 8 m that share their seams exactly: every road
        // pixel of a render asks whether it is on an island, and a short outline is a
        // short question.
        let mut i = 0;
        while i + 1 < left.len() {
            let j = (i + 8).min(left.len() - 1);
            let mut chunk = left[i..=j].to_vec();
            chunk.extend(right[i..=j].iter().rev());
            b.islands.push(Island {
                outline: chunk,
                surface,
            });
            i = j;
        }
    }
}

/// Side-road centre lines (dashed), from beyond their crossing (or island) outwards.
fn side_centre_lines(net: &Network, dashed: LineStyle, b: &mut Builder) {
    for (path, start) in &net.side_paths {
        let start = *start;
        let s = arc_lengths(path);
        let p: Vec<V2> = path
            .iter()
            .zip(&s)
            .filter(|(_, s)| **s > start)
            .map(|(p, _)| *p)
            .collect();
        if p.len() >= 2 {
            b.element(ElementClass::Divider, &p, false);
            b.paint_line(&p, dashed, 0.0);
        }
    }
}

/// Curbs: each corridor's edges, minus what lies on another corridor's asphalt.
fn curbs(corridors: &[Corridor], b: &mut Builder) {
    for (ci, c) in corridors.iter().enumerate() {
        for side in [1.0, -1.0] {
            let edge = densify(&offset(&c.points, side * c.half_width), 0.5);
            let pieces = split_where(&edge, |p| {
                corridors
                    .iter()
                    .enumerate()
                    .all(|(k, o)| k == ci || polyline_distance(p, &o.points) > o.half_width - 1e-3)
            });
            for p in pieces {
                b.element(ElementClass::Boundary, &p, false);
            }
        }
    }
}

/// Car body reflectances: white paint ≈ 0.65, well below fresh road paint (≈ 0.85).
const CAR_COLORS: [[f32; 3]; 7] = [
    [0.65, 0.65, 0.66],
    [0.06, 0.06, 0.07],
    [0.35, 0.04, 0.04],
    [0.06, 0.12, 0.3],
    [0.42, 0.42, 0.44],
    [0.5, 0.46, 0.36],
    [0.1, 0.22, 0.12],
];

/// A car or van at `center` heading `yaw`, its size and colour drawn from `rng`.
fn car(rng: &mut ChaCha8Rng, center: V2, yaw: f64, motion: Option<Motion>) -> SimBox {
    let van = rng.random_bool(0.15);
    let color = CAR_COLORS[rng.random_range(0..CAR_COLORS.len())];
    SimBox {
        center,
        z0: 0.0,
        size: [
            rng.random_range(4.0..4.9) + if van { 0.6 } else { 0.0 },
            rng.random_range(1.7..1.95),
            if van {
                rng.random_range(2.0..2.5)
            } else {
                rng.random_range(1.4..1.65)
            },
        ],
        yaw,
        color,
        kind: BoxKind::Vehicle,
        motion,
    }
}

/// Parked cars in the parking strips, clear of junctions and crossings.
fn parked_cars(road: &MainRoad, net: &Network, rng: &mut ChaCha8Rng, boxes: &mut Vec<SimBox>) {
    for side in [1.0, -1.0] {
        let mut s = rng.random_range(5.0..20.0);
        while s < road.len - 5.0 {
            if !net.near_junction(s, 6.0) && rng.random_bool(0.6) {
                let (p, t) = point_at(&road.points, &road.s, s);
                let n = V2::new(-t.y, t.x);
                let yaw = t.y.atan2(t.x) + if side > 0.0 { PI } else { 0.0 };
                boxes.push(car(rng, p + n * side * (road.hw - 1.15), yaw, None));
            }
            s += rng.random_range(5.5..12.0);
        }
    }
}

/// Moving traffic: oncoming lanes, a lead car, and the other own-direction lane; `ego` is
/// the ego's lane (in lane widths right of the median) and speed.
fn moving_cars(
    road: &MainRoad,
    (ego_lane, ego_speed): (f64, f64),
    rng: &mut ChaCha8Rng,
    boxes: &mut Vec<SimBox>,
) {
    let (median, lane_w, len) = (road.median, road.lane_w, road.len);
    for k in 0..road.lanes {
        let off = median + (k as f64 + 0.5) * lane_w;
        let (p, s) = road.lane(off);
        let mut s0 = rng.random_range(0.0..30.0);
        while s0 < len + 200.0 {
            let speed = -rng.random_range(6.0..12.0);
            let (c, t) = point_at(&p, &s, s0);
            let motion = Motion {
                path: p.clone(),
                s: s.clone(),
                s0,
                speed,
            };
            boxes.push(car(rng, c, t.y.atan2(t.x) + PI, Some(motion)));
            s0 += rng.random_range(30.0..90.0);
        }
    }
    {
        let (p, s) = road.lane(-median - ego_lane * lane_w);
        let s0 = EGO_START + rng.random_range(14.0..26.0);
        let (c, t) = point_at(&p, &s, s0);
        let motion = Motion {
            path: p.clone(),
            s: s.clone(),
            s0,
            speed: ego_speed,
        };
        if rng.random_bool(0.6) {
            boxes.push(car(rng, c, t.y.atan2(t.x), Some(motion)));
        }
    }
    // The other own-direction lanes (on a plain road, at most one).
    for other in (0..road.lanes).map(|k| k as f64 + 0.5) {
        if other == ego_lane {
            continue;
        }
        let (p, s) = road.lane(-median - other * lane_w);
        let mut s0 = rng.random_range(0.0..40.0);
        while s0 < len {
            let speed = rng.random_range(5.0..12.0);
            let (c, t) = point_at(&p, &s, s0);
            let motion = Motion {
                path: p.clone(),
                s: s.clone(),
                s0,
                speed,
            };
            boxes.push(car(rng, c, t.y.atan2(t.x), Some(motion)));
            s0 += rng.random_range(40.0..100.0);
        }
    }
}

/// Pedestrians on the sidewalks, some walking.
fn pedestrians(road: &MainRoad, rng: &mut ChaCha8Rng, boxes: &mut Vec<SimBox>) {
    for side in [1.0, -1.0] {
        let mut s = rng.random_range(0.0..15.0);
        while s < road.len {
            let off = side * (road.hw + rng.random_range(0.5..(road.sidewalk - 0.4).max(0.6)));
            let (p, sp) = road.lane(off);
            let (c, t) = point_at(&p, &sp, s);
            let walking = rng.random_bool(0.6);
            let speed = rng.random_range(0.8..1.5) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let motion = walking.then(|| Motion {
                path: p.clone(),
                s: sp.clone(),
                s0: s,
                speed,
            });
            boxes.push(SimBox {
                center: c,
                z0: 0.15,
                size: [0.45, 0.55, rng.random_range(1.55..1.9)],
                yaw: t.y.atan2(t.x),
                color: [
                    rng.random_range(0.05..0.7),
                    rng.random_range(0.05..0.6),
                    rng.random_range(0.05..0.6),
                ],
                kind: BoxKind::Pedestrian,
                motion,
            });
            s += rng.random_range(8.0..30.0);
        }
    }
}

/// Buildings beyond the sidewalks of the main road, clear of every corridor.
fn buildings(road: &MainRoad, net: &Network, rng: &mut ChaCha8Rng, boxes: &mut Vec<SimBox>) {
    for side in [1.0, -1.0] {
        let mut s = rng.random_range(0.0..10.0);
        while s < road.len {
            let l: f64 = rng.random_range(10.0..25.0);
            let depth: f64 = rng.random_range(8.0..15.0);
            let setback = road.hw + road.sidewalk + rng.random_range(1.0..6.0) + depth / 2.0;
            let (p, t) = point_at(&road.points, &road.s, s + l / 2.0);
            let n = V2::new(-t.y, t.x);
            let c = p + n * side * setback;
            let corners = [
                c + t * (l / 2.0) + n * (depth / 2.0),
                c + t * (l / 2.0) - n * (depth / 2.0),
                c - t * (l / 2.0) + n * (depth / 2.0),
                c - t * (l / 2.0) - n * (depth / 2.0),
                c,
            ];
            let clear = corners.iter().all(|q| {
                net.corridors
                    .iter()
                    .all(|o| polyline_distance(*q, &o.points) > o.half_width + o.sidewalk + 0.5)
            });
            if clear {
                let tone: f32 = rng.random_range(0.3..0.6);
                let hue = rng.random_range(0..3);
                let color = match hue {
                    0 => [tone, tone * 0.9, tone * 0.75],
                    1 => [tone * 0.75, tone * 0.4, tone * 0.3],
                    _ => [tone * 0.85, tone * 0.85, tone * 0.85],
                };
                boxes.push(SimBox {
                    center: c,
                    z0: 0.0,
                    size: [l, depth, rng.random_range(5.0..18.0)],
                    yaw: t.y.atan2(t.x),
                    color,
                    kind: BoxKind::Building,
                    motion: None,
                });
            }
            s += l + rng.random_range(2.0..12.0);
        }
    }
}

/// The world's colours, drawn from `rng`.
fn palette(rng: &mut ChaCha8Rng) -> Palette {
    let a: f32 = rng.random_range(0.12..0.22);
    let grass_gain: f32 = rng.random_range(0.8..1.2);
    let side_tone: f32 = rng.random_range(0.28..0.36);
    Palette {
        asphalt: [
            a,
            a * rng.random_range(0.97..1.02),
            a * rng.random_range(0.98..1.06),
        ],
        sidewalk: [side_tone, side_tone * 0.97, side_tone * 0.93],
        grass: [0.18 * grass_gain, 0.32 * grass_gain, 0.12 * grass_gain],
        curb: [0.62, 0.62, 0.6],
        sky: [0.62, 0.72, 0.88],
        asphalt_noise: rng.random_range(0.08..0.2),
    }
}

/// The runs of `points` (arc lengths `s`, index-aligned) where `keep(s)` holds, each with the
/// arc length it starts at.
fn runs_where(points: &[V2], s: &[f64], keep: impl Fn(f64) -> bool) -> Vec<(Vec<V2>, f64)> {
    let mut runs = Vec::new();
    let mut run: Vec<V2> = Vec::new();
    let mut start = 0.0;
    for (p, &si) in points.iter().zip(s) {
        if keep(si) {
            if run.is_empty() {
                start = si;
            }
            run.push(*p);
        } else if !run.is_empty() {
            runs.push((std::mem::take(&mut run), start));
        }
    }
    if !run.is_empty() {
        runs.push((run, start));
    }
    runs
}

/// The outline of a splitter island on a side road leaving the junction at `mouth` along
/// `dir`: from `from` metres out, `length` long, tapering from a nose at the junction end to
/// `half` metres either side of the centre line.
fn splitter(mouth: V2, dir: V2, from: f64, length: f64, half: f64) -> Vec<V2> {
    let n = V2::new(-dir.y, dir.x);
    let steps = 8;
    let width = |k: usize| {
        let d = length * k as f64 / steps as f64;
        half * (0.3 + 0.7 * (d / 2.5).min(1.0))
    };
    let along = |k: usize| mouth + dir * (from + length * k as f64 / steps as f64);
    let mut outline: Vec<V2> = (0..=steps).map(|k| along(k) + n * width(k)).collect();
    outline.extend((0..=steps).rev().map(|k| along(k) - n * width(k)));
    outline
}
