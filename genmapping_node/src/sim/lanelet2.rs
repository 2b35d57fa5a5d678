//! Worlds from Lanelet2 maps (OSM XML): lane lines, curbs and crossings become map elements,
//! lanelets the road surface, and the ego drives along a chain of successive lanelets.
//!
//! Classes: ways `type=line_thin|line_thick` (any dashed/solid subtype) → divider;
//! `curbstone|road_border` → boundary; crosswalk lanelets bounded by `pedestrian_marking` and
//! zebra crossings (lanelets bounded by two `zebra_marking` lines, which run along the walking
//! direction) → ped_crossing, their closed outline.
//!
//! Paint follows the map: lines 0.12 m (`line_thin`) or 0.25 m (`line_thick`) wide, or their
//! `width` tag; dashed where the subtype says so, with the dashes where the map's nodes
//! tagged `start`/`end` put them and 3 m dashes with 3 m gaps elsewhere; double lines per side;
//! zebra stripes from bound to bound; broken broad lines along `pedestrian_marking` bounds.
//!
//! Surfaces: asphalt (dark) on road lanelets (every lanelet except `walkway`, and crosswalks
//! bounded by curbs or walls), on parking and exit areas and beside every lane line; grass on
//! vegetation areas; raised paving everywhere else. Coordinates: node `lat`/`lon`, in ENU at
//! the mean node.

use std::collections::HashMap;
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::Event;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SimError;
use super::world::{
    BoxKind, MapElement, Motion, PaintQuad, Palette, RoadWay, SimBox, SurfaceModel, World,
};
use crate::classes::ElementClass;
use crate::geometry::polyline::{V2, arc_lengths, densify, offset, point_at};
use crate::osm::LatLon;
use crate::osm::geodesy::EnuFrame;

#[derive(Default)]
struct Way {
    nodes: Vec<i64>,
    tags: HashMap<String, String>,
}

#[derive(Default)]
struct Relation {
    left: Option<i64>,
    right: Option<i64>,
    /// Outer ways of a multipolygon area.
    outer: Vec<i64>,
    tags: HashMap<String, String>,
}

/// Where a dash of a dashed line begins or ends (Lanelet2 tags such points `type=start|end`,
/// or `begin|end` in its documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DashMark {
    Start,
    End,
}

/// The parsed file: nodes (lat, lon), ways, lanelet relations and multipolygon areas.
#[derive(Default)]
struct Parsed {
    nodes: HashMap<i64, (f64, f64)>,
    dash_marks: HashMap<i64, DashMark>,
    ways: HashMap<i64, Way>,
    lanelets: Vec<Relation>,
    areas: Vec<Relation>,
}

fn attr(e: &quick_xml::events::BytesStart<'_>, key: &[u8]) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == key)
        .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
}

fn parse(path: &Path) -> Result<Parsed, SimError> {
    let err = lanelet_err(path);
    let text = crate::files::read_text(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = Reader::from_str(&text);
    let mut state = ParseState::default();
    loop {
        let ev = reader
            .read_event()
            .map_err(|e| err(format!("XML at byte {}: {e}", reader.buffer_position())))?;
        match &ev {
            Event::Start(e) => state.open(e, false, &err)?,
            Event::Empty(e) => state.open(e, true, &err)?,
            Event::End(e) => state.close(e.name().as_ref()),
            Event::Eof => break,
            _ => {}
        }
    }
    if state.parsed.nodes.is_empty() {
        return Err(err("no nodes".into()));
    }
    Ok(state.parsed)
}

/// A [`SimError::Lanelet`] about the map in `path`.
fn lanelet_err(path: &Path) -> impl Fn(String) -> SimError + '_ {
    move |reason| SimError::Lanelet {
        path: path.to_path_buf(),
        reason,
    }
}

/// What has been read so far, and the element whose children are being read.
#[derive(Default)]
struct ParseState {
    parsed: Parsed,
    cur_node: Option<i64>,
    cur_way: Option<(i64, Way)>,
    cur_rel: Option<Relation>,
}

impl ParseState {
    /// Files the element that `name` closes.
    fn close(&mut self, name: &[u8]) {
        match name {
            b"way" => {
                if let Some((id, w)) = self.cur_way.take() {
                    self.parsed.ways.insert(id, w);
                }
            }
            b"node" => self.cur_node = None,
            b"relation" => {
                if let Some(r) = self.cur_rel.take() {
                    match r.tags.get("type").map(String::as_str) {
                        Some("lanelet") => self.parsed.lanelets.push(r),
                        Some("multipolygon") => self.parsed.areas.push(r),
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }

    /// Reads an opening (or, with `empty`, self-closing) element.
    fn open(
        &mut self,
        e: &quick_xml::events::BytesStart<'_>,
        empty: bool,
        err: &impl Fn(String) -> SimError,
    ) -> Result<(), SimError> {
        let id = || -> Result<i64, SimError> {
            attr(e, b"id")
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| err("element without a numeric id".into()))
        };
        match e.name().as_ref() {
            b"node" => {
                let lat = attr(e, b"lat").and_then(|v| v.parse::<f64>().ok());
                let lon = attr(e, b"lon").and_then(|v| v.parse::<f64>().ok());
                match (lat, lon) {
                    (Some(a), Some(o)) if a.abs() <= 90.0 && o.abs() <= 180.0 => {
                        let nid = id()?;
                        self.parsed.nodes.insert(nid, (a, o));
                        if !empty {
                            self.cur_node = Some(nid);
                        }
                    }
                    _ => return Err(err(format!("node {} without valid lat/lon", id()?))),
                }
            }
            b"way" => {
                let w = (id()?, Way::default());
                if empty {
                    self.parsed.ways.insert(w.0, w.1);
                } else {
                    self.cur_way = Some(w);
                }
            }
            b"relation" if !empty => self.cur_rel = Some(Relation::default()),
            b"nd" => {
                if let (Some((_, w)), Some(r)) = (
                    self.cur_way.as_mut(),
                    attr(e, b"ref").and_then(|v| v.parse().ok()),
                ) {
                    w.nodes.push(r);
                }
            }
            b"member" => {
                if let Some(rel) = self.cur_rel.as_mut() {
                    let r = attr(e, b"ref").and_then(|v| v.parse().ok());
                    match attr(e, b"role").as_deref() {
                        Some("left") => rel.left = r,
                        Some("right") => rel.right = r,
                        Some("outer") => rel.outer.extend(r),
                        _ => {}
                    }
                }
            }
            b"tag" => self.tag(e),
            _ => {}
        }
        Ok(())
    }

    /// Files a `tag` on the open way, relation or (dash marks only) node.
    fn tag(&mut self, e: &quick_xml::events::BytesStart<'_>) {
        let (Some(k), Some(v)) = (attr(e, b"k"), attr(e, b"v")) else {
            return;
        };
        if let Some((_, w)) = self.cur_way.as_mut() {
            w.tags.insert(k, v);
        } else if let Some(r) = self.cur_rel.as_mut() {
            r.tags.insert(k, v);
        } else if let Some(n) = self.cur_node
            && k == "type"
        {
            match v.as_str() {
                "start" | "begin" => {
                    self.parsed.dash_marks.insert(n, DashMark::Start);
                }
                "end" => {
                    self.parsed.dash_marks.insert(n, DashMark::End);
                }
                _ => {}
            }
        }
    }
}

/// A lanelet with resolved, direction-aligned bounds.
struct Lanelet {
    left: Vec<V2>,
    right: Vec<V2>,
    left_ids: Vec<i64>,
    right_ids: Vec<i64>,
    subtype: String,
    bound_types: (String, String),
}

impl Lanelet {
    fn polygon(&self) -> Vec<V2> {
        let mut p = self.left.clone();
        p.extend(self.right.iter().rev());
        p
    }

    /// A zebra crossing: Lanelet2 bounds the pedestrians' lanelet by `zebra_marking` lines.
    fn is_zebra(&self) -> bool {
        self.bound_types.0 == "zebra_marking" && self.bound_types.1 == "zebra_marking"
    }

    /// Centreline: the mean of both bounds resampled at equal fractions of their length.
    fn centreline(&self) -> Vec<V2> {
        let (sl, sr) = (arc_lengths(&self.left), arc_lengths(&self.right));
        let (ll, lr) = (*sl.last().unwrap_or(&0.0), *sr.last().unwrap_or(&0.0));
        let n = (ll.max(lr) / 1.0).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| {
                let f = k as f64 / n as f64;
                (point_at(&self.left, &sl, f * ll).0 + point_at(&self.right, &sr, f * lr).0) / 2.0
            })
            .collect()
    }
}

/// Dash and gap of dashed lines whose dashes the map does not place: the medians of the
/// dashes the Karlsruhe map does place (2.9 m dashes, 3.0 m gaps on narrow lines).
const DEFAULT_DASH: (f64, f64) = (3.0, 3.0);

/// Painted intervals (arc length from, to) of a line `total` metres long: all of it when
/// `dash` is `None`, else (dash, gap) repeated from the start.
fn pattern_spans(total: f64, dash: Option<(f64, f64)>) -> Vec<(f64, f64)> {
    match dash {
        None => vec![(0.0, total)],
        Some((d, g)) => {
            let mut spans = Vec::new();
            let mut a = 0.0;
            while a < total && d + g > 0.0 {
                spans.push((a, (a + d).min(total)));
                a += d + g;
            }
            spans
        }
    }
}

/// The dashes of `w` as its map places them (nodes tagged as a dash start or end), if any:
/// an end before any start closes a dash begun before the way, a start never closed runs to
/// its end.
fn marked_spans(
    w: &Way,
    xy: &HashMap<i64, V2>,
    marks: &HashMap<i64, DashMark>,
) -> Option<Vec<(f64, f64)>> {
    let nodes: Vec<(i64, V2)> = w
        .nodes
        .iter()
        .filter_map(|i| xy.get(i).map(|p| (*i, *p)))
        .collect();
    let pts: Vec<V2> = nodes.iter().map(|n| n.1).collect();
    let s = arc_lengths(&pts);
    let mut spans = Vec::new();
    let mut open: Option<f64> = None;
    let mut any = false;
    for (k, (id, _)) in nodes.iter().enumerate() {
        match marks.get(id) {
            Some(DashMark::Start) => {
                open = open.or(Some(s[k]));
                any = true;
            }
            Some(DashMark::End) => {
                match open.take() {
                    Some(a) => spans.push((a, s[k])),
                    None if !any => spans.push((0.0, s[k])),
                    None => {}
                }
                any = true;
            }
            None => {}
        }
    }
    if let (Some(a), Some(&end)) = (open, s.last()) {
        spans.push((a, end));
    }
    any.then_some(spans)
}

/// The node ids of a multipolygon's outer ring, its outer ways joined end to end (reversed
/// where needed); ways that do not connect are left out.
fn outer_ring(outer: &[i64], ways: &HashMap<i64, Way>) -> Vec<i64> {
    let mut rest: Vec<Vec<i64>> = outer
        .iter()
        .filter_map(|id| ways.get(id))
        .map(|w| w.nodes.clone())
        .filter(|n| !n.is_empty())
        .collect();
    if rest.is_empty() {
        return Vec::new();
    }
    let mut ring = rest.remove(0);
    while let Some(k) = rest
        .iter()
        .position(|w| w.first() == ring.last() || w.last() == ring.last())
    {
        let mut w = rest.remove(k);
        if w.first() != ring.last() {
            w.reverse();
        }
        ring.extend(w.into_iter().skip(1));
    }
    ring
}

/// Loads the Lanelet2 map at `path` as a world; `seed` picks the route, traffic and colours.
pub fn load_world(path: &Path, seed: u64) -> Result<World, SimError> {
    let err = lanelet_err(path);
    let parsed = parse(path)?;
    let n = parsed.nodes.len() as f64;
    // Summed in id order: floating-point addition depends on the order, and a hash map's
    // differs from one load to the next, which moved the origin (and every coordinate the
    // renders and labels derive from it) in its last bits from run to run.
    let mut nodes: Vec<_> = parsed.nodes.iter().collect();
    nodes.sort_unstable_by_key(|(id, _)| **id);
    let (sa, so) = nodes
        .iter()
        .fold((0.0, 0.0), |(a, o), (_, (la, lo))| (a + la, o + lo));
    let origin = LatLon::new(sa / n, so / n);
    let enu = EnuFrame::at(origin);
    let xy: HashMap<i64, V2> = parsed
        .nodes
        .iter()
        .map(|(id, (la, lo))| {
            let p = enu.to_enu(LatLon::new(*la, *lo));
            (*id, V2::new(p.x, p.y))
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1A2E_1E72);

    let mut map = MapBuild {
        parsed: &parsed,
        xy: &xy,
        elements: Vec::new(),
        paint: Painter {
            quads: Vec::new(),
            brightness: rng.random_range(0.8..0.92),
        },
        road_polys: Vec::new(),
        grass_polys: Vec::new(),
    };
    map.ways();
    let lanelets = map.lanelets();
    map.crossings(&lanelets);
    map.areas();

    let chains = Chains::new(&lanelets);
    let (best, route) = chains
        .route(&mut rng)
        .ok_or_else(|| err("no road lanelets to drive along".into()))?;
    let roads = chains.roads(&best, &route, &mut rng);

    // Traffic: a lead car on the route, parked cars on other drivable lanelets.
    let ego_speed: f64 = rng.random_range(5.0..9.0);
    let ego_s0 = 5.0;
    let boxes = traffic(&chains, &best, &route, (ego_s0, ego_speed), &mut rng);
    let palette = palette(&mut rng);
    Ok(World::new(
        "lanelet2",
        seed,
        origin,
        map.elements,
        SurfaceModel::Polygons {
            road: map.road_polys,
            grass: map.grass_polys,
        },
        map.paint.quads,
        boxes,
        roads,
        route,
        ego_s0,
        ego_speed,
        palette,
    ))
}

/// The points of the nodes `ids` that the map has.
fn points_of(ids: &[i64], xy: &HashMap<i64, V2>) -> Vec<V2> {
    ids.iter().filter_map(|i| xy.get(i).copied()).collect()
}

/// Paint quads being laid, all of one brightness.
struct Painter {
    quads: Vec<PaintQuad>,
    brightness: f32,
}

impl Painter {
    /// A quad `w` wide from `a` to `b`, each a point and its unit tangent.
    fn quad(&mut self, a: (V2, V2), b: (V2, V2), w: f64) {
        let na = V2::new(-a.1.y, a.1.x) * (w / 2.0);
        let nb = V2::new(-b.1.y, b.1.x) * (w / 2.0);
        self.quads.push(PaintQuad {
            corners: [a.0 + na, b.0 + nb, b.0 - nb, a.0 - na].map(|p| [p.x, p.y]),
            brightness: self.brightness,
        });
    }

    /// Paint along `line` over the arc-length intervals `spans`.
    fn spans(&mut self, line: &[V2], width: f64, spans: &[(f64, f64)]) {
        // In pieces of ≤ 1 m so that curved lines stay within their width.
        let s = arc_lengths(line);
        for &(lo, hi) in spans {
            if hi - lo < 1e-3 {
                continue;
            }
            let k = ((hi - lo) / 1.0).ceil().max(1.0) as usize;
            let pts: Vec<(V2, V2)> = (0..=k)
                .map(|i| point_at(line, &s, lo + (hi - lo) * i as f64 / k as f64))
                .collect();
            for w in pts.windows(2) {
                self.quad(w[0], w[1], width);
            }
        }
    }

    /// Paint along the whole of `line`, solid or with the `dash` pattern.
    fn line(&mut self, line: &[V2], width: f64, dash: Option<(f64, f64)>) {
        let total = *arc_lengths(line).last().unwrap_or(&0.0);
        self.spans(line, width, &pattern_spans(total, dash));
    }
}

/// The map elements, paint and surfaces of a world being built from a parsed map.
struct MapBuild<'a> {
    parsed: &'a Parsed,
    xy: &'a HashMap<i64, V2>,
    elements: Vec<MapElement>,
    paint: Painter,
    road_polys: Vec<Vec<V2>>,
    grass_polys: Vec<Vec<V2>>,
}

impl MapBuild<'_> {
    /// Ways: dividers and boundaries, with their paint and the asphalt around lane lines.
    fn ways(&mut self) {
        let bound_ways: std::collections::HashSet<i64> = self
            .parsed
            .lanelets
            .iter()
            .flat_map(|r| [r.left, r.right])
            .flatten()
            .collect();
        let mut ids: Vec<&i64> = self.parsed.ways.keys().collect();
        ids.sort();
        // Element ids are way ids; ids that do not fit below 2^30 (this map has 64-bit ones) get
        // the next free id from 2^30 on, in id order, so ids stay unique and stable.
        let mut big_id = 1u32 << 30;
        for id in ids {
            let w = &self.parsed.ways[id];
            let pts = points_of(&w.nodes, self.xy);
            if pts.len() < 2 {
                continue;
            }
            let ty = w.tags.get("type").map(String::as_str).unwrap_or("");
            let eid = match u32::try_from(*id) {
                Ok(v) if v < 1 << 30 => v,
                _ => {
                    big_id += 1;
                    big_id - 1
                }
            };
            let class = match ty {
                "line_thin" | "line_thick" => ElementClass::Divider,
                "curbstone" | "road_border" => ElementClass::Boundary,
                _ => continue,
            };
            self.elements.push(MapElement {
                id: eid,
                class,
                points: pts.iter().map(|q| [q.x, q.y]).collect(),
                closed: false,
            });
            if class == ElementClass::Divider {
                self.lane_line(w, &pts, bound_ways.contains(id));
            }
        }
    }

    /// A lane line's paint, and asphalt under and beside it; `bound`: it bounds a lanelet.
    fn lane_line(&mut self, w: &Way, pts: &[V2], bound: bool) {
        let ty = w.tags.get("type").map(String::as_str).unwrap_or("");
        let sub = w.tags.get("subtype").map(String::as_str).unwrap_or("");
        // Asphalt under and beside every lane line: a line on the outer bound of the mapped
        // lanelets (the neighbouring lane or parking strip is not mapped) or on no lanelet at
        // all is still paint on a road, not on paving. Half a lane of asphalt each side of a
        // line that bounds no lanelet, 0.3 m for lanelet bounds (more could cover a curb
        // beside an edge line).
        let margin = if bound { 0.3 } else { 1.5 };
        let piece = densify(pts, 2.0);
        let (l, r) = (offset(&piece, margin), offset(&piece, -margin));
        for k in 0..piece.len() - 1 {
            self.road_polys.push(vec![l[k], l[k + 1], r[k + 1], r[k]]);
        }
        // Narrow and broad lines (German practice: 0.12 m and 0.25 m); a map `width` tag
        // wins.
        let width = w
            .tags
            .get("width")
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| (0.05..=0.6).contains(v))
            .unwrap_or(if ty == "line_thin" { 0.12 } else { 0.25 });
        let dashed = Some(DEFAULT_DASH);
        match sub {
            "dashed" => match marked_spans(w, self.xy, &self.parsed.dash_marks) {
                // The map places the dashes itself on some lines.
                Some(spans) => self.paint.spans(pts, width, &spans),
                None => self.paint.line(pts, width, dashed),
            },
            "solid_solid" | "dashed_solid" | "solid_dashed" => {
                // Lanelet2: `dashed_solid` is dashed on the right and solid on the
                // left of the line's direction; `solid_dashed` the other way round.
                let (l, r) = match sub {
                    "solid_solid" => (None, None),
                    "dashed_solid" => (None, dashed),
                    _ => (dashed, None),
                };
                self.paint.line(&offset(pts, 0.1 + width / 2.0), width, l);
                self.paint.line(&offset(pts, -0.1 - width / 2.0), width, r);
            }
            _ => self.paint.line(pts, width, None),
        }
    }

    /// Lanelets with aligned bounds.
    fn lanelets(&self) -> Vec<Lanelet> {
        let mut lanelets = Vec::new();
        for r in &self.parsed.lanelets {
            let (Some(l), Some(rr)) = (r.left, r.right) else {
                continue;
            };
            let (Some(wl), Some(wr)) = (self.parsed.ways.get(&l), self.parsed.ways.get(&rr)) else {
                continue;
            };
            let (left, mut right) = (points_of(&wl.nodes, self.xy), points_of(&wr.nodes, self.xy));
            let mut right_ids = wr.nodes.clone();
            if left.len() < 2 || right.len() < 2 {
                continue;
            }
            let (l0, l1) = (left[0], left[left.len() - 1]);
            let (r0, r1) = (right[0], right[right.len() - 1]);
            if (l0 - r0).norm() + (l1 - r1).norm() > (l0 - r1).norm() + (l1 - r0).norm() {
                right.reverse();
                right_ids.reverse();
            }
            let ty = |w: &Way| w.tags.get("type").cloned().unwrap_or_default();
            lanelets.push(Lanelet {
                left,
                right,
                left_ids: wl.nodes.clone(),
                right_ids,
                subtype: r.tags.get("subtype").cloned().unwrap_or_default(),
                bound_types: (ty(wl), ty(wr)),
            });
        }
        lanelets
    }

    /// Crossings (elements and paint) and the road surface of the lanelets.
    fn crossings(&mut self, lanelets: &[Lanelet]) {
        let mut next_id = 1u32 << 31;
        for ll in lanelets {
            let bounds = (ll.bound_types.0.as_str(), ll.bound_types.1.as_str());
            let marked = bounds == ("pedestrian_marking", "pedestrian_marking");
            let zebra = ll.is_zebra();
            if (ll.subtype == "crosswalk" && marked) || zebra {
                let p = ll.polygon();
                self.elements.push(MapElement {
                    id: next_id,
                    class: ElementClass::PedCrossing,
                    points: p.iter().map(|q| [q.x, q.y]).collect(),
                    closed: true,
                });
                next_id += 1;
            }
            if zebra {
                self.zebra_stripes(ll);
            } else if ll.subtype == "crosswalk" && marked {
                // The edges of a signalled crossing: broken broad lines.
                self.paint.line(&ll.left, 0.25, Some((0.5, 0.2)));
                self.paint.line(&ll.right, 0.25, Some((0.5, 0.2)));
            }
            if ll.subtype != "walkway" && (ll.subtype != "crosswalk" || marked) {
                self.road_polys.push(ll.polygon());
            }
        }
    }

    /// The stripes of zebra crossing `ll`.
    fn zebra_stripes(&mut self, ll: &Lanelet) {
        // The bounds run along the walking direction and are the ends of the stripes:
        // 0.5 m stripes with 0.5 m gaps from one bound to the other, 0.25 m clear of
        // the curbs at both ends.
        let (sl, sr) = (arc_lengths(&ll.left), arc_lengths(&ll.right));
        let (ll_, lr_) = (*sl.last().unwrap_or(&0.0), *sr.last().unwrap_or(&0.0));
        let len = (ll_ + lr_) / 2.0;
        let (stripe, gap, margin) = (0.5, 0.5, 0.25);
        let count = ((len - 2.0 * margin + gap) / (stripe + gap))
            .floor()
            .max(0.0) as usize;
        let start = (len - (count as f64 * (stripe + gap) - gap)) / 2.0;
        for k in 0..count {
            let (f0, f1) = (
                (start + k as f64 * (stripe + gap)) / len,
                (start + k as f64 * (stripe + gap) + stripe) / len,
            );
            let a = point_at(&ll.left, &sl, f0 * ll_).0;
            let b = point_at(&ll.left, &sl, f1 * ll_).0;
            let c = point_at(&ll.right, &sr, f1 * lr_).0;
            let d = point_at(&ll.right, &sr, f0 * lr_).0;
            self.paint.quads.push(PaintQuad {
                corners: [a, b, c, d].map(|p| [p.x, p.y]),
                brightness: self.paint.brightness,
            });
        }
    }

    /// Areas: parking lots and exits are asphalt too, vegetation is grass; the rest
    /// (walkways, traffic islands, keep-out areas, buildings) stays raised paving.
    fn areas(&mut self) {
        for a in &self.parsed.areas {
            let ring = outer_ring(&a.outer, &self.parsed.ways);
            let poly = points_of(&ring, self.xy);
            if poly.len() < 3 {
                continue;
            }
            match a.tags.get("subtype").map(String::as_str) {
                Some("parking" | "exit" | "freespace") => self.road_polys.push(poly),
                Some("vegetation") => self.grass_polys.push(poly),
                _ => {}
            }
        }
    }
}

/// The drivable lanelets and how they chain by shared end nodes.
struct Chains<'a> {
    lanelets: &'a [Lanelet],
    /// Road lanelets, in map order; zebra crossings are `road` lanelets for pedestrians, not
    /// a way for the ego.
    drivable: Vec<usize>,
    /// Drivable lanelets by their first (left, right) bound nodes.
    starts: HashMap<(i64, i64), Vec<usize>>,
}

impl<'a> Chains<'a> {
    /// Indexes the drivable ones of `lanelets`.
    fn new(lanelets: &'a [Lanelet]) -> Self {
        let drivable: Vec<usize> = (0..lanelets.len())
            .filter(|&i| {
                matches!(lanelets[i].subtype.as_str(), "road" | "highway")
                    && !lanelets[i].is_zebra()
            })
            .collect();
        let mut starts: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for &i in &drivable {
            let l = &lanelets[i];
            if let (Some(a), Some(b)) = (l.left_ids.first(), l.right_ids.first()) {
                starts.entry((*a, *b)).or_default().push(i);
            }
        }
        Self {
            lanelets,
            drivable,
            starts,
        }
    }

    /// A chain of successive lanelets from `s`, a random successor at every fork.
    fn chain_from(&self, s: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
        let mut chain = vec![s];
        loop {
            let l = &self.lanelets[*chain.last().unwrap_or(&s)];
            let key = (
                *l.left_ids.last().unwrap_or(&0),
                *l.right_ids.last().unwrap_or(&0),
            );
            let next: Vec<usize> = self
                .starts
                .get(&key)
                .map(|v| v.iter().copied().filter(|i| !chain.contains(i)).collect())
                .unwrap_or_default();
            if next.is_empty() || chain.len() > 500 {
                break;
            }
            chain.push(next[rng.random_range(0..next.len())]);
        }
        chain
    }

    /// The ego's route: the longest chain, as lanelet indices and as a densified
    /// centreline; `None` without road lanelets.
    fn route(&self, rng: &mut ChaCha8Rng) -> Option<(Vec<usize>, Vec<V2>)> {
        let length = |c: &[usize]| -> f64 {
            c.iter()
                .map(|&i| {
                    *arc_lengths(&self.lanelets[i].centreline())
                        .last()
                        .unwrap_or(&0.0)
                })
                .sum()
        };
        let mut best: Vec<usize> = Vec::new();
        let mut best_len = 0.0;
        for &s in &self.drivable {
            let c = self.chain_from(s, rng);
            let l = length(&c);
            if l > best_len {
                best_len = l;
                best = c;
            }
        }
        if best.is_empty() {
            return None;
        }
        let mut route: Vec<V2> = Vec::new();
        for &i in &best {
            for p in self.lanelets[i].centreline() {
                if route.last().is_none_or(|q: &V2| (q - p).norm() > 0.05) {
                    route.push(p);
                }
            }
        }
        Some((best, densify(&route, 1.0)))
    }

    /// Roads for osm.osm: the route, and every other drivable lanelet chain as a residential
    /// way.
    fn roads(&self, best: &[usize], route: &[V2], rng: &mut ChaCha8Rng) -> Vec<RoadWay> {
        let mut roads = vec![RoadWay {
            id: 1,
            highway: "secondary".into(),
            name: "Lanelet route".into(),
            points: route.to_vec(),
        }];
        let mut used: Vec<bool> = vec![false; self.lanelets.len()];
        for &i in best {
            used[i] = true;
        }
        for &s in &self.drivable {
            if used[s] {
                continue;
            }
            let c: Vec<usize> = self
                .chain_from(s, rng)
                .into_iter()
                .filter(|&i| !used[i])
                .collect();
            let mut pts = Vec::new();
            for &i in &c {
                used[i] = true;
                pts.extend(self.lanelets[i].centreline());
            }
            if pts.len() >= 2 {
                let id = roads.len() as u32 + 1;
                roads.push(RoadWay {
                    id,
                    highway: "residential".into(),
                    name: format!("Lanelet chain {id}"),
                    points: pts,
                });
            }
        }
        roads
    }
}

/// A lead car on the route (with the ego's `(s0, speed)`), parked cars on other drivable
/// lanelets.
fn traffic(
    chains: &Chains<'_>,
    best: &[usize],
    route: &[V2],
    (ego_s0, ego_speed): (f64, f64),
    rng: &mut ChaCha8Rng,
) -> Vec<SimBox> {
    let mut boxes = Vec::new();
    let car = |rng: &mut ChaCha8Rng, c: V2, yaw: f64, motion: Option<Motion>| SimBox {
        center: c,
        z0: 0.0,
        size: [
            rng.random_range(4.0..4.8),
            rng.random_range(1.7..1.9),
            rng.random_range(1.4..1.6),
        ],
        yaw,
        color: [
            rng.random_range(0.05..0.8),
            rng.random_range(0.05..0.8),
            rng.random_range(0.05..0.8),
        ],
        kind: BoxKind::Vehicle,
        motion,
    };
    let rs = arc_lengths(route);
    if rng.random_bool(0.7) {
        let s0 = ego_s0 + rng.random_range(14.0..25.0);
        let (c, t) = point_at(route, &rs, s0);
        let m = Motion {
            path: route.to_vec(),
            s: rs.clone(),
            s0,
            speed: ego_speed,
        };
        boxes.push(car(rng, c, t.y.atan2(t.x), Some(m)));
    }
    for &i in &chains.drivable {
        if best.contains(&i) || !rng.random_bool(0.3) {
            continue;
        }
        let c = chains.lanelets[i].centreline();
        let s = arc_lengths(&c);
        let (p, t) = point_at(
            &c,
            &s,
            s.last().unwrap_or(&0.0) * rng.random_range(0.2..0.8),
        );
        if crate::geometry::polyline::polyline_distance(p, route) > 3.5 {
            boxes.push(car(rng, p, t.y.atan2(t.x), None));
        }
    }
    boxes
}

/// The world's colours, drawn from `rng`.
fn palette(rng: &mut ChaCha8Rng) -> Palette {
    // Albedos: asphalt dark (0.08–0.14), concrete paving lighter but far below paint (0.8–0.92).
    let a: f32 = rng.random_range(0.08..0.14);
    let side: f32 = rng.random_range(0.22..0.28);
    Palette {
        asphalt: [a, a, a * 1.03],
        sidewalk: [side, side * 0.97, side * 0.94],
        grass: [0.2, 0.33, 0.13],
        curb: [0.62, 0.62, 0.6],
        sky: [0.62, 0.72, 0.88],
        asphalt_noise: rng.random_range(0.08..0.18),
    }
}
