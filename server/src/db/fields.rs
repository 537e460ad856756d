//! Fields and their grids.

use super::Pool;
use super::{Corrupt, now_ms};
use sqlx::FromRow;
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};

/// A field row.
#[derive(Debug, Clone, FromRow)]
pub struct FieldRow {
    /// Id.
    pub id: i64,
    /// What the farm calls it.
    pub name: String,
    /// `l1`.
    pub cell_length_m: f64,
    /// `l2`.
    pub cell_width_m: f64,
    /// `alpha`.
    pub lean_deg: f64,
    /// `Mmax`.
    pub cells_along: i64,
    /// `Nmax`.
    pub cells_across: i64,
    /// Corner `O`, when the field is placed on Earth.
    pub origin_lat: Option<f64>,
    /// Corner `O`.
    pub origin_lon: Option<f64>,
    /// Bearing of the `y` axis.
    pub origin_bearing_deg: Option<f64>,
    /// Reference marks along the rows, a JSON array of metres from the start edge.
    #[sqlx(rename = "marks_m")]
    pub marks_json: String,
    /// The row's length when not `Mmax l1`.
    pub row_length_m: Option<f64>,
    /// Whether a prescription is stored.
    #[sqlx(try_from = "super::Flag")]
    pub has_prescription: bool,
    /// When it was made.
    pub created_ms: i64,
    /// When it last changed.
    pub updated_ms: i64,
}

/// A field as written: everything but the id and timestamps.
#[derive(Debug, Clone)]
pub struct NewField {
    /// Name.
    pub name: String,
    /// `l1`.
    pub cell_length_m: f64,
    /// `l2`.
    pub cell_width_m: f64,
    /// `alpha`.
    pub lean_deg: f64,
    /// `Mmax`.
    pub cells_along: i64,
    /// `Nmax`.
    pub cells_across: i64,
    /// `(lat, lon, bearing_deg)`.
    pub origin: Option<(f64, f64, f64)>,
    /// Reference marks, metres from the start edge, ascending.
    pub marks_m: Vec<f64>,
    /// The row's length when not `Mmax l1`.
    pub row_length_m: Option<f64>,
}

const SELECT: &str = "SELECT f.id, f.name, f.cell_length_m, f.cell_width_m, f.lean_deg, f.cells_along, \
     f.cells_across, f.origin_lat, f.origin_lon, f.origin_bearing_deg, f.marks_m, f.row_length_m, \
     CASE WHEN EXISTS (SELECT 1 FROM prescriptions p WHERE p.field_id = f.id) THEN 1 ELSE 0 END AS has_prescription, \
     f.created_ms, f.updated_ms FROM fields f";

/// Adds a field; answers its id.
pub async fn insert(pool: &Pool, f: &NewField) -> sqlx::Result<i64> {
    let now = now_ms();
    sqlx::query_scalar(
        "INSERT INTO fields (name, cell_length_m, cell_width_m, lean_deg, cells_along, cells_across, \
         origin_lat, origin_lon, origin_bearing_deg, marks_m, row_length_m, created_ms, updated_ms) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $12) RETURNING id",
    )
    .bind(&f.name)
    .bind(f.cell_length_m)
    .bind(f.cell_width_m)
    .bind(f.lean_deg)
    .bind(f.cells_along)
    .bind(f.cells_across)
    .bind(f.origin.map(|o| o.0))
    .bind(f.origin.map(|o| o.1))
    .bind(f.origin.map(|o| o.2))
    .bind(marks_json(&f.marks_m))
    .bind(f.row_length_m)
    .bind(now)
    // Not kept prepared: see `update`.
    .persistent(false)
    .fetch_one(pool)
    .await
}

/// Every field, by name.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<FieldRow>> {
    sqlx::query_as(&format!("{SELECT} ORDER BY f.name, f.id"))
        .fetch_all(pool)
        .await
}

/// One field.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<FieldRow>> {
    sqlx::query_as(&format!("{SELECT} WHERE f.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Replaces a field's description; answers whether it existed.
pub async fn update(pool: &Pool, id: i64, f: &NewField) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE fields SET name = $1, cell_length_m = $2, cell_width_m = $3, lean_deg = $4, \
         cells_along = $5, cells_across = $6, origin_lat = $7, origin_lon = $8, origin_bearing_deg = $9, \
         marks_m = $10, row_length_m = $11, updated_ms = $12 WHERE id = $13",
    )
    .bind(&f.name)
    .bind(f.cell_length_m)
    .bind(f.cell_width_m)
    .bind(f.lean_deg)
    .bind(f.cells_along)
    .bind(f.cells_across)
    .bind(f.origin.map(|o| o.0))
    .bind(f.origin.map(|o| o.1))
    .bind(f.origin.map(|o| o.2))
    .bind(marks_json(&f.marks_m))
    .bind(f.row_length_m)
    .bind(now_ms())
    .bind(id)
    // Not kept prepared: sqlx's Any driver (0.8.6) binds a NULL double as a float4, so a
    // statement first run without an origin or a row length and kept prepared on
    // PostgreSQL then refuses a field with them ("incorrect binary data format in bind
    // parameter"). Parsed afresh, each run declares the types it binds.
    .persistent(false)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes a field and its prescription; answers whether it existed.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM fields WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Marks as stored: a JSON array of numbers.
fn marks_json(marks_m: &[f64]) -> String {
    serde_json::to_string(marks_m).unwrap_or_else(|_| "[]".into())
}

impl FieldRow {
    /// The field's reference marks, metres from the start edge, ascending.
    pub fn marks_m(&self) -> Result<Vec<f64>, Corrupt> {
        serde_json::from_str(&self.marks_json).map_err(|e| Corrupt::new("field", self.id, e))
    }

    /// The row's length: as given, else `Mmax l1`.
    pub fn row_length_m(&self) -> f64 {
        self.row_length_m
            .unwrap_or(self.cell_length_m * self.cells_along as f64)
    }

    /// The field's checked grid.
    pub fn grid(&self) -> Result<FieldGrid, Corrupt> {
        FieldGrid::new(self.spec()).map_err(|e| Corrupt::new("field", self.id, e))
    }

    /// The field's grid as stored.
    pub fn spec(&self) -> GridSpec {
        GridSpec {
            cell_length_m: self.cell_length_m,
            cell_width_m: self.cell_width_m,
            lean_deg: self.lean_deg,
            cells_along: self.cells_along as u32,
            cells_across: self.cells_across as u32,
        }
    }

    /// The field's origin, if it has one.
    pub fn origin(&self) -> Option<Origin> {
        match (self.origin_lat, self.origin_lon, self.origin_bearing_deg) {
            (Some(lat), Some(lon), Some(bearing_deg)) => Some(Origin {
                lat,
                lon,
                bearing_deg,
            }),
            _ => None,
        }
    }
}
