//! One error type for every handler, answered as `{"error":{"code","message","details"}}`.
//!
//! Client mistakes carry what went wrong in words the client can act on. Server faults
//! are logged once with their whole source chain and answered with a bare 500: their
//! causes (SQL, paths) are not the client's business.

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::{Value, json};
use wheelgrid_core::validate::{BadLines, Invalid};

/// Everything a handler can fail with.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// 400: the request is malformed (not JSON, a bad query string).
    #[error("{0}")]
    BadRequest(String),
    /// 401: no credentials, or ones that do not open this route.
    #[error("{0}")]
    Unauthorized(String),
    /// 403: authenticated, but the role does not allow it.
    #[error("{0}")]
    Forbidden(String),
    /// 404: no such thing.
    #[error("{0}")]
    NotFound(String),
    /// 409: it would conflict with what is stored.
    #[error("{0}")]
    Conflict(String),
    /// 409: good input whose named fields conflict with what is stored (a name in use);
    /// `details` names each, as for [`AppError::Invalid`].
    #[error("{message}")]
    Taken {
        /// A summary.
        message: String,
        /// One entry per field in conflict.
        details: Vec<Value>,
    },
    /// 413: the body is larger than the route takes.
    #[error("{0}")]
    TooLarge(String),
    /// 415: a body format the route does not take.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 422: well-formed but invalid; `details` names each bad field or line.
    #[error("{message}")]
    Invalid {
        /// A summary.
        message: String,
        /// One entry per problem.
        details: Vec<Value>,
    },
    /// 429: too many wrong guesses; try again after `retry_after_s`.
    #[error("{message}")]
    TooManyTries {
        /// What to do.
        message: String,
        /// Seconds to wait (`Retry-After`).
        retry_after_s: u64,
    },
    /// 429: the caller holds as many live feeds as one user may; close one first.
    #[error("{0}")]
    TooManyFeeds(String),
    /// 503: the server is too busy with other work to take this now; try again.
    #[error("{0}")]
    Busy(String),
    /// 500: the server's own fault.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl AppError {
    /// The error's code, as its response's body gives it.
    pub fn code(&self) -> &'static str {
        self.status_and_code().1
    }

    /// The error another server answered with `code` (office work done there).
    pub fn from_code(code: &str, message: String, details: Vec<Value>) -> AppError {
        match code {
            "bad_request" => AppError::BadRequest(message),
            "unauthorized" => AppError::Unauthorized(message),
            "forbidden" => AppError::Forbidden(message),
            "not_found" => AppError::NotFound(message),
            "conflict" if !details.is_empty() => AppError::Taken { message, details },
            "conflict" => AppError::Conflict(message),
            "too_large" => AppError::TooLarge(message),
            "unsupported_media_type" => AppError::UnsupportedMediaType(message),
            "invalid" => AppError::Invalid { message, details },
            "busy" | "too_many_tries" => AppError::Busy(message),
            _ => AppError::Internal(anyhow::anyhow!("{message}")),
        }
    }

    /// A 404 for a kind of thing and its id.
    pub fn not_found(what: &str, id: i64) -> AppError {
        AppError::NotFound(format!("no {what} with id {id}"))
    }

    /// A 409 naming one field: its value is good, but what is stored forbids it (a
    /// device that is not there, or revoked).
    pub fn conflict_field(field: &str, message: impl Into<String>) -> AppError {
        let message = message.into();
        AppError::Taken {
            message: format!("{field}: {message}"),
            details: vec![json!({ "field": field, "message": message })],
        }
    }

    /// A 422 naming one field.
    pub fn invalid_field(field: &str, message: impl Into<String>) -> AppError {
        let message = message.into();
        AppError::Invalid {
            message: format!("{field}: {message}"),
            details: vec![json!({ "field": field, "message": message })],
        }
    }

    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            AppError::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            AppError::Unauthorized(_) => (StatusCode::UNAUTHORIZED, "unauthorized"),
            AppError::Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden"),
            AppError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            AppError::Conflict(_) | AppError::Taken { .. } => (StatusCode::CONFLICT, "conflict"),
            AppError::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too_large"),
            AppError::UnsupportedMediaType(_) => {
                (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type")
            }
            AppError::Invalid { .. } => (StatusCode::UNPROCESSABLE_ENTITY, "invalid"),
            AppError::TooManyTries { .. } => (StatusCode::TOO_MANY_REQUESTS, "too_many_tries"),
            AppError::TooManyFeeds(_) => (StatusCode::TOO_MANY_REQUESTS, "too_many_feeds"),
            AppError::Busy(_) => (StatusCode::SERVICE_UNAVAILABLE, "busy"),
            AppError::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, "internal"),
        }
    }
}

/// When a user past their live feeds may try again (`Retry-After`), seconds.
const FEED_RETRY_S: u64 = 10;

impl From<sqlx::Error> for AppError {
    fn from(e: sqlx::Error) -> AppError {
        AppError::Internal(anyhow::Error::new(e).context("database"))
    }
}

impl From<crate::db::Corrupt> for AppError {
    fn from(e: crate::db::Corrupt) -> AppError {
        AppError::Internal(anyhow::Error::new(e))
    }
}

impl From<wheelgrid_core::job::setup::SetupError> for AppError {
    fn from(e: wheelgrid_core::job::setup::SetupError) -> AppError {
        // A stored setup that no longer makes a job is stored data gone bad.
        AppError::Internal(anyhow::Error::new(e))
    }
}

impl From<rusqlite::Error> for AppError {
    fn from(e: rusqlite::Error) -> AppError {
        AppError::from(crate::db::log::LogError::from(e))
    }
}

impl From<crate::db::log::LogError> for AppError {
    fn from(e: crate::db::log::LogError) -> AppError {
        if e.interrupted() {
            // Only an office job past its budget interrupts a statement.
            return crate::offload::over_budget(crate::offload::BUDGET);
        }
        AppError::Internal(anyhow::Error::new(e).context("database (log)"))
    }
}

impl From<Invalid> for AppError {
    fn from(e: Invalid) -> AppError {
        let details =
            e.0.iter()
                .map(|p| json!({ "field": p.field, "message": p.message }))
                .collect();
        let message = e.to_string();
        // Good input that only clashes with what is stored is a conflict, not invalid.
        if e.0.iter().all(|p| p.conflict) {
            AppError::Taken { message, details }
        } else {
            AppError::Invalid { message, details }
        }
    }
}

impl From<BadLines> for AppError {
    fn from(e: BadLines) -> AppError {
        let count = e.0.len();
        let details =
            e.0.iter()
                .map(|p| match p.choices.as_slice() {
                    [] => json!({ "line": p.line, "field": p.field, "message": p.message }),
                    choices => json!({ "line": p.line, "field": p.field, "message": p.message,
                        "choices": choices }),
                })
                .collect();
        let message = if count == 1 {
            "the upload has 1 problem; nothing was stored".to_string()
        } else {
            format!("the upload has {count} problems; nothing was stored")
        };
        AppError::Invalid { message, details }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        let retry_after = match &self {
            AppError::TooManyTries { retry_after_s, .. } => Some(*retry_after_s),
            AppError::TooManyFeeds(_) => Some(FEED_RETRY_S),
            _ => None,
        };
        let (message, details) = match self {
            AppError::Internal(e) => {
                tracing::error!(error = format!("{e:#}"), "internal error");
                (
                    "internal server error; the server's log has the cause".to_string(),
                    Vec::new(),
                )
            }
            AppError::Invalid { message, details } | AppError::Taken { message, details } => {
                (message, details)
            }
            other => (other.to_string(), Vec::new()),
        };
        let body = ErrorBody {
            error: ErrorDetail {
                code,
                message,
                details,
            },
        };
        let mut response = (status, Json(body)).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("2"));
        }
        if let Some(seconds) = retry_after
            && let Ok(value) = HeaderValue::from_str(&seconds.to_string())
        {
            response.headers_mut().insert(header::RETRY_AFTER, value);
        }
        if status == StatusCode::UNAUTHORIZED {
            response
                .headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

/// What handlers answer.
pub(crate) type AppResult<T> = Result<T, AppError>;

/// Every error the API answers: `{"error":{"code","message","details"}}`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Error")]
pub(crate) struct ErrorBody {
    /// What went wrong.
    error: ErrorDetail,
}

/// The inside of an [`ErrorBody`].
#[derive(Debug, Serialize, schemars::JsonSchema)]
struct ErrorDetail {
    /// A stable, machine-readable code: `invalid`, `not_found`, `conflict`, ...
    code: &'static str,
    /// The problem in words.
    message: String,
    /// For invalid input, one entry per problem: `{field, message}` or
    /// `{line, field, message}`.
    details: Vec<Value>,
}
