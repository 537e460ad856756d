//! Implements: width, wheel and sensors.

use super::Pool;
use super::{Corrupt, now_ms};
use sqlx::FromRow;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SensorSpec};

/// An implement row; `sensors` is the JSON array of the API's sensor shape.
#[derive(Debug, Clone, FromRow)]
pub struct ImplementRow {
    /// Id.
    pub id: i64,
    /// What the farm calls it.
    pub name: String,
    /// `d`.
    pub working_width_m: f64,
    /// `D`.
    pub wheel_diameter_m: f64,
    /// JSON `[{"name":..,"pulses_per_rev":..}]`.
    pub sensors: String,
    /// The sensor that positions the implement.
    pub primary_sensor: String,
    /// Seconds from a rate command to the rate on the ground.
    pub metering_delay_s: f64,
    /// JSON `[{"width_m":..}]`, left to right; `[]` when it meters as one.
    pub sections: String,
    /// How many calibration runs refer to it.
    pub calibrations: i64,
    /// When it was made.
    pub created_ms: i64,
    /// When it last changed.
    pub updated_ms: i64,
}

/// An implement as written.
#[derive(Debug, Clone)]
pub struct NewImplement {
    /// Name.
    pub name: String,
    /// `d`.
    pub working_width_m: f64,
    /// `D`.
    pub wheel_diameter_m: f64,
    /// JSON array of sensors.
    pub sensors: String,
    /// Primary sensor.
    pub primary_sensor: String,
    /// Metering delay, seconds.
    pub metering_delay_s: f64,
    /// JSON array of sections.
    pub sections: String,
}

const SELECT: &str = "SELECT i.id, i.name, i.working_width_m, i.wheel_diameter_m, i.sensors, i.primary_sensor, i.metering_delay_s, i.sections, \
     (SELECT COUNT(*) FROM calibrations c WHERE c.implement_id = i.id) AS calibrations, \
     i.created_ms, i.updated_ms FROM implements i";

/// Adds an implement; answers its id.
pub async fn insert(pool: &Pool, i: &NewImplement) -> sqlx::Result<i64> {
    let now = now_ms();
    sqlx::query_scalar(
        "INSERT INTO implements (name, working_width_m, wheel_diameter_m, sensors, primary_sensor, \
         metering_delay_s, sections, created_ms, updated_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $8) \
         RETURNING id",
    )
    .bind(&i.name)
    .bind(i.working_width_m)
    .bind(i.wheel_diameter_m)
    .bind(&i.sensors)
    .bind(&i.primary_sensor)
    .bind(i.metering_delay_s)
    .bind(&i.sections)
    .bind(now)
    .fetch_one(pool)
    .await
}

/// Every implement, by name.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<ImplementRow>> {
    sqlx::query_as(&format!("{SELECT} ORDER BY i.name, i.id"))
        .fetch_all(pool)
        .await
}

/// One implement.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<ImplementRow>> {
    sqlx::query_as(&format!("{SELECT} WHERE i.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Replaces an implement's description; answers whether it existed.
pub async fn update(pool: &Pool, id: i64, i: &NewImplement) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE implements SET name = $1, working_width_m = $2, wheel_diameter_m = $3, sensors = $4, \
         primary_sensor = $5, metering_delay_s = $6, sections = $7, updated_ms = $8 WHERE id = $9",
    )
    .bind(&i.name)
    .bind(i.working_width_m)
    .bind(i.wheel_diameter_m)
    .bind(&i.sensors)
    .bind(&i.primary_sensor)
    .bind(i.metering_delay_s)
    .bind(&i.sections)
    .bind(now_ms())
    .bind(id)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes an implement; answers whether it existed. Fails on a foreign key while
/// anything refers to it.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM implements WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

impl ImplementRow {
    /// The implement's description.
    pub fn spec(&self) -> Result<ImplementSpec, Corrupt> {
        let sensors: Vec<SensorSpec> = serde_json::from_str(&self.sensors)
            .map_err(|e| Corrupt::new("implement", self.id, format!("sensors: {e}")))?;
        let sections = serde_json::from_str(&self.sections)
            .map_err(|e| Corrupt::new("implement", self.id, format!("sections: {e}")))?;
        Ok(ImplementSpec {
            metering_delay_s: self.metering_delay_s,
            sections,
            working_width_m: self.working_width_m,
            wheel_diameter_m: self.wheel_diameter_m,
            sensors,
            primary_sensor: self.primary_sensor.clone(),
        })
    }

    /// The checked implement.
    pub fn implement(&self) -> Result<Implement, Corrupt> {
        Implement::new(&self.spec()?).map_err(|e| Corrupt::new("implement", self.id, e))
    }
}
