//! Worlds from Lanelet2 maps (OSM XML): lane lines, curbs and crossings become map elements,
//! lanelets the road surface, and the ego drives along a chain of successive lanelets.
//!
//! Classes: ways `type=line_thin|line_thick` (any dashed/solid subtype) → divider;
//! `curbstone|road_border` → boundary; crosswalk lanelets bounded by `pedestrian_marking` →
//! ped_crossing (their closed outline); `zebra_marking` lines (drawn along the walking
//! direction) → ped_crossing, the line widened to a 3 m wide closed outline. Road lanelets
//! (every lanelet except `walkway`, and crosswalks bounded by curbs or walls) make the asphalt;
//! everything else is raised paving. Coordinates: node `lat`/`lon`, in ENU at the mean node.

use std::collections::HashMap;
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::Event;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SimError;
use super::geom2::{V2, arc_lengths, densify, offset, point_at};
use super::world::{
    BoxKind, ElementClass, MapElement, Motion, PaintQuad, Palette, RoadWay, SimBox, SurfaceModel,
    World,
};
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
    tags: HashMap<String, String>,
}

/// The parsed file: nodes (lat, lon), ways and lanelet relations.
struct Parsed {
    nodes: HashMap<i64, (f64, f64)>,
    ways: HashMap<i64, Way>,
    lanelets: Vec<Relation>,
}

fn attr(e: &quick_xml::events::BytesStart<'_>, key: &[u8]) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == key)
        .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
}

fn parse(path: &Path) -> Result<Parsed, SimError> {
    let err = |reason: String| SimError::Lanelet {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = Reader::from_str(&text);
    let mut nodes = HashMap::new();
    let mut ways = HashMap::new();
    let mut lanelets = Vec::new();
    let mut cur_way: Option<(i64, Way)> = None;
    let mut cur_rel: Option<Relation> = None;
    loop {
        let ev = reader
            .read_event()
            .map_err(|e| err(format!("XML at byte {}: {e}", reader.buffer_position())))?;
        let (e, empty) = match &ev {
            Event::Start(e) => (e.clone(), false),
            Event::Empty(e) => (e.clone(), true),
            Event::End(e) => {
                match e.name().as_ref() {
                    b"way" => {
                        if let Some((id, w)) = cur_way.take() {
                            ways.insert(id, w);
                        }
                    }
                    b"relation" => {
                        if let Some(r) = cur_rel.take()
                            && r.tags.get("type").map(String::as_str) == Some("lanelet")
                        {
                            lanelets.push(r);
                        }
                    }
                    _ => {}
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let id = || -> Result<i64, SimError> {
            attr(&e, b"id")
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| err("element without a numeric id".into()))
        };
        match e.name().as_ref() {
            b"node" => {
                let lat = attr(&e, b"lat").and_then(|v| v.parse::<f64>().ok());
                let lon = attr(&e, b"lon").and_then(|v| v.parse::<f64>().ok());
                match (lat, lon) {
                    (Some(a), Some(o)) if a.abs() <= 90.0 && o.abs() <= 180.0 => {
                        nodes.insert(id()?, (a, o));
                    }
                    _ => return Err(err(format!("node {} without valid lat/lon", id()?))),
                }
            }
            b"way" => {
                let w = (id()?, Way::default());
                if empty {
                    ways.insert(w.0, w.1);
                } else {
                    cur_way = Some(w);
                }
            }
            b"relation" if !empty => cur_rel = Some(Relation::default()),
            b"nd" => {
                if let (Some((_, w)), Some(r)) = (
                    cur_way.as_mut(),
                    attr(&e, b"ref").and_then(|v| v.parse().ok()),
                ) {
                    w.nodes.push(r);
                }
            }
            b"member" => {
                if let Some(rel) = cur_rel.as_mut() {
                    let r = attr(&e, b"ref").and_then(|v| v.parse().ok());
                    match attr(&e, b"role").as_deref() {
                        Some("left") => rel.left = r,
                        Some("right") => rel.right = r,
                        _ => {}
                    }
                }
            }
            b"tag" => {
                let (Some(k), Some(v)) = (attr(&e, b"k"), attr(&e, b"v")) else {
                    continue;
                };
                if let Some((_, w)) = cur_way.as_mut() {
                    w.tags.insert(k, v);
                } else if let Some(r) = cur_rel.as_mut() {
                    r.tags.insert(k, v);
                }
            }
            _ => {}
        }
    }
    if nodes.is_empty() {
        return Err(err("no nodes".into()));
    }
    Ok(Parsed {
        nodes,
        ways,
        lanelets,
    })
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

/// Loads the Lanelet2 map at `path` as a world; `seed` picks the route, traffic and colours.
pub fn load_world(path: &Path, seed: u64) -> Result<World, SimError> {
    let err = |reason: String| SimError::Lanelet {
        path: path.to_path_buf(),
        reason,
    };
    let parsed = parse(path)?;
    let n = parsed.nodes.len() as f64;
    let (sa, so) = parsed
        .nodes
        .values()
        .fold((0.0, 0.0), |(a, o), (la, lo)| (a + la, o + lo));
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
    let way_pts =
        |w: &Way| -> Vec<V2> { w.nodes.iter().filter_map(|i| xy.get(i).copied()).collect() };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1A2E_1E72);

    let mut elements = Vec::new();
    let mut paint = Vec::new();
    let brightness: f32 = rng.random_range(0.8..0.92);
    let quad = |paint: &mut Vec<PaintQuad>, a: (V2, V2), b: (V2, V2), w: f64| {
        let na = V2::new(-a.1.y, a.1.x) * (w / 2.0);
        let nb = V2::new(-b.1.y, b.1.x) * (w / 2.0);
        paint.push(PaintQuad {
            corners: [a.0 + na, b.0 + nb, b.0 - nb, a.0 - na].map(|p| [p.x, p.y]),
            brightness,
        });
    };
    let paint_line =
        |paint: &mut Vec<PaintQuad>, line: &[V2], width: f64, dash: Option<(f64, f64)>| {
            let s = arc_lengths(line);
            let total = *s.last().unwrap_or(&0.0);
            let mut spans = Vec::new();
            match dash {
                None => spans.push((0.0, total)),
                Some((d, g)) => {
                    let mut a = 0.0;
                    while a < total {
                        spans.push((a, (a + d).min(total)));
                        a += d + g;
                    }
                }
            }
            for (lo, hi) in spans {
                let k = ((hi - lo) / 1.0).ceil().max(1.0) as usize;
                let pts: Vec<(V2, V2)> = (0..=k)
                    .map(|i| point_at(line, &s, lo + (hi - lo) * i as f64 / k as f64))
                    .collect();
                for w in pts.windows(2) {
                    quad(paint, w[0], w[1], width);
                }
            }
        };

    // Ways: dividers and boundaries, with their paint; zebra lines.
    let mut ids: Vec<&i64> = parsed.ways.keys().collect();
    ids.sort();
    for id in ids {
        let w = &parsed.ways[id];
        let pts = way_pts(w);
        if pts.len() < 2 {
            continue;
        }
        let ty = w.tags.get("type").map(String::as_str).unwrap_or("");
        let sub = w.tags.get("subtype").map(String::as_str).unwrap_or("");
        let eid = u32::try_from(*id).unwrap_or(u32::MAX);
        let push = |elements: &mut Vec<MapElement>, class, p: &[V2], closed| {
            elements.push(MapElement {
                id: eid,
                class,
                points: p.iter().map(|q| [q.x, q.y]).collect(),
                closed,
            })
        };
        match ty {
            "line_thin" | "line_thick" => {
                push(&mut elements, ElementClass::Divider, &pts, false);
                let width = if ty == "line_thin" { 0.12 } else { 0.25 };
                let dashed = Some((3.0, 6.0));
                match sub {
                    "dashed" => paint_line(&mut paint, &pts, width, dashed),
                    "solid_solid" | "dashed_solid" | "solid_dashed" => {
                        let (l, r) = match sub {
                            "solid_solid" => (None, None),
                            "dashed_solid" => (dashed, None),
                            _ => (None, dashed),
                        };
                        paint_line(&mut paint, &offset(&pts, 0.1 + width / 2.0), width, l);
                        paint_line(&mut paint, &offset(&pts, -0.1 - width / 2.0), width, r);
                    }
                    _ => paint_line(&mut paint, &pts, width, None),
                }
            }
            "curbstone" | "road_border" => push(&mut elements, ElementClass::Boundary, &pts, false),
            "zebra_marking" => {
                let line = densify(&pts, 0.5);
                let mut outline = offset(&line, 1.5);
                outline.extend(offset(&line, -1.5).into_iter().rev());
                push(&mut elements, ElementClass::PedCrossing, &outline, true);
                // Bars across the walking direction, 0.5 m wide every metre.
                let s = arc_lengths(&line);
                let total = *s.last().unwrap_or(&0.0);
                let mut a = 0.25;
                while a + 0.5 <= total {
                    let (c, t) = point_at(&line, &s, a + 0.25);
                    let nrm = V2::new(-t.y, t.x);
                    quad(&mut paint, (c - nrm * 1.5, nrm), (c + nrm * 1.5, nrm), 0.5);
                    a += 1.0;
                }
            }
            _ => {}
        }
    }

    // Lanelets with aligned bounds.
    let mut lanelets = Vec::new();
    for r in &parsed.lanelets {
        let (Some(l), Some(rr)) = (r.left, r.right) else {
            continue;
        };
        let (Some(wl), Some(wr)) = (parsed.ways.get(&l), parsed.ways.get(&rr)) else {
            continue;
        };
        let (left, mut right) = (way_pts(wl), way_pts(wr));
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
    let mut next_id = 1u32 << 31;
    let mut road_polys = Vec::new();
    for ll in &lanelets {
        let marked =
            ll.bound_types.0 == "pedestrian_marking" && ll.bound_types.1 == "pedestrian_marking";
        if ll.subtype == "crosswalk" && marked {
            let p = ll.polygon();
            elements.push(MapElement {
                id: next_id,
                class: ElementClass::PedCrossing,
                points: p.iter().map(|q| [q.x, q.y]).collect(),
                closed: true,
            });
            next_id += 1;
            // Crossing edges painted as the broken lines of a signalled crossing.
            paint_line(&mut paint, &ll.left, 0.12, Some((0.5, 0.5)));
            paint_line(&mut paint, &ll.right, 0.12, Some((0.5, 0.5)));
        }
        if ll.subtype != "walkway" && (ll.subtype != "crosswalk" || marked) {
            road_polys.push(ll.polygon());
        }
    }

    // The ego's route: the longest chain of road lanelets linked by shared end nodes.
    let drivable: Vec<usize> = (0..lanelets.len())
        .filter(|&i| matches!(lanelets[i].subtype.as_str(), "road" | "highway"))
        .collect();
    let mut starts: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for &i in &drivable {
        let l = &lanelets[i];
        if let (Some(a), Some(b)) = (l.left_ids.first(), l.right_ids.first()) {
            starts.entry((*a, *b)).or_default().push(i);
        }
    }
    let chain_from = |s: usize, rng: &mut ChaCha8Rng| {
        let mut chain = vec![s];
        loop {
            let l = &lanelets[*chain.last().unwrap_or(&s)];
            let key = (
                *l.left_ids.last().unwrap_or(&0),
                *l.right_ids.last().unwrap_or(&0),
            );
            let next: Vec<usize> = starts
                .get(&key)
                .map(|v| v.iter().copied().filter(|i| !chain.contains(i)).collect())
                .unwrap_or_default();
            if next.is_empty() || chain.len() > 500 {
                break;
            }
            chain.push(next[rng.random_range(0..next.len())]);
        }
        chain
    };
    let length = |c: &[usize]| -> f64 {
        c.iter()
            .map(|&i| {
                *arc_lengths(&lanelets[i].centreline())
                    .last()
                    .unwrap_or(&0.0)
            })
            .sum()
    };
    let mut best: Vec<usize> = Vec::new();
    let mut best_len = 0.0;
    for &s in &drivable {
        let c = chain_from(s, &mut rng);
        let l = length(&c);
        if l > best_len {
            best_len = l;
            best = c;
        }
    }
    if best.is_empty() {
        return Err(err("no road lanelets to drive along".into()));
    }
    let mut route: Vec<V2> = Vec::new();
    for &i in &best {
        for p in lanelets[i].centreline() {
            if route.last().is_none_or(|q: &V2| (q - p).norm() > 0.05) {
                route.push(p);
            }
        }
    }
    let route = densify(&route, 1.0);

    // Roads for osm.osm: the route, and every other drivable lanelet chain as a residential way.
    let mut roads = vec![RoadWay {
        id: 1,
        highway: "secondary".into(),
        name: "Lanelet route".into(),
        points: route.clone(),
    }];
    let mut used: Vec<bool> = vec![false; lanelets.len()];
    for &i in &best {
        used[i] = true;
    }
    for &s in &drivable {
        if used[s] {
            continue;
        }
        let c: Vec<usize> = chain_from(s, &mut rng)
            .into_iter()
            .filter(|&i| !used[i])
            .collect();
        let mut pts = Vec::new();
        for &i in &c {
            used[i] = true;
            pts.extend(lanelets[i].centreline());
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

    // Traffic: a lead car on the route, parked cars on other drivable lanelets.
    let ego_speed: f64 = rng.random_range(5.0..9.0);
    let ego_s0 = 5.0;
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
    let rs = arc_lengths(&route);
    if rng.random_bool(0.7) {
        let s0 = ego_s0 + rng.random_range(14.0..25.0);
        let (c, t) = point_at(&route, &rs, s0);
        let m = Motion {
            path: route.clone(),
            s: rs.clone(),
            s0,
            speed: ego_speed,
        };
        boxes.push(car(&mut rng, c, t.y.atan2(t.x), Some(m)));
    }
    for &i in &drivable {
        if best.contains(&i) || !rng.random_bool(0.3) {
            continue;
        }
        let c = lanelets[i].centreline();
        let s = arc_lengths(&c);
        let (p, t) = point_at(
            &c,
            &s,
            s.last().unwrap_or(&0.0) * rng.random_range(0.2..0.8),
        );
        if super::geom2::polyline_distance(p, &route) > 3.5 {
            boxes.push(car(&mut rng, p, t.y.atan2(t.x), None));
        }
    }

    let a: f32 = rng.random_range(0.12..0.2);
    let palette = Palette {
        asphalt: [a, a, a * 1.03],
        sidewalk: [0.32, 0.31, 0.3],
        grass: [0.2, 0.33, 0.13],
        curb: [0.62, 0.62, 0.6],
        sky: [0.62, 0.72, 0.88],
        asphalt_noise: rng.random_range(0.08..0.18),
    };
    Ok(World::new(
        "lanelet2",
        seed,
        origin,
        elements,
        SurfaceModel::Polygons(road_polys),
        paint,
        boxes,
        roads,
        route,
        ego_s0,
        ego_speed,
        palette,
    ))
}
