//! Fields: loading one for the API, the pages and prescriptions.

use crate::db::{self, fields::FieldRow};
use crate::error::{AppError, AppResult};
use crate::state::AppState;

/// One field, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<FieldRow> {
    db::fields::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("field", id))
}
