//! Extractors that answer bad requests in the API's error shape, not axum's plain text.

use crate::error::AppError;
use axum::body::{Body, Bytes};
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request};
use axum::http::header;
use axum::http::request::Parts;
use http_body_util::LengthLimitError;
use serde::de::DeserializeOwned;

/// The largest JSON body of an ordinary request.
pub(crate) const JSON_LIMIT: usize = 64 * 1024;
/// The largest upload (prescriptions).
pub(crate) const UPLOAD_LIMIT: usize = 8 * 1024 * 1024;

/// Reads a whole body, refusing more than `limit` bytes with 413.
pub(crate) async fn read_body(body: Body, limit: usize) -> Result<Bytes, AppError> {
    axum::body::to_bytes(body, limit).await.map_err(|e| {
        if std::error::Error::source(&e).is_some_and(|s| s.is::<LengthLimitError>()) {
            AppError::TooLarge(format!("the body is larger than {} KiB", limit / 1024))
        } else {
            AppError::BadRequest(format!("reading the body: {e}"))
        }
    })
}

/// A JSON body: 415 when it is not JSON, 413 past [`JSON_LIMIT`], 400 when it does not
/// parse, and 422 naming the field when it parses but has the wrong shape.
#[derive(Debug, Clone)]
pub(crate) struct ApiJson<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for ApiJson<T> {
    type Rejection = AppError;

    async fn from_request(request: Request, _state: &S) -> Result<Self, Self::Rejection> {
        let content_type = request
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let essence = content_type.split(';').next().unwrap_or("").trim();
        if !essence.eq_ignore_ascii_case("application/json") {
            return Err(AppError::UnsupportedMediaType(format!(
                "send the body as Content-Type: application/json (got '{content_type}')"
            )));
        }
        let bytes = read_body(request.into_body(), JSON_LIMIT).await?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// Parses JSON text into `T`, as [`ApiJson`] does. A whole number written with a point
/// (`572.0`) is taken where a whole number is asked for, as JSON Schema's `integer` (and
/// so the OpenAPI document) allows.
pub(crate) fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    let mut document: serde_json::Value = serde_json::from_slice(bytes)
        .map_err(|e| AppError::BadRequest(format!("the body is not valid JSON: {e}")))?;
    // Every body the API takes is an object; serde would also fill a struct from an
    // array by position (`[]` for one whose fields may all be left out).
    if !document.is_object() {
        return Err(AppError::invalid_field("body", "must be a JSON object {…}"));
    }
    whole_numbers_as_integers(&mut document);
    let value = serde_path_to_error::deserialize(document).map_err(|e| {
        let inner = e.inner();
        if inner.is_data() {
            let path = e.path().to_string();
            let field = if path == "." {
                "body".to_string()
            } else {
                path
            };
            AppError::invalid_field(&field, plain_words(&strip_position(&inner.to_string())))
        } else {
            AppError::BadRequest(format!("the body is not valid JSON: {inner}"))
        }
    })?;
    Ok(value)
}

/// Rewrites every number with no fraction (`572.0`, `-3e2`) as the integer it is, where
/// one holds it; a field of decimals takes either alike.
fn whole_numbers_as_integers(value: &mut serde_json::Value) {
    use serde_json::Value;
    match value {
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            // Within ±2^53 every whole f64 is exactly the integer it prints as.
            const EXACT: f64 = 9_007_199_254_740_992.0;
            if f.fract() == 0.0 && f.abs() <= EXACT {
                *value = Value::from(f as i64);
            }
        }
        Value::Array(items) => items.iter_mut().for_each(whole_numbers_as_integers),
        Value::Object(fields) => fields.values_mut().for_each(whole_numbers_as_integers),
        _ => {}
    }
}

/// serde's words for a value of the wrong shape, as a farmer would say them: "must be a
/// number (got nothing)" rather than "invalid type: null, expected f64". What it does not
/// recognise it leaves as it is.
fn plain_words(message: &str) -> String {
    let got = |found: &str| match found {
        "null" => "nothing".to_string(),
        f => f
            .replace("integer ", "")
            .replace("floating point ", "")
            .replace("boolean ", "")
            .replace("string ", "the text ")
            .replace('`', ""),
    };
    if let Some(rest) = message.strip_prefix("invalid type: ")
        && let Some((found, expected)) = rest.split_once(", expected ")
    {
        let wanted = match expected {
            "f64" | "f32" => "a number",
            "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number of 0 or more",
            "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number",
            "a string" => "text",
            "a boolean" => "true or false",
            "a sequence" => "a list",
            e if e.starts_with("struct ") || e == "a map" => "a group of fields",
            _ => return message.to_string(),
        };
        return format!("must be {wanted} (got {})", got(found));
    }
    if let Some(rest) = message.strip_prefix("invalid value: ")
        && let Some((found, expected)) = rest.split_once(", expected ")
    {
        let wanted = match expected {
            "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number of 0 or more",
            other => other,
        };
        return format!("must be {wanted} (got {})", got(found));
    }
    if let Some(rest) = message.strip_prefix("missing field `") {
        return format!("{} is missing", rest.trim_end_matches('`'));
    }
    if let Some(rest) = message.strip_prefix("unknown variant `")
        && let Some((found, expected)) = rest.split_once("`, expected ")
    {
        let choices = expected.trim_start_matches("one of ").replace('`', "");
        return format!("must be one of {choices}, not {found}");
    }
    message.to_string()
}

fn strip_position(text: &str) -> String {
    match text.rfind(" at line ") {
        Some(i) => text[..i].to_string(),
        None => text.to_string(),
    }
}

/// The numeric `{id}` of a path, 400 when it is not one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Id(pub i64);

impl<S: Send + Sync> FromRequestParts<S> for Id {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match Path::<i64>::from_request_parts(parts, state).await {
            Ok(Path(id)) => Ok(Id(id)),
            Err(e) => Err(AppError::BadRequest(format!(
                "the id in the path must be a whole number: {e}"
            ))),
        }
    }
}

/// The address a request came from (its TCP peer), when the server knows it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ClientAddr(pub Option<std::net::IpAddr>);

impl<S: Send + Sync> FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientAddr(
            parts
                .extensions
                .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
                .map(|c| c.0.ip()),
        ))
    }
}

/// The two numeric ids of a path such as `/calibrations/{id}/runs/{run}`, 400 when either
/// is not one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ids(pub i64, pub i64);

impl<S: Send + Sync> FromRequestParts<S> for Ids {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match Path::<(i64, i64)>::from_request_parts(parts, state).await {
            Ok(Path((a, b))) => Ok(Ids(a, b)),
            Err(e) => Err(AppError::BadRequest(format!(
                "the ids in the path must be whole numbers: {e}"
            ))),
        }
    }
}

/// A query string, 400 when it does not parse.
#[derive(Debug, Clone)]
pub(crate) struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match Query::<T>::from_request_parts(parts, state).await {
            Ok(Query(value)) => Ok(ApiQuery(value)),
            Err(e) => Err(AppError::BadRequest(format!(
                "the query string: {}",
                e.body_text()
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{AppError, parse_json, plain_words};

    #[test]
    fn a_whole_number_written_with_a_point_is_a_whole_number() {
        #[derive(Debug, serde::Deserialize)]
        struct Body {
            count: u32,
            width: f64,
            ids: Vec<i64>,
        }
        let body: Body = parse_json(br#"{"count": 572.0, "width": 2.0, "ids": [-3e2, 7]}"#)
            .expect("whole numbers with a point are whole numbers");
        assert_eq!(
            (body.count, body.width, body.ids),
            (572, 2.0, vec![-300, 7])
        );
        let half = parse_json::<Body>(br#"{"count": 1.5, "width": 2, "ids": []}"#);
        match half {
            Err(AppError::Invalid { message, .. }) => {
                assert_eq!(
                    message,
                    "count: must be a whole number of 0 or more (got 1.5)"
                )
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse_json::<Body>(br#"{"count": 1} x"#),
            Err(AppError::BadRequest(m)) if m.starts_with("the body is not valid JSON")
        ));
    }

    #[test]
    fn a_body_that_is_not_an_object_is_refused_even_where_every_field_may_be_left_out() {
        #[derive(Debug, serde::Deserialize)]
        struct Change {
            #[allow(dead_code)]
            name: Option<String>,
        }
        assert!(parse_json::<Change>(b"{}").is_ok());
        for body in [&b"[]"[..], b"[\"x\"]", b"3", b"null", b"\"x\""] {
            match parse_json::<Change>(body) {
                Err(AppError::Invalid { message, .. }) => {
                    assert_eq!(message, "body: must be a JSON object {…}")
                }
                other => panic!("{}: {other:?}", String::from_utf8_lossy(body)),
            }
        }
    }

    #[test]
    fn serde_shape_errors_read_as_plain_words() {
        for (serde, plain) in [
            (
                "invalid type: null, expected f64",
                "must be a number (got nothing)",
            ),
            (
                "invalid type: string \"abc\", expected u32",
                "must be a whole number of 0 or more (got the text \"abc\")",
            ),
            (
                "invalid type: integer `5`, expected a string",
                "must be text (got 5)",
            ),
            (
                "invalid value: integer `-1`, expected u32",
                "must be a whole number of 0 or more (got -1)",
            ),
            ("missing field `name`", "name is missing"),
            (
                "unknown variant `sideways`, expected `forward` or `reverse`",
                "must be one of forward or reverse, not sideways",
            ),
            (
                "unknown field `colour`, expected `name`",
                "unknown field `colour`, expected `name`",
            ),
        ] {
            assert_eq!(plain_words(serde), plain, "{serde}");
        }
    }
}
