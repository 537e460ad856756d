//! A catalogue of hand-made bad inputs to every parser of outside input, each with the
//! clear error it must get: the code or the line and field, and a fragment of the words.

use std::collections::BTreeMap;
use wheelgrid_core::calibration::{
    Calibration, CalibrationKind, CalibrationSpec, CapacityQuery, PoleReading, Run, Statistic,
    parse_runs_csv,
};
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::prescription::{parse_csv, parse_json};
use wheelgrid_core::prescription_geojson::parse_geojson;
use wheelgrid_core::validate::BadLines;
use wheelgrid_core::wire::{ErrorCode, parse_bridge_frame};

// The bad CSV and JSON prescription uploads are a file of their own in this one test
// binary; a file directly in `tests/` would be a test binary of its own.
#[path = "catalogue/prescription_uploads.rs"]
mod prescription_uploads;

/// A field of 40 m x 20 m cells, 0.08 ha each.
fn grid(cells_along: u32, cells_across: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 20.0,
        lean_deg: 0.0,
        cells_along,
        cells_across,
    })
    .expect("grid")
}

fn first(err: &BadLines) -> (Option<u64>, String) {
    let p = &err.0[0];
    (
        p.line,
        format!("{} {}", p.field.clone().unwrap_or_default(), p.message),
    )
}

#[test]
fn bridge_frames() {
    use ErrorCode::*;
    let cases: &[(&str, ErrorCode, &str)] = &[
        ("", BadJson, "not JSON"),
        ("{", BadJson, "not JSON"),
        ("null", BadJson, "one JSON object"),
        ("\"hello\"", BadJson, "one JSON object"),
        ("[{\"type\":\"hello\"}]", BadJson, "one JSON object"),
        ("{}", BadField, "type: missing"),
        ("{\"type\":null}", BadField, "type: missing"),
        ("{\"type\":\"HELLO\"}", UnknownType, "HELLO"),
        ("{\"type\":\"ping\",\"seq\":3}", UnknownType, "ping"),
        (
            "{\"type\":\"hello\",\"protocol\":\"1\",\"boot\":\"b\"}",
            BadField,
            "protocol",
        ),
        ("{\"type\":\"hello\",\"protocol\":1}", BadField, "boot"),
        (
            "{\"type\":\"hello\",\"protocol\":1,\"boot\":7}",
            BadField,
            "boot",
        ),
        (
            "{\"type\":\"hello\",\"protocol\":1,\"boot\":\"b\",\"sensors\":\"encoder\"}",
            BadField,
            "sensors",
        ),
        (
            "{\"type\":\"sample\",\"t_ms\":1,\"counts\":{}}",
            BadField,
            "seq",
        ),
        (
            "{\"type\":\"sample\",\"seq\":-1,\"t_ms\":1,\"counts\":{}}",
            BadField,
            "-1",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1.5,\"t_ms\":1,\"counts\":{}}",
            BadField,
            "1.5",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1,\"counts\":{}}",
            BadField,
            "t_ms",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1,\"t_ms\":-5,\"counts\":{}}",
            BadField,
            "-5",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1,\"t_ms\":1,\"counts\":[1,2]}",
            BadField,
            "an object of at most 8 sensor counts",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1,\"t_ms\":1,\"counts\":{\"encoder\":\"12\"}}",
            BadField,
            "12",
        ),
        (
            "{\"type\":\"sample\",\"seq\":1,\"t_ms\":1,\"counts\":{\"encoder\":1.5}}",
            BadField,
            "1.5",
        ),
        ("{\"type\":\"key\",\"seq\":1,\"t_ms\":1}", BadField, "key"),
        (
            "{\"type\":\"key\",\"seq\":1,\"t_ms\":1,\"key\":\"PASS_START\"}",
            BadField,
            "PASS_START",
        ),
        (
            "{\"type\":\"key\",\"seq\":1,\"t_ms\":1,\"key\":5}",
            BadField,
            "key",
        ),
    ];
    for (frame, code, fragment) in cases {
        let err = parse_bridge_frame(frame).expect_err(frame);
        assert_eq!(err.code, *code, "{frame}: {}", err.message);
        assert!(
            err.message.contains(fragment),
            "{frame}: '{}' lacks '{fragment}'",
            err.message
        );
    }
    assert!(cases.len() >= 24);
}

#[test]
fn prescriptions() {
    let g = grid(7, 10);
    let csv: &[(&str, Option<u64>, &str)] = &[
        ("", None, "empty"),
        ("m,n,rate\n", None, "no cells"),
        ("m,n\n1,1\n", Some(1), "rate"),
        ("m,n,rate,notes\n1,1,100,x\n", Some(1), "notes"),
        ("1,1,100\n", Some(1), "header"),
        ("m,n,rate\n0,1,100\n", Some(2), "m"),
        ("m,n,rate\n1,0,100\n", Some(2), "n"),
        ("m,n,rate\n8,1,100\n", Some(2), "outside"),
        ("m,n,rate\n1,11,100\n", Some(2), "outside"),
        ("m,n,rate\n1.5,1,100\n", Some(2), "1.5"),
        ("m,n,rate\n1,1,-3\n", Some(2), "negative"),
        ("m,n,rate\n1,1,inf\n", Some(2), "finite"),
        ("m,n,rate\n1,1,lots\n", Some(2), "lots"),
        ("m,n,rate\n1,1\n", Some(2), "columns"),
        ("m,n,rate\n1,1,100\n1,1,120\n", Some(3), "line 2"),
        (
            "m,n,rate\n1,1,5000\n1,2,5000.01\n",
            Some(3),
            "at most 5000 per ha, found 5000.01",
        ),
        (
            "m,n,rate\n1,1,1e308\n",
            Some(2),
            "at most 5000 per ha, found 1e308",
        ),
    ];
    for (text, line, fragment) in csv {
        let err = parse_csv(&g, text.as_bytes(), "kg/ha", 0.0, DEFAULT_MAX_RATE).expect_err(text);
        let (got_line, message) = first(&err);
        assert_eq!(got_line, *line, "{text:?}: {message}");
        assert!(
            message.contains(fragment),
            "{text:?}: '{message}' lacks '{fragment}'"
        );
    }
    let json: &[(&str, &str)] = &[
        ("{", "valid JSON"),
        ("[]", "object"),
        ("{\"cells\":{}}", "cells"),
        ("{\"unit\":\"kg\",\"cells\":[]}", "/ha"),
        ("{\"default_rate\":-1,\"cells\":[]}", "default_rate"),
        ("{\"cells\":[{\"m\":1,\"n\":1}]}", "rate"),
        ("{\"cells\":[{\"m\":\"1\",\"n\":1,\"rate\":1}]}", "m"),
        ("{\"cells\":[{\"m\":9,\"n\":1,\"rate\":1}]}", "outside"),
        ("{\"cells\":[],\"extra\":1}", "extra"),
        ("{\"cells\":[{\"m\":1,\"n\":1,\"rate\":1e400}]}", "finite"),
        (
            "{\"cells\":[{\"m\":1,\"n\":1,\"rate\":1e308}]}",
            "cells[0].rate must be at most 5000 per ha, found 1e308",
        ),
        (
            "{\"default_rate\":5001,\"cells\":[]}",
            "default_rate must be at most 5000 per ha, found 5001",
        ),
    ];
    for (text, fragment) in json {
        let err = parse_json(&g, text.as_bytes(), DEFAULT_MAX_RATE).expect_err(text);
        let (_, message) = first(&err);
        assert!(
            message.contains(fragment),
            "{text}: '{message}' lacks '{fragment}'"
        );
    }
    let origin = Origin {
        lat: 43.83,
        lon: 125.35,
        bearing_deg: 0.0,
    };
    let geo: &[(&str, &str)] = &[
        ("m,n,rate\n", "looks like CSV"),
        (
            "{\"type\":\"Point\",\"coordinates\":[1,2]}",
            "bare geometry",
        ),
        (
            "{\"type\":\"FeatureCollection\",\"features\":[]}",
            "no features",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[[125.35,43.83],[125.36,43.83],[125.36,43.84],[125.35,43.83]]]}}",
            "rate",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":-1},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[[125.35,43.83],[125.36,43.83],[125.36,43.84],[125.35,43.83]]]}}",
            "negative",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":9000},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[[125.35,43.83],[125.36,43.83],[125.36,43.84],[125.35,43.83]]]}}",
            "features[0].properties.rate must be at most 5000 per ha, found 9000",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":1},\"geometry\":{\"type\":\"LineString\",\"coordinates\":[[125.35,43.83],[125.36,43.83]]}}",
            "LineString",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":1},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[[125.35,43.83],[125.36,43.83],[125.35,43.83]]]}}",
            "four positions",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":1},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[[925.35,43.83],[125.36,43.83],[125.36,43.84],[925.35,43.83]]]}}",
            "longitude",
        ),
        (
            "{\"type\":\"Feature\",\"properties\":{\"rate\":1},\"geometry\":null}",
            "polygon",
        ),
        ("{\"features\":7}", "not GeoJSON"),
    ];
    for (text, fragment) in geo {
        let err = parse_geojson(&g, &origin, text.as_bytes(), "kg/ha", 0.0, DEFAULT_MAX_RATE)
            .expect_err(text);
        let (_, message) = first(&err);
        assert!(
            err.to_string().contains(fragment) || message.contains(fragment),
            "{text}: '{err}' lacks '{fragment}'"
        );
    }
    assert!(csv.len() + json.len() + geo.len() >= 35);
}

#[test]
fn hand_logged_runs() {
    let cases: &[(&str, Option<u64>, &str)] = &[
        ("", None, "empty"),
        ("true_m\n25\n", Some(1), "sensor"),
        ("encoder_m\n26.1\n", Some(1), "pole"),
        ("true_m,encoder_m\n30,31.2\n", Some(2), "multiple"),
        ("true_m,encoder_m\n25,abc\n", Some(2), "abc"),
        ("true_m,encoder_m\n25,-1\n", Some(2), "0 or more"),
        ("pole,encoder_m\n2,52\n1,26\n", Some(3), "must increase"),
        ("pole,encoder_m\nx,26\n", Some(2), "x"),
        ("true_m,encoder_m\n25\n", Some(2), "columns"),
    ];
    for (text, line, fragment) in cases {
        let err = parse_runs_csv(text, 25.0).expect_err(text);
        let (got_line, message) = first(&err);
        assert_eq!(got_line, *line, "{text:?}: {message}");
        assert!(
            message.to_lowercase().contains(fragment),
            "{text:?}: '{message}' lacks '{fragment}'"
        );
    }
}

/// Hand-logged runs whose header lacks a column or names one badly, or that cannot turn
/// `true_m` into poles: every problem of the file, each with its line and column.
#[test]
fn hand_logged_runs_without_their_columns() {
    // `check(text, spacing, expected (line, field) of each problem)`.
    let check = |text: &str, spacing: f64, expected: &[(Option<u64>, Option<&str>)]| {
        let err = parse_runs_csv(text, spacing).unwrap_err();
        let seen: Vec<(Option<u64>, Option<&str>)> =
            err.0.iter().map(|p| (p.line, p.field.as_deref())).collect();
        assert_eq!(seen, expected, "{text:?}: {err}");
    };
    check("", 25.0, &[(None, None)]);
    check(" \n\n", 25.0, &[(None, None)]);
    check("encoder_m,proximity_m\n26,26\n", 25.0, &[(Some(1), None)]);
    check("pole,run\n1,1\n", 25.0, &[(Some(1), None)]);
    check("pole,encoder_m\n", 25.0, &[(None, None)]);
    check(
        "pole,true_m,encoder_m,_m,encoder\n1,25,26,1,26\n",
        25.0,
        &[
            (Some(1), Some("true_m")),
            (Some(1), Some("_m")),
            (Some(1), Some("encoder")),
        ],
    );
    check(
        "true_m,encoder_m\n25,26\n",
        0.0,
        &[(None, Some("pole_spacing_m"))],
    );
}

/// The limits of docs/api.md ("Limits every input respects"), each just past its edge: the
/// field named and a fragment of the words, which say the range and the value got.
#[test]
fn limits() {
    let spec = GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 20.0,
        lean_deg: 0.0,
        cells_along: 7,
        cells_across: 10,
    };
    let grids: &[(GridSpec, &str, &str)] = &[
        (
            GridSpec {
                cell_length_m: 0.49,
                ..spec
            },
            "cell_length_m",
            "between 0.5 m and 1000 m, got 0.49 m",
        ),
        (
            GridSpec {
                cell_length_m: 1.7e308,
                ..spec
            },
            "cell_length_m",
            "between 0.5 m and 1000 m, got 1.7e308 m",
        ),
        (
            GridSpec {
                cell_width_m: 1000.01,
                ..spec
            },
            "cell_width_m",
            "between 0.5 m and 1000 m, got 1000.01 m",
        ),
        (
            GridSpec {
                cells_along: 2000,
                cells_across: 2001,
                ..spec
            },
            "cells_across",
            "at most 4000000 cells in all",
        ),
    ];
    for (spec, field, fragment) in grids {
        let err = FieldGrid::new(*spec).expect_err(field);
        assert_eq!(err.0[0].field, *field, "{spec:?}: {err}");
        assert!(err.0[0].message.contains(fragment), "{spec:?}: {err}");
    }

    let setup = |spacing: f64| CalibrationSpec {
        kind: CalibrationKind::Calibration,
        pole_spacing_m: spacing,
        sensors: vec!["encoder".into(), "proximity".into()],
        coefficients: BTreeMap::new(),
    };
    for (spacing, fragment) in [
        (0.99, "between 1 m and 1000 m, got 0.99 m"),
        (1000.5, "between 1 m and 1000 m, got 1000.5 m"),
    ] {
        let err = Calibration::new(setup(spacing)).expect_err("bad spacing");
        assert_eq!(err.0[0].field, "pole_spacing_m", "{err}");
        assert!(err.0[0].message.contains(fragment), "{err}");
    }

    let calibration = Calibration::new(setup(25.0)).expect("setup");
    let reading = |pole: u32, encoder: f64| PoleReading {
        pole,
        raw_m: [("encoder", encoder), ("proximity", 26.0 * f64::from(pole))]
            .iter()
            .map(|&(s, v)| (s.to_owned(), v))
            .collect(),
    };
    let run = Run {
        readings: vec![reading(1, 26.0), reading(2, 52.0), reading(3, 10_000.1)],
    };
    let err = calibration
        .check_run(&run)
        .expect_err("a reading beyond 10 km");
    assert_eq!(err.0[0].field, "readings[2].raw_m.encoder", "{err}");
    assert!(err.0[0].message.contains("at most 10000 m"), "{err}");
    let err = parse_runs_csv("pole,encoder_m\n1,26\n2,10000.1\n", 25.0).expect_err("10 km");
    assert_eq!(
        first(&err),
        (
            Some(3),
            "encoder_m must be at most 10000 m (10 km), got 10000.1 m".into()
        )
    );

    for cell_length_m in [0.4, 1.7e308] {
        let query = CapacityQuery {
            cell_length_m,
            tolerance: 0.06,
            statistic: Statistic::Mean,
            coefficient: None,
        };
        let err = calibration
            .capacity(&[], &query)
            .expect_err("bad cell length");
        assert_eq!(err.0[0].field, "cell_length_m", "{err}");
        assert!(
            err.0[0].message.contains("between 0.5 m and 1000 m"),
            "{err}"
        );
    }
}
