//! OSM prior costs: loading the bundled Helsinki extract (target ≤ 100 ms) and one fix's query +
//! raster into the default 400 × 200 grid (target ≤ 2 ms).

use std::hint::black_box;
use std::path::{Path, PathBuf};

use criterion::{Criterion, criterion_group, criterion_main};
use genmapping::grid::BevGrid;
use genmapping::osm::{EgoPose, OsmMap, OsmPrior, OsmPriorConfig};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn load(c: &mut Criterion) {
    let highways = OsmPriorConfig::default().highways;
    let pbf = data("../params/osm/helsinki.osm.pbf");
    let xml = data("tests/data/helsinki_annankatu.osm");
    let mut g = c.benchmark_group("osm_load");
    g.sample_size(30);
    g.bench_function("helsinki_pbf_685KB", |b| {
        b.iter(|| OsmMap::load(black_box(&pbf), &highways).map(|m| m.ways().len()))
    });
    g.bench_function("annankatu_xml_93KB", |b| {
        b.iter(|| OsmMap::load(black_box(&xml), &highways).map(|m| m.ways().len()))
    });
    g.finish();
}

fn raster(c: &mut Criterion) {
    let prior = match OsmPrior::load(
        data("../params/osm/helsinki.osm.pbf"),
        &OsmPriorConfig::default(),
    ) {
        Ok(p) => p,
        Err(e) => panic!("bench needs the bundled extract: {e}"),
    };
    let grid = BevGrid::default();
    // A drive through the extract: fixes on a 20 × 20 lattice over central Helsinki with
    // varying headings, so the bench sees dense crossings as well as empty water.
    let poses: Vec<EgoPose> = (0..400)
        .map(|i| {
            let (r, c) = ((i / 20) as f64, (i % 20) as f64);
            EgoPose::new(
                60.1645 + r * 0.0007,
                24.9355 + c * 0.0009,
                (i as f64 * 0.37) % std::f64::consts::TAU,
            )
        })
        .collect();
    let mut k = 0;
    c.bench_function("osm_query_raster_400x200", |b| {
        b.iter(|| {
            k = (k + 1) % poses.len();
            prior
                .rasterize(black_box(&poses[k]), &grid)
                .map(|r| r.segments_drawn)
        })
    });
    let centre = EgoPose::new(60.1699, 24.9384, 1.2);
    c.bench_function("osm_query_raster_400x200_station", |b| {
        b.iter(|| {
            prior
                .rasterize(black_box(&centre), &grid)
                .map(|r| r.segments_drawn)
        })
    });
}

criterion_group!(benches, load, raster);
criterion_main!(benches);
