//! A job as the API and the pages show it: its view (what it is, where it is, the
//! warnings), its as-applied record, running here, on another server or finished.

use crate::db::jobs::{JobRow, JobStatus};
use crate::error::AppResult;
use crate::live::{BridgeStatus, FinishedJob, Press, replay};
use crate::state::AppState;
use replay::JobSetup;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use wheelgrid_core::grid::{ColumnShare, FieldGrid};
use wheelgrid_core::job::{JobState, Stay};
use wheelgrid_core::prescription::RateRaster;
use wheelgrid_core::units::{CellIndex, RateUnit};

/// A job in a list, and the head of its full view: what it is, not where it is.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct JobListItem {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// `running` or `finished`.
    pub state: JobStatus,
    /// Field.
    pub field_id: i64,
    /// Implement.
    pub implement_id: i64,
    /// Device.
    pub device_id: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Finished, ms since the epoch.
    pub finished_ms: Option<i64>,
    /// Archived (kept whole, out of the list's way), ms since the epoch.
    pub archived_ms: Option<i64>,
}

impl From<&JobRow> for JobListItem {
    fn from(r: &JobRow) -> JobListItem {
        JobListItem {
            id: r.id,
            name: r.name.clone(),
            state: r.state,
            field_id: r.field_id,
            implement_id: r.implement_id,
            device_id: r.device_id,
            created_ms: r.created_ms,
            finished_ms: r.finished_ms,
            archived_ms: r.archived_ms,
        }
    }
}

/// A job as the API answers it: the contract's live state plus what a page needs.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Job")]
pub(crate) struct JobView {
    /// Id, name, state, field, implement, device, created and finished.
    #[serde(flatten)]
    pub job: JobListItem,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient `u` applied to each sensor.
    pub coefficients: BTreeMap<String, f64>,
    /// The core's live state: phase, pass, direction, applying, distances, cell, rate,
    /// speed, flow, area and amount (its warnings are given below, with the server's).
    #[serde(flatten)]
    pub work: JobState,
    /// The columns under the implement on this pass and their shares of its width.
    pub span: Vec<ColumnShare>,
    /// How many stays the as-applied record has.
    pub stays: usize,
    /// Warnings, one per code: `outside_field`, `seq_gap`, `implausible_count`,
    /// `sensor_disagreement`, `key_ignored`, `rate_refused`, `bridge_offline`.
    pub warnings: Vec<JobWarning>,
    /// The bridge's connection.
    pub bridge: BridgeStatus,
    /// The last bridge message the state includes.
    pub seq: u64,
    /// When the server built this state, ms since the epoch: a page shows a state older
    /// than 2 s as stale.
    pub at_ms: i64,
    /// In the answer to a key press: what became of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub press: Option<Press>,
    /// A finished job's sealed record: its version and chain head (docs/method.md, "The
    /// chain"); absent while running, and until the record is first sealed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seal: Option<crate::service::seal::SealView>,
    /// The product the job spreads (`null`: it names none).
    pub product_id: Option<i64>,
    /// That product's name and contents.
    pub product: Option<crate::service::products::JobProduct>,
    /// The nutrients applied so far, in all and per hectare worked: from what the meter
    /// measured when the job measures, else from what was commanded (`null` without a
    /// product).
    pub nutrients: Option<wheelgrid_core::nutrients::Nutrients>,
    /// The latest version of the job's notes: text, who, when (`null`: none written).
    pub notes: Option<crate::service::notes::NotesView>,
}

/// A warning in a job's view: the core's, one per code, or the server's own.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[serde(untagged)]
pub(crate) enum JobWarning {
    /// The job's, as the core summarises them.
    Job(wheelgrid_core::job::WarningSummary),
    /// The running job's bridge is not heard.
    BridgeOffline(BridgeOffline),
}

/// The code of [`BridgeOffline`].
const BRIDGE_OFFLINE: &str = "bridge_offline";

/// A running job's bridge has not been heard for 5 s, shaped like the core's summaries.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct BridgeOffline {
    /// `bridge_offline`.
    pub code: &'static str,
    /// Always 1: it is the state now, not a count of events.
    pub count: u64,
    /// Always true.
    pub active: bool,
    /// Since when.
    pub latest: OfflineSince,
}

/// When a bridge was last heard.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct OfflineSince {
    /// `bridge_offline`.
    pub code: &'static str,
    /// When the last frame arrived, ms since the epoch.
    pub last_seen_ms: Option<i64>,
}

impl JobView {
    /// The view of a job's state.
    pub(crate) fn of(
        row: &JobRow,
        setup: &JobSetup,
        s: &JobState,
        stays: usize,
        seq: u64,
        bridge: BridgeStatus,
    ) -> JobView {
        let span = match setup.field_grid() {
            Ok(grid) => grid.span(s.pass, setup.implement.working_width_m),
            Err(_) => Vec::new(),
        };
        let mut work = s.clone();
        let mut warnings: Vec<JobWarning> = std::mem::take(&mut work.warnings)
            .into_iter()
            .map(JobWarning::Job)
            .collect();
        if row.state == JobStatus::Running && !bridge.online {
            warnings.push(JobWarning::BridgeOffline(BridgeOffline {
                code: BRIDGE_OFFLINE,
                count: 1,
                active: true,
                latest: OfflineSince {
                    code: BRIDGE_OFFLINE,
                    last_seen_ms: bridge.last_seen_ms,
                },
            }));
        }
        JobView {
            job: JobListItem::from(row),
            calibration_id: row.calibration_id,
            coefficients: setup.coefficients.clone(),
            work,
            span,
            stays,
            warnings,
            bridge,
            seq,
            at_ms: crate::db::now_ms(),
            press: None,
            seal: None,
            product_id: None,
            product: None,
            nutrients: None,
            notes: None,
        }
    }
}

/// A job running here: its view, if it is.
pub(crate) fn running_view(state: &AppState, job_id: i64) -> Option<JobView> {
    state.hub.running(job_id, |live| {
        let bridge = state.hub.device_status(live.row.device_id);
        JobView::of(
            &live.row,
            &live.setup,
            &live.job.state(),
            live.job.stays().len(),
            live.last_seq,
            bridge,
        )
    })
}

/// A finished job, computed from the log once (on an office thread) and kept.
pub(crate) async fn finished(state: &AppState, row: &JobRow) -> AppResult<Arc<FinishedJob>> {
    // Kept while its setup holds: another server may have recomputed it since.
    if let Some(done) = state.hub.finished_cached(row.id)
        && done.row.setup == row.setup
    {
        return Ok(done);
    }
    let setup = row.setup()?;
    let prescription = crate::cache::job_prescription(state, row, &setup).await?;
    let config = setup.config(&prescription, state.config.max_rate)?;
    let replayed =
        replay::replay_offloaded(&state.db, &state.offload, config, row, row.last_log_id).await?;
    let mut job = replayed.job;
    job.finish();
    let done = Arc::new(FinishedJob {
        row: row.clone(),
        state: job.state(),
        stays: job.stays().to_vec(),
        setup,
    });
    state.hub.keep_finished(row.id, Some(done.clone()));
    Ok(done)
}

/// Any job's view, with its product, nutrients and notes.
pub(crate) async fn view(state: &AppState, row: &JobRow) -> AppResult<JobView> {
    let view = bare_view(state, row).await?;
    with_records(state, row, view).await
}

/// A job's view with what the database adds to its state: the product it spreads, the
/// nutrients applied (a finished job's from its record's totals, a running job's from
/// its live totals) and the latest notes.
pub(crate) async fn with_records(
    state: &AppState,
    row: &JobRow,
    mut view: JobView,
) -> AppResult<JobView> {
    use crate::service::products;
    let finished = if view.job.state == JobStatus::Finished {
        Some(products::record_totals(state, row).await?)
    } else {
        None
    };
    let spread = match &finished {
        Some((_, unit)) => products::spread_with(state, row, unit).await?,
        None => products::spread_of(state, row).await?,
    };
    if let Some(spread) = spread {
        let totals = match finished {
            Some((totals, _)) => totals,
            None => products::totals_of_state(&view.work),
        };
        view.product_id = Some(spread.product.id);
        view.nutrients = spread.of_totals(&totals);
        view.product = Some(products::JobProduct::from(&spread.product));
    }
    view.notes = crate::service::notes::latest(state, row.id).await?;
    Ok(view)
}

/// Any job's view, as its state alone gives it.
async fn bare_view(state: &AppState, row: &JobRow) -> AppResult<JobView> {
    if row.state == JobStatus::Running {
        if let Some(view) = running_view(state, row.id) {
            return Ok(view);
        }
        if let Some(view) = state.placement.running_view(state, row).await? {
            return Ok(view);
        }
    }
    let done = finished(state, row).await?;
    let bridge = state.hub.device_status(row.device_id);
    let seq = 0;
    // The finished record is kept whole, but archiving changes the row after it.
    let kept = JobRow {
        archived_ms: row.archived_ms,
        ..done.row.clone()
    };
    let mut view = JobView::of(
        &kept,
        &done.setup,
        &done.state,
        done.stays.len(),
        seq,
        bridge,
    );
    view.seal = crate::service::seal::view(state, row).await?;
    Ok(view)
}

/// A job's as-applied record: a running job's copied, a finished job's the one kept
/// (a 400 ha job's is a million stays, not to be copied for every reader).
pub(crate) enum Record {
    /// Copied from a running job.
    Copied(Vec<Stay>),
    /// A finished job's, shared.
    Kept(Arc<FinishedJob>),
}

impl std::ops::Deref for Record {
    type Target = [Stay];

    fn deref(&self) -> &[Stay] {
        match self {
            Record::Copied(stays) => stays,
            Record::Kept(done) => &done.stays,
        }
    }
}

/// Any job's as-applied record.
pub(crate) async fn stays(state: &AppState, row: &JobRow) -> AppResult<Record> {
    if row.state == JobStatus::Running {
        if let Some(stays) = state.hub.running(row.id, |live| live.job.stays().to_vec()) {
            return Ok(Record::Copied(stays));
        }
        if let Some(stays) = state.placement.running_stays(state, row).await? {
            return Ok(Record::Copied(stays));
        }
    }
    Ok(Record::Kept(finished(state, row).await?))
}

/// The as-applied record cell by cell, in few bytes, for drawing a job of any size (its
/// stays are some 280 bytes each in JSON: a finished 400 ha job is about a million).
/// Each figure is a [`RateRaster`], `null` where no stay is.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct CellRecord {
    /// The stays the record holds.
    pub stays: usize,
    /// The area worked over the cell's area, to 0.01 (above 1 where passes overlapped).
    pub worked: RateRaster,
    /// The product applied over the area worked, in the prescription's unit, to 0.01.
    pub applied: RateRaster,
    /// What the meter measured over the area it measured, to 0.01; absent for a job
    /// without a meter and a catch test.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured: Option<RateRaster>,
    /// 1 where some stay was not commanded (the controller held another rate), else 0,
    /// and `null` where no stay is.
    pub held: RateRaster,
}

/// Job `row`'s [`CellRecord`]; with `before_pass`, of the passes before that one alone.
/// A running job's stays are added up where they are, under its lock, rather than
/// copied out (a million of them would hold its next command up for longer); a
/// finished job's on an office thread; the figures are written on one.
pub(crate) async fn cell_record(
    state: &AppState,
    row: &JobRow,
    before_pass: Option<u32>,
) -> AppResult<CellRecord> {
    let setup = row.setup()?;
    let grid = setup.field_grid()?;
    let unit = crate::cache::job_prescription(state, row, &setup)
        .await?
        .unit()
        .to_string();
    let live = (row.state == JobStatus::Running)
        .then(|| {
            state.hub.running(row.id, |live| {
                Sums::of(&grid, live.job.stays(), before_pass)
            })
        })
        .flatten();
    let sums = match live {
        Some(sums) => sums,
        None => {
            let stays = stays(state, row).await?;
            let grid = grid.clone();
            state
                .offload
                .run(move || Sums::of(&grid, &stays, before_pass))
                .await?
        }
    };
    state.offload.run(move || sums.record(&grid, &unit)).await
}

/// A record's stays added up cell by cell (offsets of [`FieldGrid::cell_offset`]).
struct Sums {
    stays: usize,
    area_ha: Vec<f64>,
    amount: Vec<f64>,
    metered_ha: Vec<f64>,
    measured: Vec<f64>,
    /// 1 where a stay was not commanded, 0 where all were, NaN where none is.
    held: Vec<f64>,
    metered: bool,
}

impl Sums {
    fn of(grid: &FieldGrid, stays: &[Stay], before_pass: Option<u32>) -> Sums {
        let cells = grid.cell_count();
        let mut sums = Sums {
            stays: 0,
            area_ha: vec![0.0; cells],
            amount: vec![0.0; cells],
            metered_ha: vec![0.0; cells],
            measured: vec![0.0; cells],
            held: vec![f64::NAN; cells],
            metered: false,
        };
        for s in stays
            .iter()
            .filter(|s| before_pass.is_none_or(|p| s.pass < p))
        {
            sums.stays += 1;
            let Some(c) = grid.cell_offset(CellIndex { m: s.m, n: s.n }) else {
                continue;
            };
            sums.area_ha[c] += s.area_ha;
            sums.amount[c] += s.amount_kg;
            if let Some(kg) = s.measured_kg {
                sums.metered = true;
                sums.metered_ha[c] += s.area_ha;
                sums.measured[c] += kg;
            }
            sums.held[c] = if !s.commanded || sums.held[c] == 1.0 {
                1.0
            } else {
                0.0
            };
        }
        sums
    }

    fn record(&self, grid: &FieldGrid, unit: &str) -> CellRecord {
        let to_hundredths = |x: f64| (x * 100.0).round() / 100.0;
        let rate_unit = RateUnit::of(unit);
        let per_area = |amounts: &[f64], ha: &[f64]| -> Vec<f64> {
            amounts
                .iter()
                .zip(ha)
                .map(|(amount, h)| {
                    if *h > 0.0 {
                        to_hundredths(rate_unit.rate_of(*amount, *h))
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        };
        let cell_ha = grid.cell_area_ha();
        let worked: Vec<f64> = self
            .area_ha
            .iter()
            .zip(&self.held)
            .map(|(a, h)| {
                if h.is_nan() {
                    f64::NAN
                } else {
                    to_hundredths(a / cell_ha)
                }
            })
            .collect();
        let spec = grid.spec();
        let raster = |cells: &[f64], unit: &str| {
            RateRaster::of(spec.cells_along, spec.cells_across, unit, cells)
        };
        CellRecord {
            stays: self.stays,
            worked: raster(&worked, ""),
            applied: raster(&per_area(&self.amount, &self.area_ha), unit),
            measured: self
                .metered
                .then(|| raster(&per_area(&self.measured, &self.metered_ha), unit)),
            held: raster(&self.held, ""),
        }
    }
}

/// The stays of pass `pass` (counted from 0) alone, in order.
pub(crate) async fn stays_of_pass(state: &AppState, row: &JobRow, pass: u32) -> AppResult<Record> {
    let of_pass = |stays: &[Stay]| {
        stays
            .iter()
            .filter(|s| s.pass == pass)
            .cloned()
            .collect::<Vec<_>>()
    };
    if row.state == JobStatus::Running
        && let Some(stays) = state.hub.running(row.id, |live| of_pass(live.job.stays()))
    {
        return Ok(Record::Copied(stays));
    }
    Ok(Record::Copied(of_pass(&stays(state, row).await?)))
}
