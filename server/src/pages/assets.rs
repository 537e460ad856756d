//! The static files of `web/static`, built into the binary so a farm PC or a Pi needs
//! nothing beside it and nothing comes from the internet.

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Every file: its name, its type, and its bytes.
const FILES: &[(&str, &str, &str)] = &[
    (
        "app.css",
        "text/css; charset=utf-8",
        include_str!("../../../web/static/app.css"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/app.js"),
    ),
    (
        "map.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/map.js"),
    ),
    (
        "field.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/field.js"),
    ),
    (
        "calibration.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/calibration.js"),
    ),
    (
        "calibrations.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/calibrations.js"),
    ),
    (
        "warnings.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/warnings.js"),
    ),
    (
        "job.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/job.js"),
    ),
    (
        "implement.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/implement.js"),
    ),
    (
        "jobs.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/jobs.js"),
    ),
    (
        "notes.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/notes.js"),
    ),
    (
        "records.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/records.js"),
    ),
    (
        "language.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/language.js"),
    ),
    (
        "vendor/fluent-bundle.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/static/vendor/fluent-bundle.js"),
    ),
    (
        "favicon.svg",
        "image/svg+xml",
        include_str!("../../../web/static/favicon.svg"),
    ),
];

/// `GET /static/{file}`
pub(super) async fn serve(Path(file): Path<String>) -> Response {
    let catalogue = file
        .strip_prefix("i18n/")
        .and_then(|f| f.strip_suffix(".js"))
        .and_then(crate::i18n::Lang::of_code);
    if let Some(lang) = catalogue {
        return (
            [
                (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            crate::i18n::script(lang),
        )
            .into_response();
    }
    match FILES.iter().find(|(name, _, _)| *name == file) {
        Some((_, kind, body)) => (
            [
                (header::CONTENT_TYPE, *kind),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            *body,
        )
            .into_response(),
        None => (StatusCode::NOT_FOUND, "no such file").into_response(),
    }
}
