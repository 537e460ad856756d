//! Implements: `/api/v1/implements`.

use crate::db::{self, implements::ImplementRow, implements::NewImplement};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, Id};
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec, SensorSpec};
use wheelgrid_core::validate::{Checker, Invalid};

/// An implement as clients send it.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "ImplementInput")]
pub(crate) struct ImplementBody {
    /// What the farm calls it.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// `d`.
    #[schemars(range(max = wheelgrid_core::odometry::MAX_WORKING_WIDTH_M), extend("exclusiveMinimum" = 0))]
    pub working_width_m: f64,
    /// `D`.
    #[schemars(range(max = wheelgrid_core::odometry::MAX_WHEEL_DIAMETER_M), extend("exclusiveMinimum" = 0))]
    pub wheel_diameter_m: f64,
    /// The sensors on the wheel.
    #[schemars(length(min = 1, max = wheelgrid_core::odometry::MAX_SENSORS))]
    pub sensors: Vec<SensorSpec>,
    /// The sensor that positions the implement; the first sensor when not given.
    #[serde(default)]
    pub primary_sensor: Option<String>,
    /// Seconds from a rate command to the rate on the ground (0 to 30; 0 when not
    /// given): jobs command each cell's rate this long before reaching it.
    #[serde(default)]
    #[schemars(range(min = 0.0, max = wheelgrid_core::odometry::MAX_METERING_DELAY_S))]
    pub metering_delay_s: f64,
    /// The sections, left to right in the driving direction, their widths summing to
    /// `working_width_m` (at most 128); none when the implement meters as one.
    #[serde(default)]
    #[schemars(length(max = wheelgrid_core::odometry::MAX_SECTIONS))]
    pub sections: Vec<SectionSpec>,
}

/// An implement as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Implement")]
pub(crate) struct ImplementView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// `d`.
    pub working_width_m: f64,
    /// `D`.
    pub wheel_diameter_m: f64,
    /// The sensors, each with the distance one pulse stands for.
    pub sensors: Vec<SensorView>,
    /// The positioning sensor.
    pub primary_sensor: String,
    /// Seconds from a rate command to the rate on the ground.
    pub metering_delay_s: f64,
    /// The sections, left to right; empty when it meters as one.
    pub sections: Vec<SectionSpec>,
    /// How many calibration setups refer to it.
    pub calibrations: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Last changed, ms since the epoch.
    pub updated_ms: i64,
}

/// A sensor as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "ImplementSensor")]
pub(crate) struct SensorView {
    /// Name.
    pub name: String,
    /// `P`.
    pub pulses_per_rev: u32,
    /// `pi D / P`.
    pub metres_per_pulse: f64,
}

impl ImplementBody {
    fn spec(&self) -> ImplementSpec {
        ImplementSpec {
            metering_delay_s: self.metering_delay_s,
            sections: self.sections.clone(),
            working_width_m: self.working_width_m,
            wheel_diameter_m: self.wheel_diameter_m,
            sensors: self.sensors.clone(),
            primary_sensor: self
                .primary_sensor
                .clone()
                .or_else(|| self.sensors.first().map(|s| s.name.clone()))
                .unwrap_or_default(),
        }
    }

    fn check(&self, mut c: Checker) -> Result<NewImplement, Invalid> {
        check_name(&mut c, "name", &self.name);
        let spec = self.spec();
        if let Err(Invalid(problems)) = Implement::new(&spec) {
            for p in problems {
                c.problem(p.field, p.message);
            }
        }
        let sensors = serde_json::to_string(&spec.sensors).unwrap_or_else(|_| "[]".into());
        let sections = serde_json::to_string(&spec.sections).unwrap_or_else(|_| "[]".into());
        c.finish(NewImplement {
            name: self.name.trim().to_string(),
            working_width_m: spec.working_width_m,
            wheel_diameter_m: spec.wheel_diameter_m,
            sensors,
            primary_sensor: spec.primary_sensor,
            metering_delay_s: spec.metering_delay_s,
            sections,
        })
    }
}

impl ImplementRow {
    fn view(&self) -> AppResult<ImplementView> {
        let implement = self.implement()?;
        Ok(ImplementView {
            id: self.id,
            name: self.name.clone(),
            working_width_m: self.working_width_m,
            wheel_diameter_m: self.wheel_diameter_m,
            sensors: implement
                .sensors()
                .iter()
                .map(|s| SensorView {
                    name: s.name.clone(),
                    pulses_per_rev: s.pulses_per_rev,
                    metres_per_pulse: s.metres_per_pulse,
                })
                .collect(),
            primary_sensor: self.primary_sensor.clone(),
            metering_delay_s: self.metering_delay_s,
            sections: implement
                .sections()
                .iter()
                .map(|&width_m| SectionSpec { width_m })
                .collect(),
            calibrations: self.calibrations,
            created_ms: self.created_ms,
            updated_ms: self.updated_ms,
        })
    }
}

/// One implement, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<ImplementRow> {
    db::implements::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("implement", id))
}

/// `POST /api/v1/implements`
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<ImplementBody>,
) -> AppResult<(StatusCode, Json<ImplementView>)> {
    let row = body.check(unique_name(&state, &body.name, None).await?)?;
    let id = db::implements::insert(&state.db.write, &row).await?;
    Ok((StatusCode::CREATED, Json(load(&state, id).await?.view()?)))
}

/// `GET /api/v1/implements`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<ImplementView>>> {
    let rows = db::implements::list(&state.db.read).await?;
    Ok(Json(
        rows.iter()
            .map(ImplementRow::view)
            .collect::<AppResult<_>>()?,
    ))
}

/// `GET /api/v1/implements/{id}`
pub(crate) async fn get(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<ImplementView>> {
    Ok(Json(load(&state, id).await?.view()?))
}

/// `PUT /api/v1/implements/{id}`: changing the wheel or the sensors of an implement whose
/// calibration runs were measured with them is a conflict; its name and width may change.
pub(crate) async fn update(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<ImplementBody>,
) -> AppResult<Json<ImplementView>> {
    let existing = load(&state, id).await?;
    let row = body.check(unique_name(&state, &body.name, Some(id)).await?)?;
    let measured_with = existing.spec()?;
    let changes_measurement = row.wheel_diameter_m != existing.wheel_diameter_m
        || row.sensors != serde_json::to_string(&measured_with.sensors).unwrap_or_default();
    if existing.calibrations > 0 && changes_measurement {
        return Err(AppError::Conflict(format!(
            "implement {id} has {} calibration setup(s) measured with its current wheel and sensors; changing them \
             would make those readings mean other distances. Add a new implement instead",
            existing.calibrations
        )));
    }
    if !db::implements::update(&state.db.write, id, &row).await? {
        return Err(AppError::not_found("implement", id));
    }
    Ok(Json(load(&state, id).await?.view()?))
}

/// `DELETE /api/v1/implements/{id}`
pub(crate) async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    let existing = load(&state, id).await?;
    if existing.calibrations > 0 {
        return Err(AppError::Conflict(format!(
            "implement {id} has {} calibration setup(s); delete them first",
            existing.calibrations
        )));
    }
    match db::implements::delete(&state.db.write, id).await {
        Ok(true) => Ok(StatusCode::NO_CONTENT),
        Ok(false) => Err(AppError::not_found("implement", id)),
        Err(e) if db::is_foreign_key_violation(&e) => Err(AppError::Conflict(format!(
            "implement {id} is still used by a job or calibration"
        ))),
        Err(e) => Err(e.into()),
    }
}

/// A checker that already holds the problem of a name another implement has.
async fn unique_name(state: &AppState, name: &str, except: Option<i64>) -> AppResult<Checker> {
    let mut c = Checker::new();
    check_unique_name(state, &mut c, db::Named::Implements, name, except).await?;
    Ok(c)
}
