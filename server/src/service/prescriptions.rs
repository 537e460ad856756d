//! A field's prescription: an upload checked whole and stored as a new version, and the
//! current one, kept parsed by [`crate::cache`].

use crate::db::{self, fields::FieldRow};
use crate::error::{AppError, AppResult};
use crate::state::AppState;
use axum::body::Bytes;
use serde::Serialize;
use std::sync::Arc;
use wheelgrid_core::prescription::{
    self, Asked, Prescription, Read, ReadError, Source, Summary, UploadFormat,
};

/// What a good upload answers.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "PrescriptionAnswer")]
pub(crate) struct UploadAnswer {
    /// The field.
    pub field_id: i64,
    /// `csv`, `json`, `geojson`, `shapefile` or `isoxml`.
    pub source_format: &'static str,
    /// Cells, minimum, maximum and mean rate, total product.
    pub summary: Summary,
    /// How many cells no zone or line of the upload gave a rate: they take the default.
    pub cells_from_default: usize,
    /// For a Shapefile or TaskData: the layer, the attribute, the coordinates and the
    /// overlaps.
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
    /// Its format, as its media type names it.
    pub format: UploadFormat,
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

impl Upload {
    /// What the request says beside the document, under the ceiling `max_rate`.
    fn asked(&self, max_rate: f64) -> Asked<'_> {
        Asked {
            unit: &self.unit,
            default_rate: self.default_rate,
            rate_field: self.rate_field.as_deref(),
            task: self.task.as_deref(),
            max_rate,
        }
    }
}

/// Whether an upload in `format` can be placed on `field`: 409 for GeoJSON, a Shapefile
/// or TaskData on a field with no origin, checked before the body is read.
pub(crate) fn check_placeable(field: &FieldRow, format: UploadFormat) -> AppResult<()> {
    if format.needs_origin() && field.origin().is_none() {
        return Err(no_origin(field.id));
    }
    Ok(())
}

fn no_origin(id: i64) -> AppError {
    AppError::Conflict(format!(
        "field {id} has no origin, so a GeoJSON, Shapefile or TaskData prescription cannot be \
         placed on it; give the field an origin (PUT /api/v1/fields/{id}) or upload CSV or JSON"
    ))
}

/// What a read that failed answers: 409, 413 or 422 with every bad line.
fn refused(field_id: i64, e: ReadError) -> AppError {
    match e {
        ReadError::NoOrigin(_) => no_origin(field_id),
        ReadError::TooLarge(m) => AppError::TooLarge(m),
        ReadError::Bad(lines) => AppError::from(lines),
    }
}

/// Checks an upload whole against the field's grid and stores it as the field's new
/// current version (unless it is a dry run, answered with its rates instead), or rejects
/// it with every bad line and leaves the stored one as it was. Parsing, placing polygons
/// and writing the document cost CPU in proportion to the field: an office thread does it.
pub(crate) async fn upload(
    state: &AppState,
    field: &FieldRow,
    upload: Upload,
) -> AppResult<UploadAnswer> {
    let (grid, origin, field_id) = (field.grid()?, field.origin(), field.id);
    let (max_rate, store) = (state.config.max_rate, upload.store);
    let (read, summary, document, rate_runs) = state
        .offload
        .run(move || {
            let asked = upload.asked(max_rate);
            let read =
                prescription::read(upload.format, &grid, origin.as_ref(), &upload.bytes, &asked)
                    .map_err(|e| refused(field_id, e))?;
            let summary = read.prescription.summary();
            let document = store.then(|| read.prescription.to_stored());
            let rate_runs = (!store).then(|| read.prescription.rate_runs());
            AppResult::Ok((read, summary, document, rate_runs))
        })
        .await??;
    let Read {
        format,
        prescription,
        source,
    } = read;
    if let Some(document) = document {
        let version =
            db::prescriptions::put(&state.db.write, field_id, &document, format.as_stored())
                .await?;
        crate::cache::keep(state, version, Arc::new(prescription));
    }
    Ok(UploadAnswer {
        field_id,
        source_format: format.as_stored(),
        cells_from_default: summary.cells - summary.explicit_cells,
        summary,
        source,
        stored: store,
        rate_runs,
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
