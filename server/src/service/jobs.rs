//! Jobs: the requests that start, key and recompute one (done as office work,
//! `crate::office`), the coefficient policy they share, archiving, and what a log writer
//! takes up at start.

use crate::db::{self, jobs::JobRow, jobs::JobSetup, jobs::JobStatus};
use crate::error::{AppError, AppResult};
use crate::service::calibrations;
use crate::service::job_view::{self, JobView};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::agronomy::Agronomy;
use wheelgrid_core::calibration::MAX_COEFFICIENT;
use wheelgrid_core::job::Stay;
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::units::{Direction, Key};
use wheelgrid_core::validate::Checker;

/// A new job.
///
/// A coefficient and a calibration given together are refused; the schema says so.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "JobInput", extend("not" = {
    "required": ["coefficient", "calibration_id"],
    "properties": {"coefficient": {"type": "number"}, "calibration_id": {"type": "integer"}}
}))]
pub(crate) struct JobBody {
    /// Name.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// The field to work.
    pub field_id: i64,
    /// The implement working it.
    pub implement_id: i64,
    /// The device (bridge) on the implement.
    pub device_id: i64,
    /// The coefficient `u` for every sensor (0 when neither this nor a calibration is given).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = -wheelgrid_core::calibration::MAX_COEFFICIENT, "exclusiveMaximum" = wheelgrid_core::calibration::MAX_COEFFICIENT))]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use instead.
    #[serde(default)]
    pub calibration_id: Option<i64>,
    /// The first pass's direction, `forward` when not given.
    #[serde(default)]
    pub start_direction: Option<Direction>,
    /// The product it spreads (optional), whose contents give the record's nutrients. A
    /// prescription per volume needs a liquid product with its density.
    #[serde(default)]
    pub product_id: Option<i64>,
}

/// A key pressed from the office or a cab page.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "KeyPress")]
pub(crate) struct KeyBody {
    /// `pass_start`, `pass_end`, `pause`, `resume` or `marker`.
    pub key: Key,
    /// The client's id for this press (1 to 64 characters): a press repeated with the
    /// same id is applied once, so a page on a flaky link may retry until it hears back.
    #[serde(default)]
    #[schemars(length(min = 1, max = MAX_PRESS_ID_CHARS))]
    pub id: Option<String>,
    /// When the key was pressed, ms since the Unix epoch on the server's clock (a cab
    /// page sends its own clock corrected by its measured offset to the server's). A press
    /// that reaches the job after the implement moved on is placed where the implement
    /// was then; without it, the press counts where it arrives.
    #[serde(default)]
    pub pressed_at_ms: Option<i64>,
}

/// The longest press id.
pub(crate) const MAX_PRESS_ID_CHARS: usize = 64;

/// Archiving a job or bringing it back.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Archive")]
pub(crate) struct ArchiveBody {
    /// `true` to archive, `false` to bring it back to the list.
    pub archived: bool,
}

/// Archives a finished job or brings it back. A running job is 409: finish it first.
pub(crate) async fn archive(state: &AppState, id: i64, body: ArchiveBody) -> AppResult<JobView> {
    let row = load(state, id).await?;
    if row.state == JobStatus::Running {
        return Err(AppError::Conflict(format!(
            "job {id} is still running; finish it first (POST /api/v1/jobs/{id}/finish, or Finish job on its live map)"
        )));
    }
    db::jobs::set_archived(&state.db.write, id, body.archived).await?;
    let row = db::jobs::get(&state.db.write, id)
        .await?
        .ok_or_else(|| AppError::not_found("job", id))?;
    job_view::view(state, &row).await
}

/// Another correction to recompute with: a coefficient or a calibration, exactly one of
/// them, as the schema says.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "Recompute", extend("oneOf" = [
    {"required": ["coefficient"], "properties": {"coefficient": {"type": "number"}}},
    {"required": ["calibration_id"], "properties": {"calibration_id": {"type": "integer"}}}
]))]
pub(crate) struct RecomputeBody {
    /// A coefficient for every sensor.
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = -wheelgrid_core::calibration::MAX_COEFFICIENT, "exclusiveMaximum" = wheelgrid_core::calibration::MAX_COEFFICIENT))]
    pub coefficient: Option<f64>,
    /// A calibration whose coefficients to use.
    #[serde(default)]
    pub calibration_id: Option<i64>,
}

/// The coefficient of a job's primary sensor, the one that positions it.
pub(crate) fn primary_coefficient(setup: &JobSetup) -> f64 {
    setup
        .coefficients
        .get(&setup.implement.primary_sensor)
        .copied()
        .unwrap_or(0.0)
}

/// One side of a recompute's preview: a correction and the record it gives.
pub(crate) struct RecordSide<'a> {
    /// The calibration the coefficients came from.
    pub calibration_id: Option<i64>,
    /// The primary sensor's coefficient.
    pub coefficient: f64,
    /// The as-applied record.
    pub stays: &'a [Stay],
}

/// A job's record under one correction, judged against its prescription.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct RecordSummary {
    /// The calibration the coefficients came from (none: a coefficient given).
    pub calibration_id: Option<i64>,
    /// The slip coefficient `u` of the sensor that positions the job.
    pub coefficient: f64,
    /// Cells worked at least once.
    pub cells_worked: usize,
    /// Cells due product that were never worked.
    pub cells_missed: usize,
    /// Cells worked whose rate was more than 10 % off their prescribed rate.
    pub cells_off: usize,
    /// The area worked, hectares.
    pub worked_ha: f64,
    /// The product applied, in the prescription's product unit.
    pub applied: f64,
    /// The product the prescription asks for on the area worked.
    pub prescribed_worked: f64,
}

impl RecordSummary {
    fn of(side: &RecordSide<'_>, agronomy: &Agronomy) -> RecordSummary {
        RecordSummary {
            calibration_id: side.calibration_id,
            coefficient: side.coefficient,
            cells_worked: agronomy.cells_worked,
            cells_missed: agronomy.missed.len(),
            cells_off: agronomy
                .worked
                .iter()
                .filter(|c| {
                    c.prescribed_rate > 0.0
                        && ((c.applied_rate - c.prescribed_rate) / c.prescribed_rate).abs() > 0.1
                })
                .count(),
            worked_ha: agronomy.worked_ha,
            applied: agronomy.applied,
            prescribed_worked: agronomy.prescribed_worked,
        }
    }
}

/// What a recompute would change, before it replaces anything: the record as it is and
/// as it would be.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "RecomputePreview")]
pub(crate) struct RecomputePreview {
    /// The record as it is.
    pub current: RecordSummary,
    /// The record recomputed.
    pub recomputed: RecordSummary,
    /// The product's unit (`kg`).
    pub product_unit: String,
    /// Cells whose product would change by more than 1 % (or that only one of the two
    /// records worked).
    pub cells_changed: usize,
}

impl RecomputePreview {
    /// The two records, judged against `prescription`.
    pub(crate) fn of(
        prescription: &Prescription,
        current: RecordSide<'_>,
        recomputed: RecordSide<'_>,
    ) -> RecomputePreview {
        let (before, after) = (
            Agronomy::of(prescription, current.stays),
            Agronomy::of(prescription, recomputed.stays),
        );
        let product = |a: &Agronomy| -> BTreeMap<(u32, u32), f64> {
            a.worked.iter().map(|c| ((c.m, c.n), c.applied)).collect()
        };
        let (was, will) = (product(&before), product(&after));
        let changed = |cell: &(u32, u32)| match (was.get(cell), will.get(cell)) {
            (Some(a), Some(b)) => (a - b).abs() > 0.01 * a.abs().max(b.abs()),
            _ => true,
        };
        let cells_changed = was
            .keys()
            .chain(will.keys().filter(|c| !was.contains_key(*c)));
        RecomputePreview {
            product_unit: before.product_unit.clone(),
            cells_changed: cells_changed.filter(|c| changed(c)).count(),
            current: RecordSummary::of(&current, &before),
            recomputed: RecordSummary::of(&recomputed, &after),
        }
    }
}

/// One job row, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<JobRow> {
    db::jobs::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("job", id))
}

/// The coefficients a job gets: a calibration's, one for all sensors, or none; and the
/// residual error per metre of the primary sensor the calibration leaves (0 when not
/// known), which the job's `uncertainty_m` grows by.
pub(crate) async fn coefficients(
    state: &AppState,
    c: &mut Checker,
    implement_id: i64,
    sensors: &[String],
    primary: &str,
    coefficient: Option<f64>,
    calibration_id: Option<i64>,
) -> AppResult<(BTreeMap<String, f64>, f64)> {
    let unknown = |map| Ok((map, 0.0));
    match (coefficient, calibration_id) {
        (Some(_), Some(_)) => {
            c.problem(
                "calibration_id",
                "give either coefficient or calibration_id, not both",
            );
            unknown(BTreeMap::new())
        }
        (Some(u), None) => {
            if !u.is_finite() || u.abs() >= MAX_COEFFICIENT {
                c.problem(
                    "coefficient",
                    format!("must be a fraction within ±{MAX_COEFFICIENT} (0.038 for 3.8 %)"),
                );
            }
            unknown(sensors.iter().map(|s| (s.clone(), u)).collect())
        }
        (None, Some(id)) => {
            let Some(row) = db::calibrations::get(&state.db.read, id).await? else {
                c.conflict("calibration_id", format!("no calibration with id {id}"));
                return unknown(BTreeMap::new());
            };
            if row.implement_id != implement_id {
                c.conflict(
                    "calibration_id",
                    format!(
                        "calibration {id} was measured with implement {}, not {implement_id}",
                        row.implement_id
                    ),
                );
                return unknown(BTreeMap::new());
            }
            let report = calibrations::view(state, id).await?.report;
            let mut out = BTreeMap::new();
            for sensor in sensors {
                // What the stored runs give: a conflict with what is stored, as the body
                // itself is good.
                match report.sensors.get(sensor).and_then(|s| s.coefficient) {
                    Some(u) if !u.is_finite() || u.abs() >= MAX_COEFFICIENT => c.conflict(
                        "calibration_id",
                        format!(
                            "calibration {id} gives {sensor} a coefficient of {}, outside ±{MAX_COEFFICIENT}: \
                             a reading is probably wrong; correct or remove that run",
                            wheelgrid_core::validate::number(u)
                        ),
                    ),
                    Some(u) => {
                        out.insert(sensor.clone(), u);
                    }
                    None => c.conflict(
                        "calibration_id",
                        format!("calibration {id} has no coefficient for {sensor} yet: add a run"),
                    ),
                }
            }
            let residual = report
                .sensors
                .get(primary)
                .and_then(|s| s.residual_per_m())
                .unwrap_or(0.0);
            Ok((out, residual))
        }
        (None, None) => unknown(sensors.iter().map(|s| (s.clone(), 0.0)).collect()),
    }
}

/// The running jobs (with what each is computed with) and live calibration runs, of one
/// device or of all: what a log writer takes up when it starts or takes a lease.
pub(crate) async fn running_on(
    state: &AppState,
    device_id: Option<i64>,
) -> AppResult<(
    Vec<(JobRow, JobSetup, wheelgrid_core::job::JobConfig)>,
    Vec<(crate::db::calibrations::LiveRow, Implement)>,
)> {
    let log = state.db.clone();
    let (running, live_runs) = tokio::task::spawn_blocking(move || {
        let reader = log.log_reader(None)?;
        crate::db::log::LogResult::Ok((
            crate::db::jobs::running_now(&reader, device_id)?,
            crate::db::calibrations::live_now(&reader, device_id)?,
        ))
    })
    .await
    .map_err(anyhow::Error::from)??;
    let mut jobs = Vec::new();
    for row in running {
        let setup = row.setup()?;
        let prescription = crate::cache::job_prescription(state, &row, &setup).await?;
        let config = setup.config(&prescription, state.config.max_rate)?;
        jobs.push((row, setup, config));
    }
    let mut runs = Vec::new();
    for live in live_runs {
        let implement = calibrations::implement_of(&state.db, live.calibration_id).await?;
        runs.push((live, implement));
    }
    Ok((jobs, runs))
}
