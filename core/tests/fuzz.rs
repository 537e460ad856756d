//! Fuzzing every parser of outside input with proptest generators: random text, and
//! valid inputs with bytes changed, cut short or spliced (for a Shapefile, one file of
//! the set, zipped again). No input may panic. CI runs the
//! default number of cases; for a long run:
//!
//!     PROPTEST_CASES=200000 cargo test --release -p wheelgrid-core --test fuzz

use proptest::prelude::*;
use wheelgrid_core::calibration::parse_runs_csv;
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::prescription::ReadError;
use wheelgrid_core::prescription::isoxml::parse_taskdata;
use wheelgrid_core::prescription::shapefile::parse_shapefile_zip;
use wheelgrid_core::prescription::{parse_csv, parse_json};
use wheelgrid_core::prescription_geojson::parse_geojson;
use wheelgrid_core::wire::parse_bridge_frame;

fn grid() -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 20.0,
        lean_deg: 5.0,
        cells_along: 7,
        cells_across: 10,
    })
    .expect("grid")
}

const FRAMES: [&str; 3] = [
    r#"{"type":"hello","protocol":1,"boot":"2f6c1e0a","sensors":["encoder","proximity"]}"#,
    r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":0,"proximity":4294967295}}"#,
    r#"{"type":"key","seq":2,"t_ms":180,"key":"pass_start"}"#,
];

const GEOJSON: &str = r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"rate":180},
 "geometry":{"type":"Polygon","coordinates":[[[125.35,43.83],[125.36,43.83],[125.36,43.84],[125.35,43.84],[125.35,43.83]]]}}]}"#;

const TASKDATA: &str = r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1" J="0"><TZN A="0"><PDV A="0006" B="0"/></TZN><TZN A="1"><PDV A="0006" B="15000"/><PLN A="2"><LSG A="1"><PNT A="2" C="43.82" D="125.34"/><PNT A="2" C="43.82" D="125.36"/><PNT A="2" C="43.84" D="125.36"/><PNT A="2" C="43.82" D="125.34"/></LSG></PLN></TZN></TSK></ISO11783_TaskData>"#;

const RUN_CSV: &str =
    "true_m,encoder_m,proximity_m\n25,26.12,26.14\n50,51.96,52.02\n75,77.66,77.65\n";

/// A valid input with some bytes replaced, some removed and the rest cut at `cut`.
fn mutate(base: &str, edits: &[(usize, u8)], cut: usize) -> Vec<u8> {
    let mut bytes = base.as_bytes().to_vec();
    for &(at, b) in edits {
        if bytes.is_empty() {
            break;
        }
        let i = at % bytes.len();
        if b % 3 == 0 {
            bytes.remove(i);
        } else {
            bytes[i] = b;
        }
    }
    bytes.truncate(cut.max(1).min(bytes.len()));
    bytes
}

/// A good Shapefile set of three zones near the fuzz field's origin, unzipped: the
/// as-applied writer's polygons with their numeric attributes (`rate` among them).
fn shapefile_set() -> Vec<(String, Vec<u8>)> {
    use wheelgrid_core::grid::LatLon;
    use wheelgrid_core::job::Stay;
    let corner = |dx: f64, dy: f64| LatLon {
        lat: 43.83 + dy,
        lon: 125.35 + dx,
    };
    let stays: Vec<(Stay, [LatLon; 4])> = (0..3)
        .map(|i| {
            let x = f64::from(i) * 0.0005;
            let stay = Stay {
                pass: i,
                m: 1,
                n: i + 1,
                from_m: 0.0,
                to_m: 40.0,
                area_ha: 0.08,
                rate: 150.0,
                amount_kg: 12.0,
                section: None,
                commanded: true,
                measured_kg: None,
                measured_rate: None,
                placed_from_m: None,
                placed_to_m: None,
            };
            (
                stay,
                [
                    corner(x, 0.0),
                    corner(x + 0.0004, 0.0),
                    corner(x + 0.0004, 0.002),
                    corner(x, 0.002),
                ],
            )
        })
        .collect();
    let zip = wheelgrid_core::as_applied::shapefile_zip("zones", &stays, false, None).expect("zip");
    wheelgrid_core::archive::unzip(&zip)
        .expect("entries")
        .into_iter()
        .map(|e| (e.path, e.bytes))
        .collect()
}

proptest! {
    #[test]
    fn shapefiles_never_panic(file in 0usize..3, edits in prop::collection::vec((0usize..600, any::<u8>()), 1..8), cut in 0usize..2000) {
        let g = grid();
        let origin = Origin { lat: 43.83, lon: 125.35, bearing_deg: 12.5 };
        let mut set = shapefile_set();
        let bytes = &mut set[file].1;
        for &(at, b) in &edits {
            if !bytes.is_empty() {
                let at = at % bytes.len();
                bytes[at] = b;
            }
        }
        bytes.truncate(cut.max(1));
        let zip = wheelgrid_core::archive::zip_files(&set).expect("zip");
        match parse_shapefile_zip(&g, &origin, &zip, Some("rate"), "kg/ha", 0.0, DEFAULT_MAX_RATE) {
            Ok(read) => prop_assert!(read.prescription.summary().cells == 70),
            Err(ReadError::Bad(e)) => prop_assert!(!e.0.is_empty() && e.0.iter().all(|p| !p.message.is_empty())),
            Err(ReadError::TooLarge(m)) => prop_assert!(!m.is_empty()),
            Err(ReadError::NoOrigin(format)) => prop_assert!(false, "no origin for {format:?}"),
        }
    }

    #[test]
    fn taskdata_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400), edits in prop::collection::vec((0usize..420, any::<u8>()), 0..6), cut in 0usize..420) {
        let g = grid();
        let origin = Origin { lat: 43.83, lon: 125.35, bearing_deg: 12.5 };
        let _ = parse_taskdata(&g, &origin, &bytes, false, None, DEFAULT_MAX_RATE);
        let _ = parse_taskdata(&g, &origin, &bytes, true, None, DEFAULT_MAX_RATE);
        if let Err(ReadError::Bad(e)) = parse_taskdata(&g, &origin, &mutate(TASKDATA, &edits, cut), false, None, DEFAULT_MAX_RATE) {
            prop_assert!(!e.0.is_empty() && e.0.iter().all(|p| !p.message.is_empty()));
        }
    }

    #[test]
    fn bridge_frames_never_panic(text in ".{0,300}", which in 0usize..3, edits in prop::collection::vec((0usize..400, any::<u8>()), 0..6), cut in 0usize..400) {
        let _ = parse_bridge_frame(&text);
        let mutated = mutate(FRAMES[which], &edits, cut);
        if let Ok(text) = std::str::from_utf8(&mutated) {
            match parse_bridge_frame(text) {
                Ok(m) => prop_assert!(m.seq().is_none_or(|s| s > 0)),
                Err(e) => prop_assert!(!e.message.is_empty()),
            }
        }
    }

    #[test]
    fn prescriptions_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400), edits in prop::collection::vec((0usize..300, any::<u8>()), 0..6), cut in 0usize..300) {
        let g = grid();
        let _ = parse_csv(&g, &bytes, "kg/ha", 0.0, DEFAULT_MAX_RATE);
        let _ = parse_json(&g, &bytes, DEFAULT_MAX_RATE);
        let origin = Origin { lat: 43.83, lon: 125.35, bearing_deg: 12.5 };
        let _ = parse_geojson(&g, &origin, &bytes, "kg/ha", 0.0, DEFAULT_MAX_RATE);
        let mutated = mutate(GEOJSON, &edits, cut);
        if let Err(e) = parse_geojson(&g, &origin, &mutated, "kg/ha", 0.0, DEFAULT_MAX_RATE) {
            prop_assert!(!e.0.is_empty());
        }
        let _ = parse_csv(&g, &mutate("m,n,rate\n1,1,180\n2,3,150\n", &edits, cut), "kg/ha", 0.0, DEFAULT_MAX_RATE);
    }

    #[test]
    fn calibration_runs_never_panic(text in ".{0,300}", edits in prop::collection::vec((0usize..100, any::<u8>()), 0..6), cut in 0usize..100, spacing in -10.0f64..100.0) {
        let _ = parse_runs_csv(&text, spacing);
                if let Ok(text) = String::from_utf8(mutate(RUN_CSV, &edits, cut))
            && let Err(e) = parse_runs_csv(&text, 25.0)
        {
            prop_assert!(!e.0.is_empty());
        }
    }
}
