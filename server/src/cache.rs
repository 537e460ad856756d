//! Prescriptions kept parsed.
//!
//! A checked prescription of a 1,000,000-cell field takes a second to parse from its
//! stored JSON and tens of megabytes to hold. Versions never change once written, so a
//! parsed one is kept, keyed by its version (which also names its field), and shared by
//! every GET, page, export and job that needs it. The cache holds at most
//! [`MAX_ENTRIES`] versions and [`MAX_CELLS`] cells in all, dropping the least recently
//! used; parsing runs on an office thread.
//!
//! A version's download (its JSON upload form, or CSV) is kept too, written once and
//! shared by every reader as the same buffer: forty clients fetching a 31 MB prescription
//! hold one copy, not forty (docs/security.md, V5/V13). At most [`MAX_ANSWER_BYTES`] of
//! them are kept, and one is written at a time, so readers arriving together wait for
//! the first one's copy instead of each writing their own.

use crate::db::{self, Corrupt, jobs::JobRow};
use crate::error::AppResult;
use crate::live::lock;
use crate::live::replay::JobSetup;
use crate::state::AppState;
use axum::body::Bytes;
use std::sync::{Arc, Mutex};
use wheelgrid_core::grid::FieldGrid;
use wheelgrid_core::prescription::Prescription;

/// The most versions kept.
pub(crate) const MAX_ENTRIES: usize = 16;
/// The most cells kept, over all versions (about 150 MB).
pub(crate) const MAX_CELLS: usize = 16_000_000;

/// The most bytes of written downloads kept, over all versions and formats.
pub(crate) const MAX_ANSWER_BYTES: usize = 128 * 1024 * 1024;

/// Parsed prescription versions, most recently used last, and their downloads.
#[derive(Debug, Default)]
pub struct PrescriptionCache {
    entries: Mutex<Vec<(i64, Arc<Prescription>)>>,
    /// Written downloads by version and format, most recently used last.
    answers: Mutex<Vec<((i64, Download), Bytes)>>,
    /// Held while a download is written, so only one is written at a time.
    writing: tokio::sync::Mutex<()>,
}

/// The formats a prescription is downloaded in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Download {
    /// What `PUT` takes as `application/json`.
    Json,
    /// One line a cell.
    Csv,
    /// Every cell's rate in few bytes, for drawing ([`Prescription::raster`]).
    Raster,
}

impl PrescriptionCache {
    fn get(&self, version_id: i64) -> Option<Arc<Prescription>> {
        let mut entries = lock(&self.entries);
        let i = entries.iter().position(|(v, _)| *v == version_id)?;
        let entry = entries.remove(i);
        let found = entry.1.clone();
        entries.push(entry);
        Some(found)
    }

    fn put(&self, version_id: i64, prescription: Arc<Prescription>) {
        let mut entries = lock(&self.entries);
        entries.retain(|(v, _)| *v != version_id);
        entries.push((version_id, prescription));
        let cells = |e: &[(i64, Arc<Prescription>)]| {
            e.iter().map(|(_, p)| p.grid().cell_count()).sum::<usize>()
        };
        while entries.len() > MAX_ENTRIES || (entries.len() > 1 && cells(&entries) > MAX_CELLS) {
            entries.remove(0);
        }
    }
}

impl PrescriptionCache {
    fn answer(&self, key: (i64, Download)) -> Option<Bytes> {
        let mut answers = lock(&self.answers);
        let i = answers.iter().position(|(k, _)| *k == key)?;
        let entry = answers.remove(i);
        let found = entry.1.clone();
        answers.push(entry);
        Some(found)
    }

    fn keep_answer(&self, key: (i64, Download), bytes: Bytes) {
        let mut answers = lock(&self.answers);
        answers.retain(|(k, _)| *k != key);
        answers.push((key, bytes));
        let total = |a: &[((i64, Download), Bytes)]| a.iter().map(|(_, b)| b.len()).sum::<usize>();
        while answers.len() > 1 && total(&answers) > MAX_ANSWER_BYTES {
            answers.remove(0);
        }
    }
}

/// The download of a version in `format`: the kept one, or written now on an office
/// thread (one at a time) and kept.
pub(crate) async fn download(
    state: &AppState,
    version_id: i64,
    prescription: Arc<Prescription>,
    format: Download,
) -> AppResult<Bytes> {
    let key = (version_id, format);
    if let Some(found) = state.prescriptions.answer(key) {
        return Ok(found);
    }
    let _writing = state.prescriptions.writing.lock().await;
    // Another reader may have written it while this one waited.
    if let Some(found) = state.prescriptions.answer(key) {
        return Ok(found);
    }
    // A million cells are 25 MB of JSON: written on an office thread.
    let bytes = state
        .offload
        .run(move || -> anyhow::Result<Bytes> {
            Ok(Bytes::from(match format {
                Download::Csv => prescription.to_csv().into_bytes(),
                Download::Json => serde_json::to_vec(&*prescription)?,
                Download::Raster => serde_json::to_vec(&prescription.raster())?,
            }))
        })
        .await??;
    state.prescriptions.keep_answer(key, bytes.clone());
    Ok(bytes)
}

/// A stored version, parsed and checked against `grid`.
pub(crate) async fn version(
    state: &AppState,
    version_id: i64,
    grid: &FieldGrid,
) -> AppResult<Arc<Prescription>> {
    if let Some(found) = state.prescriptions.get(version_id)
        && found.fits(grid)
    {
        return Ok(found);
    }
    let row = db::prescriptions::version(&state.db.read, version_id)
        .await?
        .ok_or_else(|| Corrupt::new("prescription version", version_id, "missing"))?;
    let grid = grid.clone();
    // Stored documents were checked against the ceiling when they were uploaded; a lower
    // ceiling since does not unmake them (the job refuses such rates as it meters).
    let parsed = state
        .offload
        .run(move || Prescription::from_stored(&grid, row.document.as_bytes()))
        .await?
        .map_err(|e| Corrupt::new("prescription version", version_id, e))?;
    let parsed = Arc::new(parsed);
    state.prescriptions.put(version_id, parsed.clone());
    Ok(parsed)
}

/// A field's current prescription and its version, if it has one.
pub(crate) async fn current(
    state: &AppState,
    field_id: i64,
    grid: &FieldGrid,
) -> AppResult<Option<(i64, Arc<Prescription>)>> {
    let Some(current) = db::prescriptions::current(&state.db.read, field_id).await? else {
        return Ok(None);
    };
    let parsed = version(state, current.version_id, grid).await?;
    Ok(Some((current.version_id, parsed)))
}

/// Keeps a version just stored, so its first use does not parse it again.
pub(crate) fn keep(state: &AppState, version_id: i64, prescription: Arc<Prescription>) {
    state.prescriptions.put(version_id, prescription);
}

/// The prescription a job is computed with.
pub(crate) async fn job_prescription(
    state: &AppState,
    row: &JobRow,
    setup: &JobSetup,
) -> AppResult<Arc<Prescription>> {
    let version_id = row
        .prescription_version_id
        .ok_or_else(|| Corrupt::new("job", row.id, "names no prescription version"))?;
    version(state, version_id, &setup.field_grid()?).await
}
