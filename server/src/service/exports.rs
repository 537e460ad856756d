//! The as-applied record as a download: JSON, CSV, or GeoJSON with each stay's swath on
//! the map. Written on an office thread: a long job's record is large.

use crate::db::jobs::JobSetup;
use crate::error::{AppError, AppResult};
use crate::live;
use crate::service::jobs::load;
use crate::state::AppState;
use wheelgrid_core::grid::{FieldGrid, LocalPoint, Origin};
use wheelgrid_core::job::Stay;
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
}

impl Format {
    /// The format `?format=` names (JSON when absent).
    pub(crate) fn parse(name: Option<&str>) -> AppResult<Format> {
        match name.unwrap_or("json") {
            "json" => Ok(Format::Json),
            "csv" => Ok(Format::Csv),
            "geojson" => Ok(Format::GeoJson),
            other => Err(AppError::BadRequest(format!(
                "format must be json, csv or geojson, not '{other}'"
            ))),
        }
    }

    /// Its media type.
    pub(crate) fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8",
            Format::GeoJson => "application/geo+json",
        }
    }
}

/// Job `id`'s as-applied record in `format`: every stay in a cell while applying, in
/// order.
pub(crate) async fn as_applied(state: &AppState, id: i64, format: Format) -> AppResult<String> {
    let row = load(state, id).await?;
    let setup = row.setup()?;
    let origin = match (format, setup.origin) {
        (Format::GeoJson, None) => {
            return Err(AppError::Conflict(format!(
                "job {id}'s field had no origin, so its record cannot be placed on a map"
            )));
        }
        (_, origin) => origin,
    };
    let stays = live::stays(state, &row).await?;
    state
        .offload
        .run(move || -> AppResult<String> {
            Ok(match (format, origin) {
                (Format::Csv, _) => stays_csv(&stays)?,
                (Format::GeoJson, Some(origin)) => stays_geojson(&setup, origin, &stays)?,
                _ => serde_json::to_string(&stays).map_err(anyhow::Error::from)?,
            })
        })
        .await?
}

fn stays_csv(stays: &[Stay]) -> anyhow::Result<String> {
    let mut out = csv::Writer::from_writer(Vec::new());
    out.write_record([
        "pass",
        "m",
        "n",
        "from_m",
        "to_m",
        "area_ha",
        "rate",
        "amount_kg",
    ])?;
    for s in stays {
        out.write_record([
            s.pass.to_string(),
            s.m.to_string(),
            s.n.to_string(),
            format!("{:.3}", s.from_m),
            format!("{:.3}", s.to_m),
            format!("{:.6}", s.area_ha),
            s.rate.to_string(),
            format!("{:.4}", s.amount_kg),
        ])?;
    }
    Ok(String::from_utf8(out.into_inner()?)?)
}

fn stays_geojson(setup: &JobSetup, origin: Origin, stays: &[Stay]) -> AppResult<String> {
    let grid = setup.field_grid()?;
    let features = stays
        .iter()
        .map(|s| {
            let mut ring: Vec<Vec<f64>> = swath(&grid, setup, s)
                .iter()
                .map(|p| {
                    let q = origin.to_lat_lon(*p);
                    vec![q.lon, q.lat]
                })
                .collect();
            ring.push(ring[0].clone());
            let properties = match serde_json::to_value(s) {
                Ok(serde_json::Value::Object(map)) => Some(map),
                _ => None,
            };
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
        foreign_members: None,
    };
    Ok(collection.to_string())
}

/// The ground a stay covered: the implement's swath over the stretch of its pass.
fn swath(grid: &FieldGrid, setup: &JobSetup, stay: &Stay) -> [LocalPoint; 4] {
    let d = setup.implement.working_width_m;
    let tan = grid.spec().lean_deg.to_radians().tan();
    let (x0, x1) = (d * f64::from(stay.pass), d * f64::from(stay.pass + 1));
    let direction = if stay.pass.is_multiple_of(2) {
        setup.start_direction
    } else {
        setup.start_direction.flipped()
    };
    let (y0, y1) = match direction {
        Direction::Forward => (stay.from_m, stay.to_m),
        Direction::Reverse => (
            grid.row_length_m() - stay.to_m,
            grid.row_length_m() - stay.from_m,
        ),
    };
    [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| LocalPoint { x, y: x * tan + y })
}
