//! Implements: `/api/v1/implements`.

use crate::db::{
    self, catch_tests::CatchTestRow, implements::ImplementRow, implements::NewImplement,
};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, Id, Ids};
use crate::service::metering::{self, CatchTestBody, CatchUnit};
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use axum::Json;
use axum::extract::{FromRequest, Request, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec, SensorKind, SensorSpec};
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
    /// The sensors: one at least on the ground wheel, and meters beside them.
    #[schemars(length(min = 1, max = wheelgrid_core::odometry::MAX_SENSORS),
        extend("contains" = {"not": {"required": ["kind"], "properties": {"kind": {"const": "meter"}}}}))]
    pub sensors: Vec<SensorSpec>,
    /// The sensor that positions the implement (a wheel sensor); the first wheel sensor
    /// when not given.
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
    /// With a meter sensor: the product per meter pulse, the mean of the catch tests
    /// that count (those made with the meter sensors as they are now); absent without a
    /// meter or a counting test.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kg_per_pulse: Option<f64>,
    /// What `kg_per_pulse` is measured in: `kg`, or `litres` for a liquid.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub catch_test_unit: Option<CatchUnit>,
    /// With a meter sensor: how many catch tests count toward `kg_per_pulse`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub catch_tests: Option<usize>,
    /// How far apart the counting tests are: the largest product per pulse over the
    /// smallest, less one (0.05: the largest is 5 % above the smallest; 0 for one test).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kg_per_pulse_spread: Option<f64>,
    /// The metering system's response time its latest finished jobs measured, seconds:
    /// the median T50 over its newest finished jobs that measured any, taken until they
    /// hold at least 5 changes or 10 jobs are taken; absent while fewer than 5.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_delay_s: Option<f64>,
    /// How many measured changes `measured_delay_s` is the median of.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_delay_changes: Option<usize>,
    /// What looks wrong with it (counting catch tests more than 3 % apart).
    pub warnings: Vec<ImplementWarning>,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Last changed, ms since the epoch.
    pub updated_ms: i64,
}

/// Something about an implement worth a look.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub(crate) struct ImplementWarning {
    /// What it is about.
    pub code: ImplementWarningCode,
    /// What was seen and what to do, in words for the operator.
    pub message: String,
}

/// What an implement's warning is about.
#[derive(Debug, Clone, Copy, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ImplementWarningCode {
    /// The counting catch tests differ by more than 3 %.
    CatchTestsApart,
}

/// A catch test as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "CatchTest")]
pub(crate) struct CatchTestView {
    /// Id.
    pub id: i64,
    /// The implement.
    pub implement_id: i64,
    /// The meter's pulses while product was caught.
    pub pulses: i64,
    /// The product caught, kg (absent for a test in litres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kg: Option<f64>,
    /// The product caught, litres (absent for a test in kg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub litres: Option<f64>,
    /// `kg` or `litres`.
    pub unit: CatchUnit,
    /// The product per pulse it gives (`kg` or `litres` over `pulses`).
    pub kg_per_pulse: f64,
    /// Whether it counts toward the implement's `kg_per_pulse`: it was made with the
    /// implement's meter sensors as they are now.
    pub counts: bool,
    /// The names of the meter sensors it was made with.
    pub meter_sensors: Vec<String>,
    /// Made, ms since the epoch.
    pub created_ms: i64,
}

/// A sensor as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "ImplementSensor")]
pub(crate) struct SensorView {
    /// Name.
    pub name: String,
    /// `P`.
    pub pulses_per_rev: u32,
    /// `pi D / P` (0 for a meter: its pulses are product, not distance).
    pub metres_per_pulse: f64,
    /// What it counts: `wheel` (ground distance) or `meter` (the metering drive).
    pub kind: SensorKind,
    /// A meter's section, when it meters one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub section: Option<u32>,
    /// A meter's plausibility bound, pulses a second, when it gives one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_pulses_per_s: Option<u32>,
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
                .or_else(|| {
                    let wheel = self.sensors.iter().find(|s| s.kind == SensorKind::Wheel);
                    wheel.or(self.sensors.first()).map(|s| s.name.clone())
                })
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

/// An implement as the API answers it, with what its catch tests and finished jobs say
/// about its meter.
async fn view(state: &AppState, row: &ImplementRow) -> AppResult<ImplementView> {
    let mut view = row.plain_view()?;
    let (meter, tests) = metering::tests_of(state, row).await?;
    if meter.is_some() {
        view.catch_tests = Some(0);
    }
    if let Some(f) = metering::figures(meter.as_deref(), &tests)? {
        view.kg_per_pulse = Some(f.kg_per_pulse);
        view.catch_test_unit = Some(f.unit);
        view.catch_tests = Some(f.tests);
        view.kg_per_pulse_spread = Some(f.spread);
        if let Some(message) = f.apart_warning() {
            view.warnings.push(ImplementWarning {
                code: ImplementWarningCode::CatchTestsApart,
                message,
            });
        }
    }
    if let Some((delay_s, changes)) = metering::measured_delay(state, row.id).await? {
        view.measured_delay_s = Some(delay_s);
        view.measured_delay_changes = Some(changes);
    }
    Ok(view)
}

impl ImplementRow {
    fn plain_view(&self) -> AppResult<ImplementView> {
        let implement = self.implement()?;
        let spec = self.spec()?;
        Ok(ImplementView {
            id: self.id,
            name: self.name.clone(),
            working_width_m: self.working_width_m,
            wheel_diameter_m: self.wheel_diameter_m,
            sensors: implement
                .sensors()
                .iter()
                .zip(&spec.sensors)
                .map(|(s, given)| SensorView {
                    name: s.name.clone(),
                    pulses_per_rev: s.pulses_per_rev,
                    metres_per_pulse: s.metres_per_pulse,
                    kind: s.kind,
                    section: s.section,
                    max_pulses_per_s: given.max_pulses_per_s,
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
            kg_per_pulse: None,
            catch_test_unit: None,
            catch_tests: None,
            kg_per_pulse_spread: None,
            measured_delay_s: None,
            measured_delay_changes: None,
            warnings: Vec::new(),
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
    let row = load(&state, id).await?;
    Ok((StatusCode::CREATED, Json(view(&state, &row).await?)))
}

/// `GET /api/v1/implements`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<ImplementView>>> {
    let rows = db::implements::list(&state.db.read).await?;
    let mut views = Vec::with_capacity(rows.len());
    for row in &rows {
        views.push(view(&state, row).await?);
    }
    Ok(Json(views))
}

/// `GET /api/v1/implements/{id}`
pub(crate) async fn get(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<ImplementView>> {
    Ok(Json(view(&state, &load(&state, id).await?).await?))
}

/// `PUT /api/v1/implements/{id}`: changing the wheel or the wheel's sensors of an
/// implement whose calibration runs were measured with them is a conflict; its name,
/// width, delay, sections and meter may change.
pub(crate) async fn update(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<ImplementBody>,
) -> AppResult<Json<ImplementView>> {
    let existing = load(&state, id).await?;
    let row = body.check(unique_name(&state, &body.name, Some(id)).await?)?;
    let measured_with = existing.spec()?;
    // A meter counts product, not distance: adding, changing or removing one leaves the
    // calibrations' readings meaning what they meant.
    let wheels = |sensors: &[SensorSpec]| -> Vec<SensorSpec> {
        sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Wheel)
            .cloned()
            .collect()
    };
    let new_sensors: Vec<SensorSpec> =
        serde_json::from_str(&row.sensors).map_err(anyhow::Error::from)?;
    let changes_measurement = row.wheel_diameter_m != existing.wheel_diameter_m
        || wheels(&new_sensors) != wheels(&measured_with.sensors);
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
    Ok(Json(view(&state, &load(&state, id).await?).await?))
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
            "implement {id} is in a job's record, and a job's record is kept whole (jobs are never deleted), \
             so the implement stays"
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

/// A catch test's body, read as [`ApiJson`] reads one, except that a number too large
/// for a double (`1e999`), which the JSON reader refuses as a syntax error, is answered
/// 422 naming its field rather than 400.
pub(crate) struct CatchTestJson(CatchTestBody);

impl<S: Send + Sync> FromRequest<S> for CatchTestJson {
    type Rejection = AppError;

    async fn from_request(request: Request, state: &S) -> Result<Self, AppError> {
        let (parts, body) = request.into_parts();
        let bytes = crate::extract::read_body(body, crate::extract::JSON_LIMIT).await?;
        let again = Request::from_parts(parts, axum::body::Body::from(bytes.clone()));
        match ApiJson::<CatchTestBody>::from_request(again, state).await {
            Ok(ApiJson(body)) => Ok(CatchTestJson(body)),
            Err(e) => Err(out_of_range(&bytes).unwrap_or(e)),
        }
    }
}

/// The 422 of a body whose number is out of a double's range, naming its field.
fn out_of_range(bytes: &[u8]) -> Option<AppError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let e = serde_path_to_error::deserialize::<_, CatchTestBody>(&mut de).err()?;
    e.inner()
        .to_string()
        .starts_with("number out of range")
        .then(|| AppError::invalid_field(&e.path().to_string(), "must be a finite number"))
}

impl CatchTestView {
    fn of(meter: Option<&str>, t: &CatchTestRow) -> CatchTestView {
        let unit = if t.unit == CatchUnit::Litres.as_str() {
            CatchUnit::Litres
        } else {
            CatchUnit::Kg
        };
        let meters: Vec<SensorSpec> = serde_json::from_str(&t.meter).unwrap_or_default();
        CatchTestView {
            id: t.id,
            implement_id: t.implement_id,
            pulses: t.pulses,
            kg: (unit == CatchUnit::Kg).then_some(t.amount),
            litres: (unit == CatchUnit::Litres).then_some(t.amount),
            unit,
            kg_per_pulse: metering::per_pulse(t),
            counts: metering::counts(meter, t),
            meter_sensors: meters.into_iter().map(|s| s.name).collect(),
            created_ms: t.created_ms,
        }
    }
}

/// `POST /api/v1/implements/{id}/catch-tests`: `{"pulses": 2500, "kg": 21.0}` (or
/// `"litres"`), for an implement with a meter sensor.
pub(crate) async fn add_catch_test(
    State(state): State<AppState>,
    Id(id): Id,
    CatchTestJson(body): CatchTestJson,
) -> AppResult<(StatusCode, Json<CatchTestView>)> {
    let implement = load(&state, id).await?;
    // The write pool: the unit of a test recorded a moment ago is seen.
    let tests = db::catch_tests::list(&state.db.write, id).await?;
    let test = metering::check(&implement, &tests, &body)?;
    let stored = match db::catch_tests::insert(&state.db.write, &test).await {
        Ok(stored) => stored,
        // The implement went between the check and the insert.
        Err(e) if db::is_foreign_key_violation(&e) => {
            return Err(AppError::not_found("implement", id));
        }
        Err(e) => return Err(e.into()),
    };
    Ok((
        StatusCode::CREATED,
        Json(CatchTestView::of(Some(&test.meter), &stored)),
    ))
}

/// `GET /api/v1/implements/{id}/catch-tests`: oldest first, each saying whether it counts.
pub(crate) async fn catch_tests(
    State(state): State<AppState>,
    Id(id): Id,
) -> AppResult<Json<Vec<CatchTestView>>> {
    let implement = load(&state, id).await?;
    let (meter, tests) = metering::tests_of(&state, &implement).await?;
    Ok(Json(
        tests
            .iter()
            .map(|t| CatchTestView::of(meter.as_deref(), t))
            .collect(),
    ))
}

/// `DELETE /api/v1/implements/{id}/catch-tests/{test}`
pub(crate) async fn delete_catch_test(
    State(state): State<AppState>,
    Ids(id, test): Ids,
) -> AppResult<StatusCode> {
    load(&state, id).await?;
    if !db::catch_tests::delete(&state.db.write, id, test).await? {
        return Err(AppError::NotFound(format!(
            "implement {id} has no catch test {test}"
        )));
    }
    Ok(StatusCode::NO_CONTENT)
}
