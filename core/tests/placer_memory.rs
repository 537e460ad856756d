//! The memory the polygon placer takes, measured: a counting global allocator records
//! the peak of the bytes held while a GeoJSON upload is parsed and placed. It is a test
//! binary of its own, with a single test running its cases one after another, so that
//! the allocator counts nothing else:
//!
//!     cargo test -p wheelgrid-core --test placer_memory -- --nocapture
//!
//! The bound (docs/security.md, files and resources): placing an upload may hold at most
//! `64 bytes × the field's cells + 16 × the upload's bytes + 1 MiB` beyond what was held
//! before it. The cells pay for the placement's arrays and the prescription; the upload's
//! bytes for its parsed JSON and polygons, which are proportional to it. Nothing may
//! grow with edges times columns, which is what a zig-zag ring across the whole field
//! used to cost (every edge's crossing of every column held at once).
//!
//! A TaskData's XML is read into a tree first; at its limits (8 MiB, 1,000,000 nodes) the
//! reading may hold at most [`TASKDATA_BOUND`] (160 MiB), whatever the XML is made of
//! (measured: 76 MB for a million empty elements, 130 MB for 8 MiB of attributes).

use peak_alloc::PeakAlloc;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use wheelgrid_core::grid::{FieldGrid, GridSpec, LocalPoint, Origin};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::prescription::isoxml::{MAX_XML_BYTES, MAX_XML_NODES, parse_taskdata};
use wheelgrid_core::prescription_geojson::parse_geojson;

/// The system allocator, counting the bytes held now and the most held since a reset (a
/// moving `realloc` counts both blocks, as they are both held while it copies).
#[global_allocator]
static ALLOCATOR: PeakAlloc = PeakAlloc;

/// The most bytes held beyond those held before, while `f` ran.
fn peak_of<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = ALLOCATOR.current_usage();
    ALLOCATOR.reset_peak_usage();
    let out = f();
    (out, ALLOCATOR.peak_usage() - before)
}

const ORIGIN: Origin = Origin {
    lat: 43.83,
    lon: 125.35,
    bearing_deg: 12.5,
};

fn field(along: u32, across: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: 4.0,
        cell_width_m: 2.0,
        lean_deg: 0.0,
        cells_along: along,
        cells_across: across,
    })
    .expect("grid")
}

/// A closed ring of local points as GeoJSON positions.
fn positions(ring: &[(f64, f64)]) -> String {
    let mut out = String::from("[");
    for (i, &(x, y)) in ring.iter().chain(ring.first()).enumerate() {
        let p = ORIGIN.to_lat_lon(LocalPoint { x, y });
        if i > 0 {
            out.push(',');
        }
        out.push_str(&format!("[{:.9},{:.9}]", p.lon, p.lat));
    }
    out.push(']');
    out
}

/// A FeatureCollection of one polygon a ring, every feature at rate 100.
fn collection(rings: &[Vec<(f64, f64)>]) -> String {
    let features: Vec<String> = rings
        .iter()
        .map(|ring| {
            format!(
                r#"{{"type":"Feature","properties":{{"rate":100}},"geometry":{{"type":"Polygon","coordinates":[{}]}}}}"#,
                positions(ring)
            )
        })
        .collect();
    format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        features.join(",")
    )
}

/// A band zig-zagging up the field between `x0` and `x1` in `vertices` vertices: up with
/// one edge a step, then back down `thickness` above, so every edge spans `x0..x1`.
fn zig_zag(vertices: usize, x0: f64, x1: f64, y0: f64, height: f64) -> Vec<(f64, f64)> {
    let half = (vertices / 2).max(2);
    let step = height / half as f64;
    let thickness = step / 2.0;
    let up = (0..half).map(|i| (if i % 2 == 0 { x0 } else { x1 }, y0 + i as f64 * step));
    let down = (0..half).rev().map(|i| {
        (
            if i % 2 == 0 { x0 } else { x1 },
            y0 + i as f64 * step + thickness,
        )
    });
    up.chain(down).collect()
}

/// What the bound allows for `grid` and an upload of `bytes` bytes.
fn bound(grid: &FieldGrid, bytes: usize) -> usize {
    64 * grid.cell_count() + 16 * bytes + (1 << 20)
}

/// Parses and places `text` on `grid`, checks it placed, and gives its peak.
fn placed_peak(grid: &FieldGrid, text: &str) -> usize {
    let (read, peak) = peak_of(|| {
        parse_geojson(
            grid,
            &ORIGIN,
            text.as_bytes(),
            "kg/ha",
            0.0,
            DEFAULT_MAX_RATE,
        )
    });
    read.expect("the upload places");
    peak
}

/// The most a `TASKDATA.XML` within its limits may hold while it is read.
const TASKDATA_BOUND: usize = 160 << 20;

/// The peak of reading `xml` as a TaskData (which need not be one) for `grid`.
fn taskdata_peak(grid: &FieldGrid, xml: &str) -> usize {
    let (_, peak) =
        peak_of(|| parse_taskdata(grid, &ORIGIN, xml.as_bytes(), false, None, DEFAULT_MAX_RATE));
    peak
}

#[test]
fn placing_polygons_holds_memory_bounded_by_the_cells_and_the_upload() {
    // TaskData at its limits: as many empty elements as the nodes allow, as many as 8 MiB
    // holds (refused at the nodes limit), and 8 MiB of attributes.
    let grid = field(100, 1_000);
    let wrap = |inner: String| {
        format!(r#"<ISO11783_TaskData VersionMajor="4">{inner}</ISO11783_TaskData>"#)
    };
    let letters: String = ('b'..='z').map(|c| format!(" {c}=\"\"")).collect();
    let attributes = format!("<a{letters}/>");
    let cases = [
        (
            "nodes up to the limit",
            wrap("<a/>".repeat(MAX_XML_NODES as usize - 2)),
        ),
        (
            "8 MiB of empty elements",
            wrap("<a/>".repeat(MAX_XML_BYTES / 4 - 20)),
        ),
        (
            "8 MiB of attributes",
            wrap(attributes.repeat(MAX_XML_BYTES / attributes.len() - 1)),
        ),
    ];
    for (what, xml) in cases {
        let peak = taskdata_peak(&grid, &xml);
        eprintln!("TaskData, {what} ({} bytes): peak {peak} bytes", xml.len());
        assert!(peak <= TASKDATA_BOUND, "{what}: peak {peak}");
    }

    // The review's attack: a 20,000-vertex zig-zag ring on a 1,000-column field, which
    // as edges times columns times 8 bytes would be 160 MB.
    let grid = field(100, 1_000);
    let width = 2.0 * 1_000.0;
    let text = collection(&[zig_zag(20_000, -1.0, width + 1.0, 0.0, 400.0)]);
    let peak = placed_peak(&grid, &text);
    eprintln!(
        "zig-zag of 20,000 vertices on 1,000 columns ({} cells, {} bytes): peak {} bytes, bound {}",
        grid.cell_count(),
        text.len(),
        peak,
        bound(&grid, text.len())
    );
    assert!(peak <= bound(&grid, text.len()), "peak {peak}");
    assert!(peak < 160_000_000 / 8, "peak {peak}");

    // Random fields and uploads: zig-zags spanning every column, many features, and
    // rings of many vertices, all within the readers' limits.
    let upload = (10u32..100, 20u32..300).prop_flat_map(|(along, across)| {
        let width = 2.0 * f64::from(across);
        let height = 4.0 * f64::from(along);
        let ring = (100usize..4_000, 0.0f64..0.5, 0.2f64..1.0).prop_map(
            move |(vertices, bottom, reach)| {
                zig_zag(vertices, -1.0, width + 1.0, height * bottom, height * reach)
            },
        );
        let square = Just(vec![
            (-5.0, -5.0),
            (width + 5.0, -5.0),
            (width + 5.0, height + 5.0),
            (-5.0, height + 5.0),
        ]);
        let rings = prop_oneof![
            prop::collection::vec(ring, 1..4),
            prop::collection::vec(square, 1..100),
        ];
        (Just((along, across)), rings)
    });
    let mut runner = TestRunner::new(Config {
        cases: 8,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&upload, |((along, across), rings)| {
            let grid = field(along, across);
            let text = collection(&rings);
            let peak = placed_peak(&grid, &text);
            let vertices: usize = rings.iter().map(Vec::len).sum();
            prop_assert!(
                peak <= bound(&grid, text.len()),
                "{along} x {across} cells, {} rings of {vertices} vertices, {} bytes: peak {peak}, bound {}",
                rings.len(),
                text.len(),
                bound(&grid, text.len())
            );
            Ok(())
        })
        .expect("every upload within the bound");
}
