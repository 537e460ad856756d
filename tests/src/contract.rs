//! Every answer the end-to-end tests see, checked against the server's own OpenAPI
//! document: its status must be one the operation lists, and a JSON body must fit the
//! schema given for that status. [`crate::send`] calls [`check`], so a handler that
//! answers something its document does not say fails the test that saw it.

use reqwest::{Method, StatusCode};
use serde_json::Value;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use tokio::sync::OnceCell;

/// The document, fetched once from the first server a test talks to (every test server
/// is the same binary).
static DOCUMENT: OnceCell<Value> = OnceCell::const_new();

/// Compiled schemas, by `METHOD template status`.
static VALIDATORS: Mutex<Option<HashMap<String, Arc<jsonschema::Validator>>>> = Mutex::new(None);

/// Checks one exchange; panics, naming the route, the status and what does not fit. A
/// JSON request the server took (2xx) must also fit the schema of the operation's
/// request body: the document may not refuse what the server accepts.
pub async fn check(
    method: &Method,
    url: &reqwest::Url,
    request: Option<&Value>,
    status: StatusCode,
    json_body: Option<&Value>,
) {
    let path = url.path();
    if !(path.starts_with("/api/") || path == "/healthz") {
        return;
    }
    let origin = url.origin().ascii_serialization();
    let document = DOCUMENT
        .get_or_init(|| async move {
            // The document only: a server on its own test certificate serves the same one.
            reqwest::Client::builder()
                .danger_accept_invalid_certs(true)
                .build()
                .expect("client")
                .get(format!("{origin}/api/v1/openapi.json"))
                .send()
                .await
                .expect("the OpenAPI document")
                .json::<Value>()
                .await
                .expect("the OpenAPI document is JSON")
        })
        .await;
    // A path or a method the API lacks is answered 404 or 405 by the router itself.
    let Some(template) = template_of(document, path) else {
        return;
    };
    let verb = method.as_str().to_ascii_lowercase();
    let Some(operation) = document["paths"][&template].get(&verb) else {
        return;
    };
    let code = status.as_u16().to_string();
    let Some(answer) = operation["responses"].get(&code) else {
        panic!(
            "OpenAPI: {method} {template} answered {status}, which its document does not list \
             (it lists {:?})",
            operation["responses"]
                .as_object()
                .map(|r| r.keys().collect::<Vec<_>>())
        );
    };
    let taken = operation.pointer("/requestBody/content/application~1json/schema");
    if let (true, Some(request), Some(schema)) = (status.is_success(), request, taken) {
        let validator = validator(document, &format!("{verb} {template} request"), schema);
        let problems = misfits(&validator, request);
        assert!(
            problems.is_empty(),
            "OpenAPI: {method} {template} took a body its request schema refuses:\n{}\nbody: {}",
            problems.join("\n"),
            shorten(request)
        );
    }
    let (Some(body), Some(schema)) = (
        json_body,
        answer.pointer("/content/application~1json/schema"),
    ) else {
        return;
    };
    let validator = validator(document, &format!("{verb} {template} {code}"), schema);
    let problems = misfits(&validator, body);
    assert!(
        problems.is_empty(),
        "OpenAPI: {method} {template} answered {status} with a body its schema does not fit:\n{}\nbody: {}",
        problems.join("\n"),
        shorten(body)
    );
}

/// The compiled `schema`, kept under `key`.
fn validator(document: &Value, key: &str, schema: &Value) -> Arc<jsonschema::Validator> {
    let mut cache = VALIDATORS.lock().expect("the validators");
    let cache = cache.get_or_insert_with(HashMap::new);
    cache
        .entry(key.to_string())
        .or_insert_with(|| {
            Arc::new(
                compile(document, schema).unwrap_or_else(|e| {
                    panic!("OpenAPI: the schema of {key} does not compile: {e}")
                }),
            )
        })
        .clone()
}

/// `schema` of `document`, its `$ref`s resolved against the document's components.
fn compile(document: &Value, schema: &Value) -> Result<jsonschema::Validator, String> {
    let mut root = schema.clone();
    root["components"] = document["components"].clone();
    jsonschema::validator_for(&root).map_err(|e| e.to_string())
}

/// What in `body` does not fit, each with where.
fn misfits(validator: &jsonschema::Validator, body: &Value) -> Vec<String> {
    validator
        .iter_errors(body)
        .map(|e| format!("at {}: {e}", e.instance_path()))
        .collect()
}

/// The document's path template that `path` is, `{id}` standing for any one segment.
fn template_of(document: &Value, path: &str) -> Option<String> {
    let segments: Vec<&str> = path.split('/').collect();
    document["paths"].as_object()?.keys().find_map(|template| {
        let parts: Vec<&str> = template.split('/').collect();
        let fits = parts.len() == segments.len()
            && parts
                .iter()
                .zip(&segments)
                .all(|(t, s)| t == s || (t.starts_with('{') && !s.is_empty()));
        fits.then(|| template.clone())
    })
}

fn shorten(body: &Value) -> String {
    let text = body.to_string();
    match text.char_indices().nth(2000) {
        Some((i, _)) => format!("{}...", &text[..i]),
        None => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_path_is_matched_to_its_template() {
        let document = json!({"paths": {"/api/v1/things/{id}": {}, "/api/v1/things": {}}});
        assert_eq!(
            template_of(&document, "/api/v1/things/7").as_deref(),
            Some("/api/v1/things/{id}")
        );
        assert_eq!(
            template_of(&document, "/api/v1/things").as_deref(),
            Some("/api/v1/things")
        );
        assert_eq!(template_of(&document, "/api/v1/others"), None);
    }

    #[test]
    fn a_body_that_does_not_fit_is_found() {
        let document = json!({"components": {"schemas": {"Thing": {"type": "object", "required": ["id"],
            "properties": {"id": {"type": "integer"}, "state": {"enum": ["on", "off"]}}}}}});
        let schema = json!({"type": "array", "items": {"$ref": "#/components/schemas/Thing"}});
        let validator = compile(&document, &schema).expect("compiles");
        assert!(misfits(&validator, &json!([{"id": 1, "state": "on"}])).is_empty());
        let found = misfits(&validator, &json!([{"id": 1}, {"id": "2", "state": "dim"}]));
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(found.iter().all(|f| f.starts_with("at /1/")), "{found:?}");
    }
}
