//! Placing a GeoJSON prescription on a field: the scanline of `parse_geojson` against the
//! brute-force placement it replaced.
//!
//! The input is a wobbly circle of 12,000 vertices covering about 70 % of a field of
//! 1,000 x 1,000 cells of 10 m, placed on Earth by an origin and read from GeoJSON text,
//! so the figure is that of an upload end to end. The brute force (every centre under the
//! polygon's bounding box tested against the whole polygon with `geo::Intersects`, then
//! the cells listed as today) is measured on the same polygon over 200 x 200 cells of
//! 50 m, where it takes about a third of a second; with `WHEELGRID_BENCH_BRUTE_FORCE=1`
//! it is also timed once on the full field, which takes several seconds. Run with
//! `cargo bench -p wheelgrid-core --bench prescription`.
//!
//! On the development machine (2 cores, shared): the scanline 31 ms for the full field,
//! of which 12 ms list the 636,810 cells held into the prescription; 3.4 ms for the small
//! one, where the brute force takes 339 ms; the brute force on the full field 8.3 s.

use criterion::{Criterion, criterion_group, criterion_main};
use geo::{BoundingRect, Coord, Intersects, LineString, Point, Polygon};
use std::hint::black_box;
use std::time::Instant;
use wheelgrid_core::grid::{FieldGrid, GridSpec, LatLon, LocalPoint, Origin};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::prescription_geojson::parse_geojson;
use wheelgrid_core::units::CellIndex;

const VERTICES: usize = 12_000;

const ORIGIN: Origin = Origin {
    lat: 43.83,
    lon: 125.35,
    bearing_deg: 12.5,
};

/// A square field of `cells` x `cells` cells of `size_m`.
fn field(cells: u32, size_m: f64) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: size_m,
        cell_width_m: size_m,
        lean_deg: 0.0,
        cells_along: cells,
        cells_across: cells,
    })
    .expect("valid grid")
}

/// The wobbly circle over `grid`, as a GeoJSON FeatureCollection of one feature.
fn wobbly_circle(grid: &FieldGrid) -> String {
    let side = grid.row_length_m();
    let centre = side / 2.0;
    let points: Vec<String> = (0..=VERTICES)
        .map(|i| {
            let angle = (i % VERTICES) as f64 / VERTICES as f64 * std::f64::consts::TAU;
            let radius =
                0.45 * side * (1.0 + 0.04 * (40.0 * angle).sin() + 0.02 * (317.0 * angle).sin());
            let p = ORIGIN.to_lat_lon(LocalPoint {
                x: centre + radius * angle.cos(),
                y: centre + radius * angle.sin(),
            });
            format!("[{},{}]", p.lon, p.lat)
        })
        .collect();
    format!(
        r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","properties":{{"rate":180}},"geometry":{{"type":"Polygon","coordinates":[[{}]]}}}}]}}"#,
        points.join(",")
    )
}

/// The placement `parse_geojson` had before the scanline, as it was: the text read, the
/// ring brought into the local frame, every centre under the polygon's bounding box
/// tested against the whole polygon, and the cells held listed into a prescription.
fn brute_force(grid: &FieldGrid, text: &str) -> Prescription {
    let geojson: geojson::GeoJson = text.parse().expect("GeoJSON");
    let geojson::GeoJson::FeatureCollection(collection) = geojson else {
        panic!("a FeatureCollection");
    };
    let feature = &collection.features[0];
    let Some(geojson::Value::Polygon(rings)) = feature.geometry.as_ref().map(|g| &g.value) else {
        panic!("a Polygon");
    };
    let ring = |positions: &Vec<Vec<f64>>| {
        LineString(
            positions
                .iter()
                .map(|p| {
                    let local = ORIGIN.to_local(LatLon {
                        lat: p[1],
                        lon: p[0],
                    });
                    Coord {
                        x: local.x,
                        y: local.y,
                    }
                })
                .collect(),
        )
    };
    let polygon = Polygon::new(ring(&rings[0]), rings[1..].iter().map(ring).collect());
    let bbox = polygon.bounding_rect().expect("a ring");
    let w = grid.column_width_m();
    let l1 = grid.cell_length_m();
    let n_lo =
        ((bbox.min().x / w + 0.5).floor() as i64).clamp(1, i64::from(grid.cells_across()) + 1);
    let n_hi = ((bbox.max().x / w + 0.5).ceil() as i64).clamp(0, i64::from(grid.cells_across()));
    let mut cells = Vec::new();
    for n in n_lo..=n_hi {
        let base = grid.column_centre_x(n as u32) * grid.tan_lean();
        let m_lo = (((bbox.min().y - base) / l1 + 0.5).floor() as i64)
            .clamp(1, i64::from(grid.cells_along()) + 1);
        let m_hi = (((bbox.max().y - base) / l1 + 0.5).ceil() as i64)
            .clamp(0, i64::from(grid.cells_along()));
        for m in m_lo..=m_hi {
            let cell = CellIndex {
                m: m as u32,
                n: n as u32,
            };
            let centre = grid.cell_centre(cell);
            if polygon.intersects(&Point::new(centre.x, centre.y)) {
                cells.push((cell, 180.0));
            }
        }
    }
    Prescription::from_cells(grid, "kg/ha", 0.0, cells, DEFAULT_MAX_RATE).expect("valid")
}

fn scanline(grid: &FieldGrid, text: &str) -> Prescription {
    parse_geojson(
        grid,
        &ORIGIN,
        text.as_bytes(),
        "kg/ha",
        0.0,
        DEFAULT_MAX_RATE,
    )
    .expect("valid upload")
}

fn placement(c: &mut Criterion) {
    let full = field(1_000, 10.0);
    let full_text = wobbly_circle(&full);
    let small = field(200, 50.0);
    let small_text = wobbly_circle(&small);

    // Both methods must agree before either is worth timing.
    let (new, old) = (
        scanline(&small, &small_text),
        brute_force(&small, &small_text),
    );
    assert_eq!(new.explicit_cells(), old.explicit_cells());
    assert!(small.cells().all(|cell| new.rate(cell) == old.rate(cell)));
    eprintln!(
        "1000 x 1000: {} of {} cells held; 200 x 200: {} of {}",
        scanline(&full, &full_text).explicit_cells(),
        full.cell_count(),
        new.explicit_cells(),
        small.cell_count()
    );

    let mut group = c.benchmark_group("geojson_12k_vertices");
    group.sample_size(10);
    group.bench_function("scanline_1000x1000", |b| {
        b.iter(|| black_box(scanline(&full, &full_text)).explicit_cells())
    });
    // What listing the cells held into a prescription costs by itself, so that the
    // placement's own share of the figure above is known.
    let held: Vec<(CellIndex, f64)> = {
        let p = scanline(&full, &full_text);
        p.cells().map(|c| (c.cell(), c.rate)).collect()
    };
    group.bench_function("from_cells_only_1000x1000", |b| {
        b.iter(|| {
            let p = Prescription::from_cells(
                &full,
                "kg/ha",
                0.0,
                held.iter().copied(),
                DEFAULT_MAX_RATE,
            );
            black_box(p.expect("valid")).explicit_cells()
        })
    });
    group.bench_function("scanline_200x200", |b| {
        b.iter(|| black_box(scanline(&small, &small_text)).explicit_cells())
    });
    group.bench_function("brute_force_200x200", |b| {
        b.iter(|| black_box(brute_force(&small, &small_text)).explicit_cells())
    });
    group.finish();

    if std::env::var_os("WHEELGRID_BENCH_BRUTE_FORCE").is_some() {
        let start = Instant::now();
        let old = brute_force(&full, &full_text);
        let elapsed = start.elapsed();
        assert_eq!(
            old.explicit_cells(),
            scanline(&full, &full_text).explicit_cells()
        );
        eprintln!("brute_force_1000x1000, timed once: {elapsed:.2?}");
    }
}

criterion_group!(benches, placement);
criterion_main!(benches);
