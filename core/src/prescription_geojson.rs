//! Prescriptions from GeoJSON: polygons with a numeric `rate`, for a field placed on Earth.
//!
//! Each cell of the field takes the rate of the polygon that holds its centre
//! (api.md). The polygons are brought into the field's local frame through its
//! [`Origin`] (the exact inverse of placing cells on Earth), so every test is planar and
//! only the cells under a polygon's bounding box are looked at. Decisions the contract
//! leaves open:
//!
//! - The upload is a `FeatureCollection` (or a single `Feature`); every feature must have a
//!   `Polygon` or `MultiPolygon` geometry and a finite, non-negative number `rate` in its
//!   properties, at most the ceiling `max_rate` (see [`crate::prescription`]). Problems
//!   name the feature as `features[i]`.
//! - A centre on a polygon's edge counts as inside it (a grid drawn along the field's own
//!   lines puts centres on no edge, but an export may).
//! - A centre inside two features of different rates is a problem naming both: choosing
//!   one would be a guess. Overlaps of equal rate are fine.
//! - A cell no polygon holds takes the default rate.

use crate::grid::{FieldGrid, LatLon, LocalPoint, Origin};
use crate::limits::above_ceiling;
use crate::prescription::Prescription;
use crate::units::CellIndex;
use crate::validate::{BadLines, LineProblem, number};
use geo::{BoundingRect, Coord, Intersects, LineString, MultiPolygon, Point, Polygon};

/// The most features an upload may hold.
pub const MAX_FEATURES: usize = 20_000;

fn problem(field: String, message: impl Into<String>) -> LineProblem {
    LineProblem {
        line: None,
        field: Some(field),
        message: message.into(),
    }
}

/// Reads a GeoJSON prescription for `grid`, placed on Earth by `origin`, every rate (the
/// default rate included) at most `max_rate` (`f64::INFINITY` for no ceiling).
pub fn parse_geojson(
    grid: &FieldGrid,
    origin: &Origin,
    text: &[u8],
    unit: &str,
    default_rate: f64,
    max_rate: f64,
) -> Result<Prescription, BadLines> {
    let text = std::str::from_utf8(text).map_err(|e| {
        BadLines::whole_file(format!(
            "not UTF-8 text: the byte at offset {} is not UTF-8",
            e.valid_up_to()
        ))
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        let looks_csv = text
            .trim_start()
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric());
        let hint = if looks_csv {
            " (this looks like CSV; send it as text/csv)"
        } else {
            ""
        };
        BadLines(vec![LineProblem {
            line: Some(e.line() as u64),
            field: None,
            message: format!("not JSON: {e}{hint}"),
        }])
    })?;
    let geojson = geojson::GeoJson::from_json_value(value)
        .map_err(|e| BadLines::whole_file(format!("not GeoJSON: {e}")))?;
    let features = match geojson {
        geojson::GeoJson::FeatureCollection(fc) => fc.features,
        geojson::GeoJson::Feature(f) => vec![f],
        geojson::GeoJson::Geometry(_) => {
            return Err(BadLines::whole_file(
                "a bare geometry has no rate: send a FeatureCollection of polygons with a numeric \"rate\" property",
            ));
        }
    };
    if features.is_empty() {
        return Err(BadLines::whole_file(
            "the FeatureCollection has no features",
        ));
    }
    if features.len() > MAX_FEATURES {
        return Err(BadLines::whole_file(format!(
            "at most {MAX_FEATURES} features, got {}",
            features.len()
        )));
    }
    let mut problems = Vec::new();
    let mut zones: Vec<(usize, MultiPolygon<f64>, f64)> = Vec::new();
    for (i, feature) in features.iter().enumerate() {
        let rate = feature.properties.as_ref().and_then(|p| p.get("rate"));
        let rate = match rate {
            Some(serde_json::Value::Number(n)) => match n.as_f64() {
                Some(r) if r.is_finite() && r >= 0.0 && !above_ceiling(r, max_rate) => {
                    Some(if r == 0.0 { 0.0 } else { r })
                }
                Some(r) if r < 0.0 => {
                    problems.push(problem(
                        format!("features[{i}].properties.rate"),
                        format!("must not be negative, got {}", number(r)),
                    ));
                    None
                }
                Some(r) if r.is_finite() => {
                    problems.push(problem(
                        format!("features[{i}].properties.rate"),
                        format!(
                            "must be at most {} per ha, got {}",
                            number(max_rate),
                            number(r)
                        ),
                    ));
                    None
                }
                _ => {
                    problems.push(problem(
                        format!("features[{i}].properties.rate"),
                        "must be a finite number",
                    ));
                    None
                }
            },
            Some(other) => {
                problems.push(problem(
                    format!("features[{i}].properties.rate"),
                    format!("must be a number, got {other}"),
                ));
                None
            }
            None => {
                problems.push(problem(
                    format!("features[{i}].properties.rate"),
                    "missing: every feature needs a numeric rate",
                ));
                None
            }
        };
        let shape = match feature.geometry.as_ref().map(|g| &g.value) {
            Some(geojson::Value::Polygon(rings)) => {
                polygon(origin, rings).map(|p| MultiPolygon(vec![p]))
            }
            Some(geojson::Value::MultiPolygon(polygons)) => polygons
                .iter()
                .map(|rings| polygon(origin, rings))
                .collect::<Result<Vec<_>, _>>()
                .map(MultiPolygon),
            Some(other) => Err(format!(
                "must be a Polygon or MultiPolygon, got a {}",
                other.type_name()
            )),
            None => Err("missing: every feature needs a polygon".to_string()),
        };
        match (shape, rate) {
            (Ok(shape), Some(rate)) => zones.push((i, shape, rate)),
            (Err(message), _) => problems.push(problem(format!("features[{i}].geometry"), message)),
            (Ok(_), None) => {}
        }
    }
    if !problems.is_empty() {
        return Err(BadLines(problems));
    }
    let mut rates: Vec<Option<(usize, f64)>> = vec![None; grid.cell_count()];
    for (i, shape, rate) in &zones {
        let Some(bbox) = shape.bounding_rect() else {
            continue;
        };
        for cell in cells_under(grid, bbox.min(), bbox.max()) {
            let centre = grid.cell_centre(cell);
            if !shape.intersects(&Point::new(centre.x, centre.y)) {
                continue;
            }
            let Some(offset) = grid.cell_offset(cell) else {
                continue;
            };
            match rates[offset] {
                Some((j, other)) if other != *rate => problems.push(problem(
                    format!("features[{i}]"),
                    format!(
                        "the centre of cell ({}, {}) lies in features[{j}] (rate {other}) and features[{i}] (rate {rate}); \
                         overlapping polygons must agree",
                        cell.m, cell.n
                    ),
                )),
                Some(_) => {}
                None => rates[offset] = Some((*i, *rate)),
            }
        }
    }
    if !problems.is_empty() {
        problems.truncate(crate::prescription::MAX_PROBLEMS);
        return Err(BadLines(problems));
    }
    let cells = grid
        .cells()
        .zip(rates)
        .filter_map(|(cell, r)| r.map(|(_, rate)| (cell, rate)));
    Prescription::from_cells(grid, unit, default_rate, cells, max_rate)
}

/// A GeoJSON polygon (exterior ring, then holes) in the field's local frame.
fn polygon(origin: &Origin, rings: &[Vec<Vec<f64>>]) -> Result<Polygon<f64>, String> {
    let mut local = Vec::with_capacity(rings.len());
    for ring in rings {
        let mut coords = Vec::with_capacity(ring.len());
        for position in ring {
            let (lon, lat) = match position.as_slice() {
                [lon, lat, ..] if lon.is_finite() && lat.is_finite() => (*lon, *lat),
                _ => return Err("every position must be [longitude, latitude] in degrees".into()),
            };
            if !(-180.0..=180.0).contains(&lon) || !(-90.0..=90.0).contains(&lat) {
                return Err(format!("[{lon}, {lat}] is not a longitude and latitude"));
            }
            let p: LocalPoint = origin.to_local(LatLon { lat, lon });
            coords.push(Coord { x: p.x, y: p.y });
        }
        if coords.len() < 4 {
            return Err("a ring needs at least four positions, the first repeated last".into());
        }
        local.push(LineString(coords));
    }
    let mut rings = local.into_iter();
    let exterior = rings
        .next()
        .ok_or("a polygon needs at least its exterior ring")?;
    Ok(Polygon::new(exterior, rings.collect()))
}

/// The cells whose centres may lie in the box from `min` to `max` of the local frame.
fn cells_under(
    grid: &FieldGrid,
    min: Coord<f64>,
    max: Coord<f64>,
) -> impl Iterator<Item = CellIndex> + '_ {
    let w = grid.column_width_m();
    let l1 = grid.cell_length_m();
    let across = i64::from(grid.cells_across());
    let along = i64::from(grid.cells_along());
    // A centre's x is (n - 0.5) w.
    let n_lo = ((min.x / w + 0.5).floor() as i64).clamp(1, across + 1);
    let n_hi = ((max.x / w + 0.5).ceil() as i64).clamp(0, across);
    let tan = grid.spec().lean_deg.to_radians().tan();
    (n_lo..=n_hi).flat_map(move |n| {
        let x = (n as f64 - 0.5) * w;
        // A centre's y is x tan(alpha) + (m - 0.5) l1.
        let base = x * tan;
        let m_lo = (((min.y - base) / l1 + 0.5).floor() as i64).clamp(1, along + 1);
        let m_hi = (((max.y - base) / l1 + 0.5).ceil() as i64).clamp(0, along);
        (m_lo..=m_hi).map(move |m| CellIndex {
            m: m as u32,
            n: n as u32,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use crate::limits::DEFAULT_MAX_RATE;

    /// The ceiling of most tests: the contract's default.
    const MAX: f64 = DEFAULT_MAX_RATE;

    fn field() -> (FieldGrid, Origin) {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 4,
            cells_across: 3,
        })
        .expect("valid grid");
        (
            grid,
            Origin {
                lat: 43.83,
                lon: 125.35,
                bearing_deg: 12.5,
            },
        )
    }

    /// A GeoJSON ring around the local rectangle `x0..x1, y0..y1`.
    fn ring(origin: &Origin, x0: f64, y0: f64, x1: f64, y1: f64) -> String {
        let corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)];
        let points: Vec<String> = corners
            .iter()
            .map(|&(x, y)| {
                let p = origin.to_lat_lon(LocalPoint { x, y });
                format!("[{},{}]", p.lon, p.lat)
            })
            .collect();
        format!("[[{}]]", points.join(","))
    }

    fn feature(geometry: &str, rate: &str) -> String {
        format!(r#"{{"type":"Feature","properties":{{"rate":{rate}}},"geometry":{geometry}}}"#)
    }

    fn collection(features: &[String]) -> String {
        format!(
            r#"{{"type":"FeatureCollection","features":[{}]}}"#,
            features.join(",")
        )
    }

    #[test]
    fn each_cell_takes_the_rate_of_the_polygon_holding_its_centre() {
        let (grid, origin) = field();
        // The western column (x 0..20) at 180, the lower half of the rest at 120.
        let west = feature(
            &format!(
                r#"{{"type":"Polygon","coordinates":{}}}"#,
                ring(&origin, -1.0, -1.0, 20.0, 161.0)
            ),
            "180",
        );
        let south = feature(
            &format!(
                r#"{{"type":"Polygon","coordinates":{}}}"#,
                ring(&origin, 20.5, 0.0, 60.0, 80.0)
            ),
            "120",
        );
        let text = collection(&[west, south]);
        let p = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 150.0, MAX)
            .expect("valid upload");
        let rate = |m, n| p.rate(CellIndex { m, n }).expect("inside");
        for m in 1..=4 {
            assert_eq!(rate(m, 1), 180.0);
        }
        assert_eq!((rate(1, 2), rate(2, 3)), (120.0, 120.0));
        assert_eq!((rate(3, 2), rate(4, 3)), (150.0, 150.0));
    }

    #[test]
    fn bad_features_are_all_named() {
        let (grid, origin) = field();
        let good = format!(
            r#"{{"type":"Polygon","coordinates":{}}}"#,
            ring(&origin, 0.0, 0.0, 10.0, 10.0)
        );
        let text = collection(&[
            feature(&good, "-5"),
            feature(&good, r#""high""#),
            feature(&good, "5000.5"),
            feature(r#"{"type":"Point","coordinates":[125.35,43.83]}"#, "100"),
            format!(r#"{{"type":"Feature","properties":{{}},"geometry":{good}}}"#),
        ]);
        let err = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX).unwrap_err();
        let fields: Vec<_> = err
            .0
            .iter()
            .map(|p| p.field.clone().unwrap_or_default())
            .collect();
        assert_eq!(
            fields,
            [
                "features[0].properties.rate",
                "features[1].properties.rate",
                "features[2].properties.rate",
                "features[3].geometry",
                "features[4].properties.rate"
            ]
        );
        assert_eq!(err.0[2].message, "must be at most 5000 per ha, got 5000.5");
        assert!(err.0[3].message.contains("Point"), "{}", err.0[3].message);
    }

    #[test]
    fn overlapping_polygons_of_different_rates_are_refused() {
        let (grid, origin) = field();
        let a = feature(
            &format!(
                r#"{{"type":"Polygon","coordinates":{}}}"#,
                ring(&origin, 0.0, 0.0, 20.0, 40.0)
            ),
            "100",
        );
        let b = feature(
            &format!(
                r#"{{"type":"Polygon","coordinates":{}}}"#,
                ring(&origin, 5.0, 5.0, 15.0, 35.0)
            ),
            "110",
        );
        let err = parse_geojson(
            &grid,
            &origin,
            collection(&[a, b]).as_bytes(),
            "kg/ha",
            0.0,
            MAX,
        )
        .unwrap_err();
        assert!(
            err.0[0].message.contains("cell (1, 1)"),
            "{}",
            err.0[0].message
        );
    }

    #[test]
    fn the_ceiling_holds_for_feature_and_default_rates() {
        let (grid, origin) = field();
        let zone = |rate: &str| {
            let geometry = format!(
                r#"{{"type":"Polygon","coordinates":{}}}"#,
                ring(&origin, 0.0, 0.0, 20.0, 40.0)
            );
            collection(&[feature(&geometry, rate)])
        };
        // `(feature rate, default rate, ceiling, expected (field, message) or None)`.
        let cases = [
            ("5000", 5000.0, MAX, None),
            ("1e300", 1e308, f64::INFINITY, None),
            (
                "1e308",
                0.0,
                MAX,
                Some((
                    "features[0].properties.rate",
                    "must be at most 5000 per ha, got 1e308",
                )),
            ),
            (
                "100",
                5001.0,
                MAX,
                Some(("default_rate", "must be at most 5000 per ha, found 5001")),
            ),
        ];
        for (rate, default_rate, max_rate, expected) in cases {
            let text = zone(rate);
            let result = parse_geojson(
                &grid,
                &origin,
                text.as_bytes(),
                "kg/ha",
                default_rate,
                max_rate,
            );
            let got = result.as_ref().err().map(|e| {
                (
                    e.0[0].field.clone().unwrap_or_default(),
                    e.0[0].message.clone(),
                )
            });
            let expected = expected.map(|(f, m)| (f.to_owned(), m.to_owned()));
            assert_eq!(got, expected, "rate {rate}, default {default_rate}");
            if let Ok(p) = result {
                assert_eq!(p.rate(CellIndex { m: 1, n: 1 }), rate.parse().ok());
            }
        }
    }

    #[test]
    fn files_that_are_not_geojson_say_what_they_are() {
        let (grid, origin) = field();
        let cases = [
            ("m,n,rate\n1,1,100\n", "looks like CSV"),
            (r#"{"type":"Polygon","coordinates":[]}"#, "bare geometry"),
            (r#"{"cells":[]}"#, "not GeoJSON"),
            (
                r#"{"type":"FeatureCollection","features":[]}"#,
                "no features",
            ),
        ];
        for (text, fragment) in cases {
            let err =
                parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX).unwrap_err();
            assert!(err.to_string().contains(fragment), "{text}: {err}");
        }
    }
}
