//! A job's notes (the weather, the crop, who drove): every version kept with who wrote
//! it and when; editable while the job runs and after it finished, archived or not.

use crate::db::{self, notes::NoteRow};
use crate::error::{AppError, AppResult};
use crate::state::AppState;
use serde::{Deserialize, Serialize};

/// The longest note, in characters (not bytes: 4,000 Chinese characters are as long a
/// note as 4,000 letters).
pub(crate) const MAX_NOTE_CHARS: usize = 4000;

/// A new version of a job's notes.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "NotesInput")]
pub(crate) struct NotesBody {
    /// The whole text (up to 4,000 characters; newlines, as `\n` or `\r\n`, and tabs
    /// allowed, no other control character). It replaces the latest version, which is kept.
    #[schemars(length(max = MAX_NOTE_CHARS), extend("pattern" = "^(?:[^\\u0000-\\u0008\\u000B-\\u001F\\u007F-\\u009F]|\\r\\n)*$"))]
    pub text: String,
}

/// One version of a job's notes.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Notes")]
pub(crate) struct NotesView {
    /// The text.
    pub text: String,
    /// Who wrote it (the user's name).
    pub user_name: String,
    /// When, ms since the epoch.
    pub at_ms: i64,
}

impl From<&NoteRow> for NotesView {
    fn from(r: &NoteRow) -> NotesView {
        NotesView {
            text: r.text.clone(),
            user_name: r.user_name.clone(),
            at_ms: r.at_ms,
        }
    }
}

/// The text a body gives, checked: a Windows line end (`\r\n`) is read as a newline;
/// more than [`MAX_NOTE_CHARS`] characters, or a control character other than a newline
/// or a tab, is 422 naming `text`.
pub(crate) fn checked(body: &NotesBody) -> AppResult<String> {
    let text = body.text.replace("\r\n", "\n");
    let chars = text.chars().count();
    if chars > MAX_NOTE_CHARS {
        return Err(AppError::invalid_field(
            "text",
            format!("must be at most {MAX_NOTE_CHARS} characters, got {chars}"),
        ));
    }
    if let Some(c) = text
        .chars()
        .find(|c| c.is_control() && *c != '\n' && *c != '\t')
    {
        return Err(AppError::invalid_field(
            "text",
            format!(
                "must not hold control characters other than newlines and tabs (found U+{:04X})",
                u32::from(c)
            ),
        ));
    }
    Ok(text)
}

/// Stores a new version of job `job_id`'s notes by `user_name`; 404 for no job.
pub(crate) async fn put(
    state: &AppState,
    job_id: i64,
    user_name: &str,
    body: &NotesBody,
) -> AppResult<NotesView> {
    let text = checked(body)?;
    crate::service::jobs::load(state, job_id).await?;
    let row = db::notes::insert(&state.db.write, job_id, &text, user_name).await?;
    Ok(NotesView::from(&row))
}

/// Every version of job `job_id`'s notes, newest first; 404 for no job.
pub(crate) async fn list(state: &AppState, job_id: i64) -> AppResult<Vec<NotesView>> {
    crate::service::jobs::load(state, job_id).await?;
    let rows = db::notes::list(&state.db.read, job_id).await?;
    Ok(rows.iter().map(NotesView::from).collect())
}

/// The latest version of job `job_id`'s notes.
pub(crate) async fn latest(state: &AppState, job_id: i64) -> AppResult<Option<NotesView>> {
    Ok(db::notes::latest(&state.db.read, job_id)
        .await?
        .as_ref()
        .map(NotesView::from))
}

#[cfg(test)]
mod tests {
    use super::{MAX_NOTE_CHARS, NotesBody, checked};

    fn check(text: &str) -> Result<String, String> {
        checked(&NotesBody { text: text.into() }).map_err(|e| e.to_string())
    }

    #[test]
    fn notes_count_characters_and_refuse_control_characters_but_newlines_and_tabs() {
        assert_eq!(
            check("dry, 12 °C\r\nwind W\tlight").as_deref(),
            Ok("dry, 12 °C\nwind W\tlight")
        );
        assert!(check(&"麦".repeat(MAX_NOTE_CHARS)).is_ok());
        assert!(check(&"麦".repeat(MAX_NOTE_CHARS + 1)).is_err());
        assert!(check("bell\u{7}").unwrap_err().contains("U+0007"));
        assert!(check("").is_ok());
    }
}
