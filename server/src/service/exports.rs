//! The as-applied record as a download: JSON, CSV, or GeoJSON, a zipped Shapefile or
//! ISO 11783-10 TaskData with each stay's swath on the map, where the anchors placed it
//! after the fact when they did. Written on an office thread: a long job's record is
//! large.

use crate::db::jobs::JobSetup;
use crate::error::{AppError, AppResult};
use crate::service::jobs::load;
use crate::service::seal::SealView;
use crate::state::AppState;
use wheelgrid_core::grid::{FieldGrid, LocalPoint, Origin};
use wheelgrid_core::job::Stay;
use wheelgrid_core::nutrients::Nutrients;
use wheelgrid_core::units::Direction;

/// A format the record can be downloaded in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Format {
    /// The stays as a JSON array.
    Json,
    /// One line a stay.
    Csv,
    /// One polygon a stay, for a field with an origin.
    GeoJson,
    /// A zipped Shapefile of one polygon a stay, for a field with an origin.
    Shapefile,
    /// ISO 11783-10 TaskData: the job as a completed task, for a field with an origin.
    IsoXml,
}

impl Format {
    /// The format `?format=` names (JSON when absent).
    pub(crate) fn parse(name: Option<&str>) -> AppResult<Format> {
        match name.unwrap_or("json") {
            "json" => Ok(Format::Json),
            "csv" => Ok(Format::Csv),
            "geojson" => Ok(Format::GeoJson),
            "shapefile" => Ok(Format::Shapefile),
            "isoxml" => Ok(Format::IsoXml),
            other => Err(AppError::BadRequest(format!(
                "format must be json, csv, geojson, shapefile or isoxml, not '{other}'"
            ))),
        }
    }

    /// Its file name extension.
    pub(crate) fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Csv => "csv",
            Format::GeoJson => "geojson",
            Format::Shapefile => "zip",
            Format::IsoXml => "taskdata.zip",
        }
    }

    /// Its media type.
    pub(crate) fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8",
            Format::GeoJson => "application/geo+json",
            Format::Shapefile | Format::IsoXml => "application/zip",
        }
    }
}

/// An export: the file, the name to save it under, and the sealed record it is of.
pub(crate) struct Export {
    /// The file.
    pub body: Vec<u8>,
    /// Its name.
    pub name: String,
    /// The finished job's sealed record, when the record is its latest sealed version.
    pub seal: Option<SealView>,
}

/// The line an export carries to say which sealed record it is.
pub(crate) fn seal_note(job_id: i64, seal: &SealView) -> String {
    format!(
        "wheelgrid sealed record: job {job_id}, version {}, chain head {}",
        seal.version, seal.head
    )
}

/// Job `id`'s as-applied record in `format`: every stay in a cell while applying, in
/// order; and the name to save it under, after the field and the day the job started
/// (`North-12_2026-04-02_as-applied.csv`). A finished job's export names its sealed
/// record (docs/method.md, "The chain"): GeoJSON as the collection's `chain_head` and
/// `record_version`, a Shapefile as a `.txt` beside the layer, TaskData as a comment
/// atop `TASKDATA.XML`; CSV and JSON, whose shapes are fixed, only in the answer's
/// headers ([`Export::seal`]).
pub(crate) async fn as_applied(
    state: &AppState,
    id: i64,
    format: Format,
    pass: Option<u32>,
) -> AppResult<Export> {
    let row = load(state, id).await?;
    let seal = crate::service::seal::view(state, &row)
        .await?
        .filter(|s| s.current);
    let note = seal.as_ref().map(|s| seal_note(id, s));
    let field = crate::db::fields::get(&state.db.read, row.field_id).await?;
    let name = download_name(
        field.as_ref().map_or("", |f| f.name.as_str()),
        row.field_id,
        row.created_ms,
        &format!("as-applied.{}", format.extension()),
    );
    let setup = row.setup()?;
    let origin = match (format, setup.origin) {
        (Format::GeoJson | Format::Shapefile | Format::IsoXml, None) => {
            return Err(AppError::Conflict(format!(
                "job {id}'s field had no origin, so its record cannot be placed on a map"
            )));
        }
        (_, origin) => origin,
    };
    let stays = match pass {
        Some(pass) => crate::service::job_view::stays_of_pass(state, &row, pass).await?,
        None => crate::service::job_view::stays(state, &row).await?,
    };
    let layer = name.trim_end_matches(".zip").to_string();
    let prescription = match format {
        Format::IsoXml => Some(crate::cache::job_prescription(state, &row, &setup).await?),
        _ => None,
    };
    let spread = crate::service::products::spread_of(state, &row).await?;
    let field_name = field.map(|f| f.name).unwrap_or_default();
    let finished_ms = row.finished_ms.unwrap_or_else(crate::db::now_ms);
    let job_name = row.name.clone();
    let seal_members = seal.as_ref().map(|s| {
        let mut members = serde_json::Map::new();
        members.insert("chain_head".into(), s.head.clone().into());
        members.insert("record_version".into(), s.version.into());
        members
    });
    state
        .offload
        .run(move || -> AppResult<Vec<u8>> {
            let sectioned = !setup.implement.sections.is_empty();
            // With a product, each stay's nutrients, in the stays' order.
            let nutrients: Option<Vec<Option<Nutrients>>> = spread
                .as_ref()
                .map(|spread| stays.iter().map(|s| spread.of_stay(s)).collect());
            let nutrients = nutrients.as_deref();
            Ok(match (format, origin) {
                (Format::Csv, _) => stays_csv(&stays, sectioned, nutrients)?.into_bytes(),
                (Format::GeoJson, Some(origin)) => {
                    stays_geojson(&setup, origin, &stays, nutrients, seal_members)?.into_bytes()
                }
                (Format::Shapefile, Some(origin)) => {
                    let grid = setup.field_grid()?;
                    let placed: Vec<_> = stays
                        .iter()
                        .map(|s| (*s, swath(&grid, &setup, s).map(|p| origin.to_lat_lon(p))))
                        .collect();
                    wheelgrid_core::as_applied::shapefile_zip_with(
                        &layer,
                        &placed,
                        sectioned,
                        nutrients,
                        note.as_deref(),
                    )
                    .map_err(anyhow::Error::from)?
                }
                (Format::IsoXml, Some(origin)) => {
                    let grid = setup.field_grid()?;
                    let ends: Vec<_> = stays
                        .iter()
                        .map(|s| (*s, origin.to_lat_lon(stay_end(&grid, &setup, s))))
                        .collect();
                    let prescription = prescription.ok_or_else(|| {
                        AppError::Internal(anyhow::anyhow!("the job's prescription was not loaded"))
                    })?;
                    wheelgrid_core::as_applied::taskdata_zip(
                        &wheelgrid_core::as_applied::TaskRecord {
                            name: &job_name,
                            field_name: &field_name,
                            grid: &grid,
                            origin: &origin,
                            prescription: &prescription,
                            stays: &ends,
                            finished_ms,
                            note: note.as_deref(),
                        },
                    )
                    .map_err(anyhow::Error::from)?
                }
                _ => match nutrients {
                    Some(nutrients) => {
                        let with: Vec<StayWithNutrients<'_>> = stays
                            .iter()
                            .zip(nutrients)
                            .map(|(stay, nutrients)| StayWithNutrients {
                                stay,
                                nutrients: *nutrients,
                            })
                            .collect();
                        serde_json::to_vec(&with).map_err(anyhow::Error::from)?
                    }
                    None => serde_json::to_vec(&*stays).map_err(anyhow::Error::from)?,
                },
            })
        })
        .await?
        .map(|body| Export { body, name, seal })
}

/// A stay as the JSON record gives it for a job with a product: with its nutrients.
#[derive(serde::Serialize)]
struct StayWithNutrients<'a> {
    #[serde(flatten)]
    stay: &'a Stay,
    nutrients: Option<Nutrients>,
}

/// The CSV columns of a stay's nutrients, last, for a job with a product.
const NUTRIENT_COLUMNS: [&str; 9] = [
    "n_kg",
    "n_kg_ha",
    "p2o5_kg",
    "p2o5_kg_ha",
    "k2o_kg",
    "k2o_kg_ha",
    "s_kg",
    "s_kg_ha",
    "nutrients_from",
];

/// A file name from a field's name and a day: `North-12_2026-04-02_<what>`. Only ASCII
/// letters, digits, `-` and `_` are kept (any other run of characters becomes one `-`), so
/// the name is safe on every file system and in a `Content-Disposition` header.
pub(crate) fn download_name(field: &str, field_id: i64, at_ms: i64, what: &str) -> String {
    let mut slug = String::new();
    for c in field.chars() {
        if c.is_ascii_alphanumeric() || c == '_' {
            slug.push(c);
        } else if !slug.ends_with('-') && !slug.is_empty() {
            slug.push('-');
        }
    }
    let slug = slug.trim_end_matches('-');
    let slug = if slug.is_empty() {
        format!("field-{field_id}")
    } else {
        slug.to_string()
    };
    let day = time::OffsetDateTime::from_unix_timestamp(at_ms.div_euclid(1000))
        .map(|t| {
            let d = t.date();
            format!("{:04}-{:02}-{:02}", d.year(), u8::from(d.month()), d.day())
        })
        .unwrap_or_else(|_| "undated".into());
    format!("{slug}_{day}_{what}")
}

/// The record as CSV; a `section` column is added when the implement has sections, then
/// `commanded` (`false` where the controller had another rate than the job commanded
/// for that place: what it was given last, while none reached it), and last, when a
/// stay has measured figures (the job had a meter and a catch test), `measured_kg` and
/// `measured_rate`, empty in a stay without them. A job without a meter has no such
/// columns rather than columns of zeros, and the columns before keep their places. After
/// them, when a stay was placed after the fact (a pass met an anchor after it),
/// `placed_from_m` and `placed_to_m`, empty in a stay no anchor placed; `from_m` and
/// `to_m` stay where the job had the stay live. Last, for a job with a product
/// (`nutrients`, one a stay), the stay's nutrients in kg and kg/ha and where its amount
/// came from (`measured` or `commanded`).
fn stays_csv(
    stays: &[Stay],
    sectioned: bool,
    nutrients: Option<&[Option<Nutrients>]>,
) -> anyhow::Result<String> {
    let mut out = csv::Writer::from_writer(Vec::new());
    let mut header = vec![
        "pass",
        "m",
        "n",
        "from_m",
        "to_m",
        "area_ha",
        "rate",
        "amount_kg",
    ];
    if sectioned {
        header.push("section");
    }
    header.push("commanded");
    let measured = wheelgrid_core::as_applied::has_measured(stays);
    if measured {
        header.extend(["measured_kg", "measured_rate"]);
    }
    let placed = wheelgrid_core::as_applied::has_placed(stays);
    if placed {
        header.extend(["placed_from_m", "placed_to_m"]);
    }
    if nutrients.is_some() {
        header.extend(NUTRIENT_COLUMNS);
    }
    out.write_record(&header)?;
    for (i, s) in stays.iter().enumerate() {
        let mut record = vec![
            s.pass.to_string(),
            s.m.to_string(),
            s.n.to_string(),
            format!("{:.3}", s.from_m),
            format!("{:.3}", s.to_m),
            format!("{:.6}", s.area_ha),
            s.rate.to_string(),
            format!("{:.4}", s.amount_kg),
        ];
        if sectioned {
            record.push(s.section.map_or(String::new(), |i| i.to_string()));
        }
        record.push(s.commanded.to_string());
        if measured {
            record.push(s.measured_kg.map_or(String::new(), |kg| format!("{kg:.4}")));
            record.push(s.measured_rate.map_or(String::new(), |r| format!("{r:.3}")));
        }
        if placed {
            record.push(s.placed_from_m.map_or(String::new(), |m| format!("{m:.3}")));
            record.push(s.placed_to_m.map_or(String::new(), |m| format!("{m:.3}")));
        }
        if let Some(all) = nutrients {
            match all.get(i).copied().flatten() {
                Some(n) => {
                    for (value, decimals) in [
                        (n.n_kg, 4),
                        (n.n_kg_ha, 3),
                        (n.p2o5_kg, 4),
                        (n.p2o5_kg_ha, 3),
                        (n.k2o_kg, 4),
                        (n.k2o_kg_ha, 3),
                        (n.s_kg, 4),
                        (n.s_kg_ha, 3),
                    ] {
                        record.push(format!("{value:.decimals$}"));
                    }
                    record.push(n.from.as_str().to_string());
                }
                None => record.extend(std::iter::repeat_n(String::new(), NUTRIENT_COLUMNS.len())),
            }
        }
        out.write_record(&record)?;
    }
    Ok(String::from_utf8(out.into_inner()?)?)
}

fn stays_geojson(
    setup: &JobSetup,
    origin: Origin,
    stays: &[Stay],
    nutrients: Option<&[Option<Nutrients>]>,
    members: Option<serde_json::Map<String, serde_json::Value>>,
) -> AppResult<String> {
    let grid = setup.field_grid()?;
    let features = stays
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut ring: Vec<Vec<f64>> = swath(&grid, setup, s)
                .iter()
                .map(|p| {
                    let q = origin.to_lat_lon(*p);
                    vec![q.lon, q.lat]
                })
                .collect();
            ring.push(ring[0].clone());
            let mut properties = match serde_json::to_value(s) {
                Ok(serde_json::Value::Object(map)) => Some(map),
                _ => None,
            };
            if let (Some(map), Some(all)) = (properties.as_mut(), nutrients) {
                let n = all.get(i).copied().flatten();
                map.insert(
                    "nutrients".into(),
                    serde_json::to_value(n).unwrap_or_default(),
                );
            }
            geojson::Feature {
                geometry: Some(geojson::Geometry::new(geojson::Value::Polygon(vec![ring]))),
                properties,
                ..Default::default()
            }
        })
        .collect();
    let collection = geojson::FeatureCollection {
        bbox: None,
        features,
        foreign_members: members,
    };
    Ok(collection.to_string())
}

/// Where a stay ended: the middle of its swath's far edge.
fn stay_end(grid: &FieldGrid, setup: &JobSetup, stay: &Stay) -> LocalPoint {
    let [a, b, c, d] = swath(grid, setup, stay);
    let (p, q) = match Direction::of_pass(setup.start_direction, stay.pass) {
        Direction::Forward => (c, d),
        Direction::Reverse => (a, b),
    };
    LocalPoint {
        x: (p.x + q.x) / 2.0,
        y: (p.y + q.y) / 2.0,
    }
}

/// The row length the job mapped its passes with: the field's when it gave one, else the
/// grid's (`JobConfig::row_length_m`). A reverse pass starts at the row's end, so its
/// metres into the pass count back from there.
fn row_length_m(grid: &FieldGrid, setup: &JobSetup) -> f64 {
    setup.row_length_m.unwrap_or_else(|| grid.row_length_m())
}

/// The ground a stay covered: the implement's swath (or its section's) over the stretch
/// of its pass, as truly as the anchors allow (its placed extent, where it was placed).
fn swath(grid: &FieldGrid, setup: &JobSetup, stay: &Stay) -> [LocalPoint; 4] {
    let d = setup.implement.working_width_m;
    let tan = grid.spec().lean_deg.to_radians().tan();
    let direction = Direction::of_pass(setup.start_direction, stay.pass);
    let left = d * f64::from(stay.pass);
    let (x0, x1) = match stay.section {
        None => (left, left + d),
        Some(i) => {
            // Sections count left to right in the driving direction: from the low x
            // forward, from the high x in reverse.
            let sections = &setup.implement.sections;
            let before: f64 = sections.iter().take(i as usize).map(|s| s.width_m).sum();
            let width = sections.get(i as usize).map_or(0.0, |s| s.width_m);
            match direction {
                Direction::Forward => (left + before, left + before + width),
                Direction::Reverse => (left + d - before - width, left + d - before),
            }
        }
    };
    let (from_m, to_m) = stay.placed_m();
    let (y0, y1) = match direction {
        Direction::Forward => (from_m, to_m),
        Direction::Reverse => {
            let row = row_length_m(grid, setup);
            (row - to_m, row - from_m)
        }
    };
    [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| LocalPoint { x, y: x * tan + y })
}

#[cfg(test)]
mod tests {
    use super::{download_name, stays_csv};
    use wheelgrid_core::job::Stay;

    fn stay(m: u32, measured: (Option<f64>, Option<f64>)) -> Stay {
        Stay {
            pass: 0,
            m,
            n: 1,
            from_m: 0.0,
            to_m: 40.0,
            area_ha: 0.0144,
            rate: 150.0,
            amount_kg: 2.16,
            section: None,
            commanded: true,
            measured_kg: measured.0,
            measured_rate: measured.1,
            placed_from_m: None,
            placed_to_m: None,
        }
    }

    #[test]
    fn the_csv_ends_with_the_measured_figures_only_when_a_stay_has_them() {
        let measured = stays_csv(
            &[stay(1, (Some(2.0304), Some(141.0))), stay(2, (None, None))],
            false,
            None,
        )
        .expect("csv");
        let lines: Vec<&str> = measured.lines().collect();
        assert_eq!(
            lines,
            [
                "pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded,measured_kg,measured_rate",
                "0,1,1,0.000,40.000,0.014400,150,2.1600,true,2.0304,141.000",
                "0,2,1,0.000,40.000,0.014400,150,2.1600,true,,",
            ]
        );
        let unmetered = stays_csv(&[stay(1, (None, None))], false, None).expect("csv");
        assert_eq!(
            unmetered.lines().next(),
            Some("pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded")
        );
    }

    #[test]
    fn the_csv_ends_with_the_placed_extents_only_when_a_stay_was_placed() {
        let mut placed = stay(1, (Some(2.0304), Some(141.0)));
        (placed.placed_from_m, placed.placed_to_m) = (Some(0.5), Some(41.25));
        let csv = stays_csv(&[placed, stay(2, (None, None))], false, None).expect("csv");
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines,
            [
                "pass,m,n,from_m,to_m,area_ha,rate,amount_kg,commanded,measured_kg,measured_rate,placed_from_m,placed_to_m",
                "0,1,1,0.000,40.000,0.014400,150,2.1600,true,2.0304,141.000,0.500,41.250",
                "0,2,1,0.000,40.000,0.014400,150,2.1600,true,,,,",
            ]
        );
    }

    #[test]
    fn download_names_are_the_field_and_the_day_in_safe_characters() {
        // 2026-04-02 10:00 UTC.
        let at = 1_775_124_000_000;
        assert_eq!(
            download_name("North 12, spring", 3, at, "as-applied.csv"),
            "North-12-spring_2026-04-02_as-applied.csv"
        );
        assert_eq!(
            download_name("Øst / 7", 3, at, "x.json"),
            "st-7_2026-04-02_x.json"
        );
        assert_eq!(
            download_name("  ", 9, at, "x.json"),
            "field-9_2026-04-02_x.json"
        );
    }
}
