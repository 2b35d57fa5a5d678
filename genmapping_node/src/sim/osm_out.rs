//! The world's roads as an OSM XML extract with realistic map error: the whole map shifted by
//! up to a few metres, a little per-node noise, and side roads occasionally missing.

use std::fmt::Write as _;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::World;
use crate::osm::geodesy::EnuFrame;

/// How wrong the written OSM map is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OsmErrorModel {
    /// Largest offset of the whole map, metres (uniform direction and magnitude up to this).
    pub max_offset_m: f64,
    /// Standard deviation of independent per-node noise, metres.
    pub node_noise_m: f64,
    /// Probability that a road other than the first (the ego's) is missing.
    pub missing_prob: f64,
}

impl Default for OsmErrorModel {
    /// Up to 3 m offset, 0.3 m node noise, 15 % of side roads missing.
    fn default() -> Self {
        Self {
            max_offset_m: 3.0,
            node_noise_m: 0.3,
            missing_prob: 0.15,
        }
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// The roads of `world` as OSM XML (nodes with lat/lon, ways with `highway` and `name`).
pub fn write_osm_xml(world: &World, seed: u64, errors: &OsmErrorModel) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05A0_0A5E);
    let frame = EnuFrame::at(world.geo_origin);
    let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let mag: f64 = rng.random_range(0.0..=errors.max_offset_m.max(0.0));
    let shift = (ang.cos() * mag, ang.sin() * mag);
    let mut nodes = String::new();
    let mut ways = String::new();
    let mut next_node: i64 = 1;
    for (i, road) in world.roads.iter().enumerate() {
        if i > 0 && rng.random_bool(errors.missing_prob.clamp(0.0, 1.0)) {
            continue;
        }
        // Mapped roads carry a node every few metres, not every metre.
        let step = (road.points.len() / 60).max(5);
        let mut idx: Vec<usize> = (0..road.points.len()).step_by(step).collect();
        if idx.last() != Some(&(road.points.len() - 1)) {
            idx.push(road.points.len() - 1);
        }
        let mut refs = Vec::new();
        for k in idx {
            let p = road.points[k];
            let g = |rng: &mut ChaCha8Rng| {
                // Box–Muller: a normal deviate from two uniforms.
                let u1: f64 = rng.random_range(1e-12..1.0);
                let u2: f64 = rng.random_range(0.0..1.0);
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * errors.node_noise_m
            };
            let e = p.x + shift.0 + g(&mut rng);
            let n = p.y + shift.1 + g(&mut rng);
            let (lat, lon, _) = frame.to_geodetic(&Vector3::new(e, n, 0.0));
            let _ = writeln!(
                nodes,
                "  <node id=\"{next_node}\" version=\"1\" lat=\"{lat:.8}\" lon=\"{lon:.8}\"/>"
            );
            refs.push(next_node);
            next_node += 1;
        }
        let _ = writeln!(ways, "  <way id=\"{}\" version=\"1\">", road.id);
        for r in refs {
            let _ = writeln!(ways, "    <nd ref=\"{r}\"/>");
        }
        let _ = writeln!(
            ways,
            "    <tag k=\"highway\" v=\"{}\"/>",
            xml_escape(&road.highway)
        );
        let _ = writeln!(
            ways,
            "    <tag k=\"name\" v=\"{}\"/>",
            xml_escape(&road.name)
        );
        ways.push_str("  </way>\n");
    }
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"genmapping-sim\">\n\
         <!-- synthetic road centrelines of a genmapping sim world (seed {seed}); not OpenStreetMap data -->\n\
         {nodes}{ways}</osm>\n"
    )
}
