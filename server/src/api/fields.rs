//! Fields and their grids: `/api/v1/fields`.

use crate::db::{self, fields::FieldRow, fields::NewField};
use crate::error::{AppError, AppResult};
use crate::extract::{ApiJson, Id};
use crate::service::fields::load;
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use wheelgrid_core::grid::{FieldGrid, GridSpec, Origin};
use wheelgrid_core::validate::{Checker, Invalid};

/// A field as clients send it.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "FieldInput")]
pub(crate) struct FieldBody {
    /// What the farm calls it.
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// `l1`.
    #[schemars(range(min = wheelgrid_core::limits::MIN_CELL_SIZE_M, max = wheelgrid_core::limits::MAX_CELL_SIZE_M))]
    pub cell_length_m: f64,
    /// `l2`.
    #[schemars(range(min = wheelgrid_core::limits::MIN_CELL_SIZE_M, max = wheelgrid_core::limits::MAX_CELL_SIZE_M))]
    pub cell_width_m: f64,
    /// `alpha`, 0 when not given.
    #[serde(default)]
    #[schemars(range(min = -wheelgrid_core::grid::MAX_LEAN_DEG, max = wheelgrid_core::grid::MAX_LEAN_DEG))]
    pub lean_deg: f64,
    /// `Mmax`.
    #[schemars(range(min = 1, max = wheelgrid_core::grid::MAX_CELLS_PER_SIDE))]
    pub cells_along: u32,
    /// `Nmax`.
    #[schemars(range(min = 1, max = wheelgrid_core::grid::MAX_CELLS_PER_SIDE))]
    pub cells_across: u32,
    /// Where the grid is on Earth.
    #[serde(default)]
    pub origin: Option<Origin>,
    /// Reference marks along the rows, metres from the start edge, ascending: a pole or a
    /// crossing track the driver presses `marker` at, which re-anchors the position
    /// (docs/method.md section 7). None when not given.
    #[serde(default)]
    #[schemars(length(max = wheelgrid_core::job::MAX_MARKS),
        extend("items" = {"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": LONGEST_ROW_M}))]
    pub marks_m: Vec<f64>,
    /// The row's true length when it is not `Mmax l1` (its end in the last cell), for the
    /// pass check.
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0, "maximum" = LONGEST_ROW_M))]
    pub row_length_m: Option<f64>,
}

/// The longest row a grid can have, metres: what the document can say of a mark or a
/// row's length without the grid's own figures (the server checks them against those).
const LONGEST_ROW_M: f64 =
    wheelgrid_core::grid::MAX_CELLS_PER_SIDE as f64 * wheelgrid_core::limits::MAX_CELL_SIZE_M;

/// A field as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Field")]
pub(crate) struct FieldView {
    /// Id.
    pub id: i64,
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
    /// The grid's place on Earth, `null` when not placed.
    pub origin: Option<Origin>,
    /// `w = l2 cos(alpha)`, a column's width across the rows.
    pub column_width_m: f64,
    /// The row's length: as given, else `Mmax l1`.
    pub row_length_m: f64,
    /// Reference marks along the rows, metres from the start edge, ascending.
    pub marks_m: Vec<f64>,
    /// One cell's area.
    pub cell_area_ha: f64,
    /// The whole grid's area.
    pub area_ha: f64,
    /// Whether a prescription is stored.
    pub has_prescription: bool,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Last changed, ms since the epoch.
    pub updated_ms: i64,
}

impl FieldBody {
    /// Checks everything, naming every bad field, and answers the grid and the row.
    fn check(&self, mut c: Checker) -> Result<(FieldGrid, NewField), Invalid> {
        check_name(&mut c, "name", &self.name);
        let spec = GridSpec {
            cell_length_m: self.cell_length_m,
            cell_width_m: self.cell_width_m,
            lean_deg: self.lean_deg,
            cells_along: self.cells_along,
            cells_across: self.cells_across,
        };
        let grid = FieldGrid::new(spec);
        if let Err(Invalid(problems)) = &grid {
            for p in problems {
                c.problem(p.field.clone(), p.message.clone());
            }
        }
        if let Some(origin) = &self.origin {
            origin.check("origin.", &mut c);
        }
        if let Ok(grid) = &grid {
            wheelgrid_core::job::Accuracy::check(
                &self.marks_m,
                self.row_length_m,
                grid.row_length_m(),
                grid.cell_length_m(),
                &mut c,
            );
        }
        let row = NewField {
            name: self.name.trim().to_string(),
            cell_length_m: self.cell_length_m,
            cell_width_m: self.cell_width_m,
            lean_deg: self.lean_deg,
            cells_along: i64::from(self.cells_along),
            cells_across: i64::from(self.cells_across),
            origin: self.origin.map(|o| (o.lat, o.lon, o.bearing_deg)),
            marks_m: self.marks_m.clone(),
            row_length_m: self.row_length_m,
        };
        let checked = c.finish(row)?;
        Ok((grid?, checked))
    }
}

impl FieldRow {
    fn view(&self) -> AppResult<FieldView> {
        let grid = self.grid()?;
        Ok(FieldView {
            id: self.id,
            name: self.name.clone(),
            cell_length_m: self.cell_length_m,
            cell_width_m: self.cell_width_m,
            lean_deg: self.lean_deg,
            cells_along: self.cells_along,
            cells_across: self.cells_across,
            origin: self.origin(),
            column_width_m: grid.column_width_m(),
            row_length_m: self.row_length_m(),
            marks_m: self.marks_m()?,
            cell_area_ha: grid.cell_area_ha(),
            area_ha: grid.area_ha(),
            has_prescription: self.has_prescription,
            created_ms: self.created_ms,
            updated_ms: self.updated_ms,
        })
    }
}

/// `POST /api/v1/fields`
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<FieldBody>,
) -> AppResult<(StatusCode, Json<FieldView>)> {
    let (_, row) = body.check(unique_name(&state, &body.name, None).await?)?;
    let id = db::fields::insert(&state.db.write, &row).await?;
    Ok((StatusCode::CREATED, Json(load(&state, id).await?.view()?)))
}

/// `GET /api/v1/fields`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<FieldView>>> {
    let rows = db::fields::list(&state.db.read).await?;
    Ok(Json(
        rows.iter().map(FieldRow::view).collect::<AppResult<_>>()?,
    ))
}

/// `GET /api/v1/fields/{id}`
pub(crate) async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<FieldView>> {
    Ok(Json(load(&state, id).await?.view()?))
}

/// `PUT /api/v1/fields/{id}`: a grid change that would leave a prescription meaning other
/// places is a conflict.
pub(crate) async fn update(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<FieldBody>,
) -> AppResult<Json<FieldView>> {
    let existing = load(&state, id).await?;
    let (grid, row) = body.check(unique_name(&state, &body.name, Some(id)).await?)?;
    if existing.has_prescription && grid.spec() != &existing.spec() {
        return Err(AppError::Conflict(format!(
            "field {id} has a prescription for its current grid; changing the grid would move its rates to other \
             places. Delete the prescription first (DELETE /api/v1/fields/{id}/prescription), then upload one for \
             the new grid"
        )));
    }
    if !db::fields::update(&state.db.write, id, &row).await? {
        return Err(AppError::not_found("field", id));
    }
    Ok(Json(load(&state, id).await?.view()?))
}

/// `DELETE /api/v1/fields/{id}`: the field goes with its prescription.
pub(crate) async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    match db::fields::delete(&state.db.write, id).await {
        Ok(true) => Ok(StatusCode::NO_CONTENT),
        Ok(false) => Err(AppError::not_found("field", id)),
        Err(e) if db::is_foreign_key_violation(&e) => Err(AppError::Conflict(format!(
            "field {id} is in a job's record, and a job's record is kept whole (jobs are never deleted), \
             so the field stays; finished jobs can be archived out of the jobs list"
        ))),
        Err(e) => Err(e.into()),
    }
}

/// A checker that already holds the problem of a name another field has.
async fn unique_name(state: &AppState, name: &str, except: Option<i64>) -> AppResult<Checker> {
    let mut c = Checker::new();
    check_unique_name(state, &mut c, db::Named::Fields, name, except).await?;
    Ok(c)
}
