//! Prescriptions from a zipped ESRI Shapefile (docs/api.md): a polygon layer whose records
//! carry the rate, placed on the grid through the field's origin exactly as GeoJSON is
//! (a cell takes the rate of the polygon that holds its centre; see
//! [`crate::prescription::geojson`] for the scanline and the edge rule).
//!
//! Decisions the contract leaves open:
//!
//! - The zip holds one layer: one `.shp` (in any folder) with its `.shx` and `.dbf`
//!   beside it, and a `.prj` when the layer has one. Files of other layers are a
//!   problem naming them; other files (a `.cpg`, a `.qmd`, macOS's `__MACOSX/`) are
//!   ignored.
//! - The coordinates are WGS84 longitude/latitude when there is no `.prj` or it names a
//!   WGS84 (or ETRS89, which differs from it by well under a metre) geographic system,
//!   or UTM when it names a WGS84 or ETRS89 UTM zone (`UTM_Zone_32N`, `UTM zone 33S`).
//!   Anything else is named and refused: reprojecting a datum guessed from its name
//!   could put the zones metres off.
//! - A record's rings are taken together by the even-odd rule: a centre inside an odd
//!   number of them is in the record. That makes holes holes and several outer rings one
//!   zone whatever the rings' orientation, which the format fixes (outer rings clockwise)
//!   but writers do not all keep. A record with no shape (a null record) or a blank rate
//!   is a problem: it would silently leave cells at the default.
//! - Overlapping polygons: the later record wins, and the answer counts the cells that
//!   decided (`overlapping_cells`).
//! - Problems name the record by its number in the file, from 1 (`record 3`), and the
//!   attribute (`record 3, Tgt_Rate`).
//!
//! What a layer may cost (docs/security.md): the zip is read within the archive's limits
//! ([`crate::archive`]), the layer may have at most [`MAX_VERTICES`] polygon vertices
//! (checked from the `.shx` and the records' headers before a record is read), and the
//! placement costs what GeoJSON's does. Reading the records and placing them look at
//! [`cancel::requested`] (each record, each polygon, each column) and stop with
//! [`cancel::STOPPED`].

use super::geojson::{Overlap, Zone, ZoneId, prescription_of_zones};
use super::problems::{RateAt, rate_rule};
use super::read::{Read, ReadError, Source, UploadFormat};
use crate::archive::{Entry, unzip};
use crate::cancel;
use crate::grid::{FieldGrid, LatLon, LocalPoint, Origin};
use crate::validate::{BadLines, LineProblem};
use geo::{Coord, LineString, MultiPolygon, Polygon};
use std::io::Cursor;

/// The most polygon vertices a layer may have, all records together.
pub const MAX_VERTICES: usize = 1_000_000;

/// Attribute names taken as the rate when no `rate_field` is given and there is more
/// than one numeric attribute, in this order (compared without case).
const RATE_NAMES: [&str; 3] = ["rate", "tgt_rate", "target"];

/// How the layer's coordinates become longitude and latitude.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Coordinates {
    LonLat,
    Utm { zone: u8, north: bool },
}

impl Coordinates {
    fn describe(self) -> String {
        match self {
            Coordinates::LonLat => "WGS84 longitude/latitude".into(),
            Coordinates::Utm { zone, north } => {
                format!("UTM zone {zone}{}", if north { "N" } else { "S" })
            }
        }
    }

    fn to_local(self, origin: &Origin, x: f64, y: f64) -> Result<LocalPoint, String> {
        let (lat, lon) = match self {
            Coordinates::LonLat => (y, x),
            Coordinates::Utm { zone, north } => {
                // Any letter from N is the northern hemisphere, below it the southern.
                let letter = if north { 'N' } else { 'M' };
                utm::wsg84_utm_to_lat_lon(x, y, zone, letter).map_err(|e| {
                    format!("({x}, {y}) is not an easting and northing in the zone: {e:?}")
                })?
            }
        };
        // A range holds no NaN, so this also refuses what is not a number.
        if !((-180.0..=180.0).contains(&lon) && (-90.0..=90.0).contains(&lat)) {
            return Err(format!("({x}, {y}) is not a longitude and latitude"));
        }
        Ok(origin.to_local(LatLon { lat, lon }))
    }
}

/// The coordinates a `.prj` names (see the module documentation).
fn coordinates_of(prj: Option<&[u8]>) -> Result<Coordinates, String> {
    let Some(prj) = prj else {
        return Ok(Coordinates::LonLat);
    };
    let wkt = String::from_utf8_lossy(prj);
    let upper = wkt.to_ascii_uppercase().replace(' ', "_");
    let name = wkt
        .split('"')
        .nth(1)
        .unwrap_or(wkt.trim())
        .chars()
        .take(80)
        .collect::<String>();
    let datum_ok = ["WGS_1984", "WGS_84", "WGS84", "ETRS_1989", "ETRS89"]
        .iter()
        .any(|d| upper.contains(d));
    if upper.trim_start().starts_with("GEOGCS") && datum_ok {
        return Ok(Coordinates::LonLat);
    }
    if upper.trim_start().starts_with("PROJCS")
        && datum_ok
        && let Some(at) = upper.find("UTM_ZONE_")
    {
        let rest = &upper[at + "UTM_ZONE_".len()..];
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        let hemisphere = rest[digits.len()..].chars().next();
        if let (Ok(zone), Some(h @ ('N' | 'S'))) = (digits.parse::<u8>(), hemisphere)
            && (1..=60).contains(&zone)
        {
            return Ok(Coordinates::Utm {
                zone,
                north: h == 'N',
            });
        }
    }
    Err(format!(
        "the .prj names the coordinate system '{name}'; a prescription must be in WGS84 \
         longitude/latitude or a WGS84 UTM zone"
    ))
}

fn problem(record: usize, attribute: Option<&str>, message: impl Into<String>) -> LineProblem {
    LineProblem {
        line: None,
        field: Some(match attribute {
            Some(a) => format!("record {record}, {a}"),
            None => format!("record {record}"),
        }),
        message: message.into(),
        choices: Vec::new(),
    }
}

/// The layer's files: its `.shp`, `.shx`, `.dbf` and `.prj` when present.
struct Layer<'a> {
    shp: &'a Entry,
    shx: &'a Entry,
    dbf: &'a Entry,
    prj: Option<&'a Entry>,
}

fn layer_of(entries: &[Entry]) -> Result<Layer<'_>, BadLines> {
    let files: Vec<&Entry> = entries
        .iter()
        .filter(|e| !e.path.starts_with("__MACOSX/"))
        .collect();
    let shps: Vec<&&Entry> = files.iter().filter(|e| e.extension() == "shp").collect();
    let shp = match shps.as_slice() {
        [one] => **one,
        [] => {
            return Err(BadLines::whole_file(
                "the zip holds no .shp: a Shapefile prescription is a zip of its .shp, .shx, \
                 .dbf and .prj",
            ));
        }
        many => {
            let names: Vec<&str> = many.iter().map(|e| e.path.as_str()).collect();
            return Err(BadLines::whole_file(format!(
                "the zip holds {} layers ({}); send one",
                many.len(),
                names.join(", ")
            )));
        }
    };
    let beside = |ext: &str| {
        files
            .iter()
            .find(|e| e.extension() == ext && e.stem().eq_ignore_ascii_case(shp.stem()))
            .copied()
    };
    let missing = |ext: &str| {
        BadLines::whole_file(format!(
            "the zip has no {ext} beside {}: a Shapefile needs its .shp, .shx and .dbf",
            shp.path
        ))
    };
    Ok(Layer {
        shp,
        shx: beside("shx").ok_or_else(|| missing(".shx"))?,
        dbf: beside("dbf").ok_or_else(|| missing(".dbf"))?,
        prj: beside("prj"),
    })
}

fn be_i32(bytes: &[u8], at: usize) -> Option<i32> {
    bytes
        .get(at..at.checked_add(4)?)
        .map(|b| i32::from_be_bytes([b[0], b[1], b[2], b[3]]))
}

fn le_i32(bytes: &[u8], at: usize) -> Option<i32> {
    bytes
        .get(at..at.checked_add(4)?)
        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Checks that every record the `.shx` indexes is where it says in the `.shp`, with the
/// length it says (a disagreement means a truncated or mixed-up set), and that each
/// polygon's counts of parts and points fit in its length, [`MAX_VERTICES`] in all: the
/// reader allocates by those counts, so a record that lies about them is refused
/// before it is read.
fn check_index(shp: &[u8], shx: &[u8]) -> Result<(), BadLines> {
    if shx.len() < 100 || !(shx.len() - 100).is_multiple_of(8) {
        return Err(BadLines::whole_file(format!(
            "the .shx is {} bytes: an index is a 100-byte header and 8 bytes a record",
            shx.len()
        )));
    }
    let mut problems = Vec::new();
    let mut vertices: u64 = 0;
    for (i, at) in (100..shx.len()).step_by(8).enumerate() {
        let record = i + 1;
        let (Some(offset), Some(length)) = (be_i32(shx, at), be_i32(shx, at + 4)) else {
            break;
        };
        // Both are counted in 16-bit words.
        let start = usize::try_from(offset)
            .unwrap_or(usize::MAX)
            .saturating_mul(2);
        let number = be_i32(shp, start);
        let stored = be_i32(shp, start.saturating_add(4));
        match (number, stored) {
            (Some(_), Some(stored)) if stored == length => {
                let content = u64::try_from(length).unwrap_or(0) * 2;
                let at = start.saturating_add(8);
                // Polygon, PolygonZ, PolygonM: type, box, parts, points, then the arrays.
                if let (Some(5 | 15 | 25), Some(parts), Some(points)) = (
                    le_i32(shp, at),
                    le_i32(shp, at.saturating_add(36)),
                    le_i32(shp, at.saturating_add(40)),
                ) {
                    let (parts, points) = (i64::from(parts), i64::from(points));
                    let needed = 44 + 4 * parts + 16 * points;
                    // Each part starts at a point of the record, in order, the first at 0.
                    let starts_ok = || {
                        let starts: Vec<Option<i32>> = (0..parts as usize)
                            .map(|p| le_i32(shp, at.saturating_add(44 + 4 * p)))
                            .collect();
                        starts.first().is_none_or(|&s| s == Some(0))
                            && starts.windows(2).all(|w| w[0] <= w[1])
                            && starts
                                .iter()
                                .all(|s| s.is_some_and(|s| i64::from(s) < points.max(1)))
                    };
                    if parts < 0 || points < 0 || needed as u64 > content {
                        problems.push(problem(
                            record,
                            None,
                            format!(
                                "says it has {points} points in {parts} parts, more than its \
                                 {content} bytes hold"
                            ),
                        ));
                    } else if !starts_ok() {
                        problems.push(problem(
                            record,
                            None,
                            "its parts do not start at its points in order",
                        ));
                    } else {
                        vertices += points as u64;
                        if vertices > MAX_VERTICES as u64 {
                            return Err(BadLines::whole_file(format!(
                                "the layer has more than {MAX_VERTICES} polygon vertices \
                                 (passed at record {record})"
                            )));
                        }
                    }
                }
            }
            (Some(_), Some(stored)) => problems.push(problem(
                record,
                None,
                format!(
                    "the .shp gives its content as {} bytes, the .shx as {} bytes",
                    i64::from(stored) * 2,
                    i64::from(length) * 2
                ),
            )),
            _ => problems.push(problem(
                record,
                None,
                format!(
                    "the .shx puts it at byte {start}, past the end of the {}-byte .shp",
                    shp.len()
                ),
            )),
        }
        if problems.len() >= super::MAX_PROBLEMS {
            break;
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(BadLines(problems))
    }
}

/// The numeric attributes of the `.dbf`, in its order.
fn numeric_attributes(fields: &[shapefile::dbase::FieldInfo]) -> Vec<String> {
    use shapefile::dbase::FieldType as T;
    fields
        .iter()
        .filter(|f| {
            matches!(
                f.field_type(),
                T::Numeric | T::Float | T::Integer | T::Double | T::Currency
            )
        })
        .map(|f| f.name().to_string())
        .collect()
}

/// The attribute the rates are read from (see docs/api.md, prescriptions).
fn rate_attribute(numeric: &[String], asked: Option<&str>) -> Result<String, BadLines> {
    let listed = || {
        if numeric.is_empty() {
            "the layer has no numeric attributes".to_string()
        } else {
            format!("its numeric attributes are {}", numeric.join(", "))
        }
    };
    // The problem with the attribute to read, offering the numeric ones to choose from.
    let choose = |message: String| {
        BadLines(vec![LineProblem {
            line: None,
            field: Some("rate_field".into()),
            message,
            choices: numeric.to_vec(),
        }])
    };
    if let Some(asked) = asked {
        return numeric
            .iter()
            .find(|n| n.eq_ignore_ascii_case(asked))
            .cloned()
            .ok_or_else(|| {
                choose(format!(
                    "the rate attribute '{asked}' is not a numeric attribute of the layer: {}",
                    listed()
                ))
            });
    }
    if let [only] = numeric {
        return Ok(only.clone());
    }
    for wanted in RATE_NAMES {
        if let Some(found) = numeric.iter().find(|n| n.eq_ignore_ascii_case(wanted)) {
            return Ok(found.clone());
        }
    }
    Err(choose(format!(
        "which attribute is the rate? {}; choose one as the rate attribute (rate_field)",
        listed()
    )))
}

fn value_of(value: Option<&shapefile::dbase::FieldValue>) -> Option<f64> {
    use shapefile::dbase::FieldValue as V;
    match value? {
        V::Numeric(v) => *v,
        V::Float(v) => v.map(f64::from),
        V::Integer(v) => Some(f64::from(*v)),
        V::Double(v) | V::Currency(v) => Some(*v),
        _ => None,
    }
}

/// A record's rings in the local frame, as one polygon filled by the even-odd rule (the
/// scanline pairs the crossings of all its rings), and how many vertices they have.
fn polygons(
    shape: &shapefile::Shape,
    coordinates: Coordinates,
    origin: &Origin,
) -> Result<(MultiPolygon<f64>, usize), String> {
    use shapefile::{PolygonRing, Shape};
    fn points<P: Copy>(
        rings: &[PolygonRing<P>],
        xy: impl Fn(P) -> (f64, f64),
    ) -> Vec<Vec<(f64, f64)>> {
        rings
            .iter()
            .map(|r| match r {
                PolygonRing::Outer(pts) | PolygonRing::Inner(pts) => {
                    pts.iter().map(|&p| xy(p)).collect()
                }
            })
            .collect()
    }
    let rings = match shape {
        Shape::Polygon(p) => points(p.rings(), |p| (p.x, p.y)),
        Shape::PolygonM(p) => points(p.rings(), |p| (p.x, p.y)),
        Shape::PolygonZ(p) => points(p.rings(), |p| (p.x, p.y)),
        Shape::NullShape => return Err("has no shape (a null record)".into()),
        other => {
            return Err(format!(
                "is a {}, not a polygon: a prescription is a polygon layer",
                other.shapetype()
            ));
        }
    };
    let mut vertices = 0;
    let mut local = Vec::with_capacity(rings.len());
    for ring in rings {
        vertices += ring.len();
        if ring.len() < 4 {
            return Err("a ring needs at least four points, the first repeated last".into());
        }
        let coords = ring
            .iter()
            .map(|&(x, y)| {
                coordinates
                    .to_local(origin, x, y)
                    .map(|p| Coord { x: p.x, y: p.y })
            })
            .collect::<Result<Vec<_>, _>>()?;
        local.push(LineString(coords));
    }
    let mut local = local.into_iter();
    let exterior = local.next().ok_or("has a polygon with no rings")?;
    Ok((
        MultiPolygon(vec![Polygon::new(exterior, local.collect())]),
        vertices,
    ))
}

/// Reads a zipped Shapefile prescription for `grid`, placed on Earth by `origin`, the
/// rate from `rate_field` (or found, see docs/api.md, prescriptions), every rate at most
/// `max_rate`.
pub fn parse_shapefile_zip(
    grid: &FieldGrid,
    origin: &Origin,
    bytes: &[u8],
    rate_field: Option<&str>,
    unit: &str,
    default_rate: f64,
    max_rate: f64,
) -> Result<Read, ReadError> {
    let entries = unzip(bytes)?;
    let layer = layer_of(&entries)?;
    let coordinates =
        coordinates_of(layer.prj.map(|e| e.bytes.as_slice())).map_err(BadLines::whole_file)?;
    check_index(&layer.shp.bytes, &layer.shx.bytes)?;
    let bad = |what: &str, e: &dyn std::fmt::Display| {
        BadLines::whole_file(format!("the {what} cannot be read: {e}"))
    };
    let shapes = shapefile::ShapeReader::with_shx(
        Cursor::new(layer.shp.bytes.as_slice()),
        Cursor::new(layer.shx.bytes.as_slice()),
    )
    .map_err(|e| bad(".shp", &e))?;
    let dbf = shapefile::dbase::Reader::new(Cursor::new(layer.dbf.bytes.as_slice()))
        .map_err(|e| bad(".dbf", &e))?;
    let attribute = rate_attribute(&numeric_attributes(dbf.fields()), rate_field)?;
    let mut reader = shapefile::Reader::new(shapes, dbf);
    let mut problems = Vec::new();
    let mut zones = Vec::new();
    let mut vertices = 0;
    for (i, read) in reader.iter_shapes_and_records().enumerate() {
        if cancel::requested() {
            return Err(ReadError::Bad(BadLines::whole_file(cancel::STOPPED)));
        }
        let record = i + 1;
        let (shape, fields) = match read {
            Ok(read) => read,
            Err(e) => {
                problems.push(problem(record, None, format!("cannot be read: {e}")));
                break;
            }
        };
        let rate = match value_of(fields.get(&attribute)).map(|r| rate_rule(r, max_rate)) {
            Some(Ok(r)) => Some(r),
            Some(Err(rate_problem)) => {
                let attribute = attribute.clone();
                problems.push(RateAt::Record { record, attribute }.problem(rate_problem));
                None
            }
            None => {
                problems.push(problem(
                    record,
                    Some(&attribute),
                    "is blank: every record needs a rate",
                ));
                None
            }
        };
        match polygons(&shape, coordinates, origin) {
            Ok((shape, n)) => {
                vertices += n;
                if vertices > MAX_VERTICES {
                    return Err(ReadError::Bad(BadLines::whole_file(format!(
                        "the layer has more than {MAX_VERTICES} polygon vertices (passed at record \
                         {record})"
                    ))));
                }
                if let Some(rate) = rate {
                    zones.push(Zone {
                        id: ZoneId::Record(record),
                        shape,
                        rate,
                    });
                }
            }
            Err(message) => problems.push(problem(record, None, message)),
        }
        if problems.len() >= super::MAX_PROBLEMS {
            break;
        }
    }
    if !problems.is_empty() {
        return Err(ReadError::Bad(BadLines(problems)));
    }
    if zones.is_empty() {
        return Err(ReadError::Bad(BadLines::whole_file(
            "the layer has no records",
        )));
    }
    let (prescription, overlapping_cells) = prescription_of_zones(
        grid,
        &zones,
        Overlap::LaterWins,
        unit,
        default_rate,
        max_rate,
    )?;
    Ok(Read {
        format: UploadFormat::Shapefile,
        prescription,
        source: Some(Source {
            format: UploadFormat::Shapefile.as_stored().into(),
            layer: layer.shp.path.clone(),
            attribute,
            coordinates: coordinates.describe(),
            unit: unit.to_string(),
            overlapping_cells,
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_flag_stops_a_costly_layer_and_a_lowered_one_places_it() {
        use crate::cancel::Cancel;
        use crate::grid::{GridSpec, LocalPoint};
        use crate::job::Stay;
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 4.0,
            cell_width_m: 2.0,
            lean_deg: 0.0,
            cells_along: 40,
            cells_across: 30,
        })
        .expect("grid");
        let origin = Origin {
            lat: 43.83,
            lon: 125.35,
            bearing_deg: 12.5,
        };
        // 300 records, each over the whole field at 150.
        let corner = |x: f64, y: f64| origin.to_lat_lon(LocalPoint { x, y });
        let stay = Stay {
            pass: 1,
            m: 1,
            n: 1,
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
        let over_the_field = [
            corner(-5.0, -5.0),
            corner(65.0, -5.0),
            corner(65.0, 165.0),
            corner(-5.0, 165.0),
        ];
        let stays = vec![(stay, over_the_field); 300];
        let zip = crate::as_applied::shapefile_zip("zones", &stays, false, None).expect("zip");
        let read = |cancel: &Cancel| {
            cancel.run(|| {
                parse_shapefile_zip(&grid, &origin, &zip, Some("rate"), "kg/ha", 0.0, 5000.0)
            })
        };
        let raised = Cancel::new();
        raised.cancel();
        let err = read(&raised).expect_err("stopped");
        assert_eq!(err, ReadError::Bad(BadLines::whole_file(cancel::STOPPED)));
        let read = read(&Cancel::new()).expect("placed");
        assert_eq!(
            read.source.expect("a source").overlapping_cells,
            grid.cell_count()
        );
        assert!(
            grid.cells()
                .all(|c| read.prescription.rate(c) == Some(150.0))
        );
    }

    #[test]
    fn a_prj_names_lon_lat_or_a_utm_zone_and_anything_else_is_named() {
        assert_eq!(coordinates_of(None), Ok(Coordinates::LonLat));
        let wgs = br#"GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["Degree",0.017453292519943295]]"#;
        assert_eq!(coordinates_of(Some(wgs)), Ok(Coordinates::LonLat));
        let utm = br#"PROJCS["WGS_1984_UTM_Zone_51N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137,298.257223563]]],PROJECTION["Transverse_Mercator"]]"#;
        assert_eq!(
            coordinates_of(Some(utm)),
            Ok(Coordinates::Utm {
                zone: 51,
                north: true
            })
        );
        let south = br#"PROJCS["WGS 84 / UTM zone 34S",GEOGCS["WGS 84",DATUM["WGS_1984"]]]"#;
        assert_eq!(
            coordinates_of(Some(south)),
            Ok(Coordinates::Utm {
                zone: 34,
                north: false
            })
        );
        let lambert = br#"PROJCS["RGF93_Lambert_93",GEOGCS["GCS_RGF_1993",DATUM["D_RGF_1993"]]]"#;
        let err = coordinates_of(Some(lambert)).unwrap_err();
        assert!(err.contains("'RGF93_Lambert_93'"), "{err}");
    }

    #[test]
    fn the_rate_is_the_named_the_only_or_the_rate_like_numeric_attribute() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(rate_attribute(&names(&["N"]), None).unwrap(), "N");
        assert_eq!(
            rate_attribute(&names(&["ZONE", "Tgt_Rate"]), None).unwrap(),
            "Tgt_Rate"
        );
        assert_eq!(
            rate_attribute(&names(&["ZONE", "KG"]), Some("kg")).unwrap(),
            "KG"
        );
        let err = rate_attribute(&names(&["ZONE", "KG"]), None).unwrap_err();
        assert!(err.to_string().contains("ZONE, KG"), "{err}");
        let err = rate_attribute(&names(&["ZONE"]), Some("RATE")).unwrap_err();
        assert!(err.to_string().contains("'RATE'"), "{err}");
    }
}
