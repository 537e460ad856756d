//! Prescriptions kept parsed.
//!
//! A checked prescription of a 1,000,000-cell field takes a second to parse from its
//! stored JSON and tens of megabytes to hold. Versions never change once written, so a
//! parsed one is kept, keyed by its version (which also names its field), and shared by
//! every GET, page, export and job that needs it. The cache holds at most
//! [`MAX_ENTRIES`] versions and [`MAX_CELLS`] cells in all, dropping the least recently
//! used; parsing runs on an office thread.

use crate::db::{self, Corrupt, jobs::JobRow};
use crate::error::AppResult;
use crate::live::lock;
use crate::live::replay::JobSetup;
use crate::state::AppState;
use std::sync::{Arc, Mutex};
use wheelgrid_core::grid::FieldGrid;
use wheelgrid_core::prescription::Prescription;

/// The most versions kept.
pub(crate) const MAX_ENTRIES: usize = 16;
/// The most cells kept, over all versions (about 150 MB).
pub(crate) const MAX_CELLS: usize = 16_000_000;

/// Parsed prescription versions, most recently used last.
#[derive(Debug, Default)]
pub struct PrescriptionCache {
    entries: Mutex<Vec<(i64, Arc<Prescription>)>>,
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
