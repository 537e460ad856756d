//! A field's prescription: an upload checked whole and stored as a new version, and the
//! current one, kept parsed by [`crate::cache`].

use crate::db::{self, fields::FieldRow};
use crate::error::{AppError, AppResult};
use crate::state::AppState;
use axum::body::Bytes;
use serde::Serialize;
use std::sync::Arc;
use wheelgrid_core::prescription::isoxml::parse_taskdata;
use wheelgrid_core::prescription::shapefile::{FormatError, Read, Source, parse_shapefile_zip};
use wheelgrid_core::prescription::{self, Prescription, Summary};
use wheelgrid_core::prescription_geojson::parse_geojson;

/// What a good upload answers.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "PrescriptionAnswer")]
pub(crate) struct UploadAnswer {
    /// The field.
    pub field_id: i64,
    /// `csv`, `json`, `geojson` or `shapefile`.
    pub source_format: &'static str,
    /// Cells, minimum, maximum and mean rate, total product.
    pub summary: Summary,
    /// How many cells no zone or line of the upload gave a rate: they take the default.
    pub cells_from_default: usize,
    /// For a Shapefile: the layer, the attribute, the coordinates and the overlaps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<Source>,
    /// Whether it is now the field's prescription (`false` for a dry run).
    pub stored: bool,
    /// A dry run's every cell rate, as runs of equal rates `[count, rate]` row-major by
    /// `m` then `n`: what a preview draws.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_runs: Option<Vec<(usize, f64)>>,
}

/// An upload, as read.
#[derive(Debug, Clone)]
pub(crate) struct Upload {
    /// `csv`, `json` or `geojson`.
    pub format: &'static str,
    /// The rates' unit, for formats that carry none.
    pub unit: String,
    /// The rate of cells the upload leaves out, for formats that carry none.
    pub default_rate: f64,
    /// The document.
    pub bytes: Bytes,
    /// Store it (`false`: check it and answer its preview only).
    pub store: bool,
    /// The Shapefile attribute holding the rate, when named.
    pub rate_field: Option<String>,
    /// The TaskData task to read, when named.
    pub task: Option<String>,
}

/// Whether an upload in `format` can be placed on `field`: 409 for GeoJSON or a
/// Shapefile on a field with no origin, checked before the body is read.
pub(crate) fn check_placeable(field: &FieldRow, format: &str) -> AppResult<()> {
    let named = match format {
        "geojson" => "a GeoJSON",
        "zip" => "a Shapefile or TaskData",
        "isoxml" => "a TaskData",
        _ => return Ok(()),
    };
    if field.origin().is_none() {
        let id = field.id;
        return Err(AppError::Conflict(format!(
            "field {id} has no origin, so {named} prescription cannot be placed on it; give the field an origin \
             (PUT /api/v1/fields/{id}) or upload CSV or JSON"
        )));
    }
    Ok(())
}

/// Checks an upload whole against the field's grid and stores it as the field's new
/// current version (unless it is a dry run, answered with its rates instead), or rejects
/// it with every bad line and leaves the stored one as it was. Parsing, placing polygons and writing the document cost CPU in proportion to
/// the field: an office thread does it.
pub(crate) async fn upload(
    state: &AppState,
    field: &FieldRow,
    upload: Upload,
) -> AppResult<UploadAnswer> {
    let grid = field.grid()?;
    let max_rate = state.config.max_rate;
    let origin = field.origin();
    let Upload {
        format,
        unit,
        default_rate,
        bytes,
        store,
        rate_field,
        task,
    } = upload;
    // A zip is a Shapefile unless it holds TaskData.
    let format = match format {
        "zip"
            if wheelgrid_core::archive::holds(&bytes, "TASKDATA/TASKDATA.XML")
                || wheelgrid_core::archive::holds(&bytes, "TASKDATA.XML") =>
        {
            "isoxml"
        }
        "zip" => "shapefile",
        other => other,
    };
    let read = |result: Result<Read, FormatError>| match result {
        Ok(read) => Ok((read.prescription, Some(read.source))),
        Err(FormatError::TooLarge(m)) => Err(AppError::TooLarge(m)),
        Err(FormatError::Bad(lines)) => Err(AppError::from(lines)),
    };
    let (parsed, document, summary, source) = state
        .offload
        .run(
            move || -> AppResult<(Prescription, String, Summary, Option<Source>)> {
                let (parsed, source) = match (format, origin) {
                    ("csv", _) => (
                        prescription::parse_csv(&grid, &bytes, &unit, default_rate, max_rate)?,
                        None,
                    ),
                    ("geojson", Some(origin)) => (
                        parse_geojson(&grid, &origin, &bytes, &unit, default_rate, max_rate)?,
                        None,
                    ),
                    ("shapefile", Some(origin)) => read(parse_shapefile_zip(
                        &grid,
                        &origin,
                        &bytes,
                        rate_field.as_deref(),
                        &unit,
                        default_rate,
                        max_rate,
                    ))?,
                    ("isoxml", Some(origin)) => {
                        let zipped = bytes.starts_with(b"PK");
                        read(parse_taskdata(
                            &grid,
                            &origin,
                            &bytes,
                            zipped,
                            task.as_deref(),
                            max_rate,
                        ))?
                    }
                    _ => (prescription::parse_json(&grid, &bytes, max_rate)?, None),
                };
                let document = parsed.to_stored();
                let summary = parsed.summary();
                Ok((parsed, document, summary, source))
            },
        )
        .await??;
    let cells_from_default = summary.cells - summary.explicit_cells;
    if !store {
        let rate_runs = state.offload.run(move || parsed.rate_runs()).await?;
        return Ok(UploadAnswer {
            field_id: field.id,
            source_format: format,
            summary,
            cells_from_default,
            source,
            stored: false,
            rate_runs: Some(rate_runs),
        });
    }
    let version = db::prescriptions::put(&state.db.write, field.id, &document, format).await?;
    crate::cache::keep(state, version, Arc::new(parsed));
    Ok(UploadAnswer {
        field_id: field.id,
        source_format: format,
        summary,
        cells_from_default,
        source,
        stored: true,
        rate_runs: None,
    })
}

/// The current prescription of a field, parsed (kept parsed by [`crate::cache`]).
pub(crate) async fn load(state: &AppState, field_id: i64) -> AppResult<Option<Arc<Prescription>>> {
    let field = crate::service::fields::load(state, field_id).await?;
    let grid = field.grid()?;
    Ok(crate::cache::current(state, field_id, &grid)
        .await?
        .map(|(_, p)| p))
}
