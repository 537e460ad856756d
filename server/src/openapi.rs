//! The OpenAPI 3 document at `/api/v1/openapi.json`, built from [`crate::api::ROUTES`] so
//! it lists exactly the routes the server has.

use crate::api::{ROUTES, Route};
use crate::auth::Access;
use axum::Json;
use serde_json::{Map, Value, json};

fn schema_ref(name: &str) -> Value {
    match name.strip_suffix("[]") {
        Some(item) => {
            json!({"type": "array", "items": {"$ref": format!("#/components/schemas/{item}")}})
        }
        None => json!({"$ref": format!("#/components/schemas/{name}")}),
    }
}

fn operation(route: &Route) -> Value {
    let mut op = Map::new();
    op.insert("summary".into(), json!(route.summary));
    op.insert("tags".into(), json!([route.tag]));
    let who = match route.access {
        Access::Public => "anyone".to_string(),
        Access::Anyone => "any signed-in user".to_string(),
        Access::Device => "a device token".to_string(),
        Access::Role(role) => format!("role {} or above", role.as_str()),
    };
    op.insert(
        "description".into(),
        json!(format!("{}. Who: {who}.", route.summary)),
    );
    let access = match route.access {
        Access::Public => "public",
        Access::Anyone => "anyone",
        Access::Device => "device",
        Access::Role(role) => role.as_str(),
    };
    op.insert("x-access".into(), json!(access));
    if route.access == Access::Public {
        op.insert("security".into(), json!([]));
    }
    if route.path.contains("{id}") {
        op.insert(
            "parameters".into(),
            json!([{"name": "id", "in": "path", "required": true, "schema": {"type": "integer"}}]),
        );
    }
    if let Some(body) = route.body {
        let content = if body == "PrescriptionUpload" {
            json!({
                "text/csv": {"schema": {"type": "string", "description": "header m,n,rate then one cell a line"}},
                "application/json": {"schema": schema_ref("Prescription")},
                "application/geo+json": {"schema": {"type": "object", "description": "FeatureCollection of polygons with a numeric rate property"}}
            })
        } else {
            json!({"application/json": {"schema": schema_ref(body)}})
        };
        op.insert(
            "requestBody".into(),
            json!({"required": true, "content": content}),
        );
    }
    let (status, answer) = route.answer;
    let mut responses = Map::new();
    let ok = match answer {
        Some(schema) => {
            json!({"description": "success", "content": {"application/json": {"schema": schema_ref(schema)}}})
        }
        None => json!({"description": "success"}),
    };
    responses.insert(status.to_string(), ok);
    let error = json!({"description": "error", "content": {"application/json": {"schema": schema_ref("Error")}}});
    let mut codes = vec!["400"];
    if route.access != Access::Public {
        codes.extend(["401", "403"]);
    }
    if route.path.contains("{id}") {
        codes.push("404");
    }
    if route.body.is_some() {
        codes.extend(["409", "413", "415", "422"]);
    }
    for code in codes {
        responses.insert(code.into(), error.clone());
    }
    op.insert("responses".into(), Value::Object(responses));
    Value::Object(op)
}

fn number() -> Value {
    json!({"type": "number"})
}

fn integer() -> Value {
    json!({"type": "integer"})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn object(required: &[&str], properties: Value) -> Value {
    json!({"type": "object", "required": required, "properties": properties})
}

fn schemas() -> Value {
    let origin = object(
        &["lat", "lon", "bearing_deg"],
        json!({"lat": number(), "lon": number(), "bearing_deg": number()}),
    );
    let field_input = object(
        &[
            "name",
            "cell_length_m",
            "cell_width_m",
            "cells_along",
            "cells_across",
        ],
        json!({"name": string(), "cell_length_m": number(), "cell_width_m": number(), "lean_deg": number(),
               "cells_along": integer(), "cells_across": integer(), "origin": origin}),
    );
    let sensor = object(
        &["name", "pulses_per_rev"],
        json!({"name": string(), "pulses_per_rev": integer()}),
    );
    let pole = object(
        &[
            "pole",
            "true_m",
            "raw_m",
            "relative_error",
            "corrected_m",
            "error_mean_m",
            "error_max_m",
        ],
        json!({"pole": integer(), "true_m": number(), "raw_m": number(), "readings": integer(),
               "relative_error": number(), "corrected_m": number(), "residual_m": number(),
               "error_mean_m": number(), "error_max_m": number(), "corrected_ls_m": number(), "residual_ls_m": number()}),
    );
    json!({
        "Error": object(&["error"], json!({"error": object(&["code", "message", "details"], json!({
            "code": string(), "message": string(),
            "details": {"type": "array", "items": {"type": "object", "description": "{field, message} or {line, field, message}"}}}))})),
        "Health": object(&["status"], json!({"status": string()})),
        "Login": object(&["username", "password"], json!({"username": string(), "password": string()})),
        "Session": object(&["user", "csrf_token", "expires_ms", "must_change_password"], json!({
            "user": schema_ref("User"), "csrf_token": string(), "expires_ms": integer(), "must_change_password": {"type": "boolean"}})),
        "PasswordChange": object(&["current_password", "new_password"], json!({"current_password": string(), "new_password": string()})),
        "Me": object(&["username", "role"], json!({"user_id": integer(), "username": string(), "role": string(),
            "must_change_password": {"type": "boolean"}, "via": string()})),
        "User": object(&["id", "username", "role"], json!({"id": integer(), "username": string(),
            "role": {"type": "string", "enum": ["admin", "operator", "viewer"]}, "must_change_password": {"type": "boolean"}, "created_ms": integer()})),
        "NewUser": object(&["username", "password", "role"], json!({"username": string(), "password": string(),
            "role": {"type": "string", "enum": ["admin", "operator", "viewer"]}})),
        "UserChange": object(&[], json!({"role": {"type": "string", "enum": ["admin", "operator", "viewer"]}, "password": string()})),
        "Token": object(&["id", "name", "user_id", "revoked"], json!({"id": integer(), "name": string(), "user_id": integer(),
            "token": {"type": "string", "description": "only in the answer that made it"}, "revoked": {"type": "boolean"}, "created_ms": integer()})),
        "NewToken": object(&["name"], json!({"name": string()})),
        "FieldInput": field_input,
        "Field": object(&["id", "name", "cell_length_m", "cell_width_m", "lean_deg", "cells_along", "cells_across"], json!({
            "id": integer(), "name": string(), "cell_length_m": number(), "cell_width_m": number(), "lean_deg": number(),
            "cells_along": integer(), "cells_across": integer(), "origin": schema_ref("Origin"),
            "column_width_m": number(), "row_length_m": number(), "cell_area_ha": number(), "area_ha": number(),
            "has_prescription": {"type": "boolean"}, "created_ms": integer(), "updated_ms": integer()})),
        "Origin": object(&["lat", "lon", "bearing_deg"], json!({"lat": number(), "lon": number(), "bearing_deg": number()})),
        "Prescription": object(&["cells"], json!({"unit": string(), "default_rate": number(),
            "cells": {"type": "array", "items": object(&["m", "n", "rate"], json!({"m": integer(), "n": integer(), "rate": number()}))}})),
        "PrescriptionSummary": object(&["cells", "min_rate", "max_rate", "mean_rate", "total_product"], json!({
            "cells": integer(), "explicit_cells": integer(), "min_rate": number(), "max_rate": number(), "mean_rate": number(),
            "total_product": number(), "product_unit": string(), "unit": string(), "default_rate": number(), "area_ha": number()})),
        "PrescriptionAnswer": object(&["field_id", "source_format", "summary"], json!({"field_id": integer(),
            "source_format": string(), "summary": schema_ref("PrescriptionSummary")})),
        "ImplementInput": object(&["name", "working_width_m", "wheel_diameter_m", "sensors"], json!({
            "name": string(), "working_width_m": number(), "wheel_diameter_m": number(),
            "sensors": {"type": "array", "items": sensor}, "primary_sensor": string()})),
        "Implement": object(&["id", "name", "working_width_m", "wheel_diameter_m", "sensors", "primary_sensor"], json!({
            "id": integer(), "name": string(), "working_width_m": number(), "wheel_diameter_m": number(),
            "sensors": {"type": "array", "items": object(&["name", "pulses_per_rev", "metres_per_pulse"],
                json!({"name": string(), "pulses_per_rev": integer(), "metres_per_pulse": number()}))},
            "primary_sensor": string(), "calibrations": integer(), "created_ms": integer(), "updated_ms": integer()})),
        "NewDevice": object(&["name"], json!({"name": string()})),
        "Device": object(&["id", "name", "revoked"], json!({"id": integer(), "name": string(),
            "token": {"type": "string", "description": "only in the answer that made it"}, "revoked": {"type": "boolean"},
            "created_ms": integer(), "revoked_ms": integer()})),
        "CalibrationInput": object(&["name", "implement_id", "pole_spacing_m", "kind"], json!({"name": string(),
            "implement_id": integer(), "pole_spacing_m": number(), "kind": {"type": "string", "enum": ["calibration", "validation"]},
            "coefficients": {"type": "object", "additionalProperties": number()}})),
        "CalibrationListItem": object(&["id", "name", "kind"], json!({"id": integer(), "name": string(), "implement_id": integer(),
            "kind": string(), "pole_spacing_m": number(), "runs": integer(), "created_ms": integer()})),
        "Calibration": object(&["id", "kind", "pole_spacing_m", "runs", "sensors"], json!({"id": integer(), "name": string(),
            "implement_id": integer(), "kind": string(), "pole_spacing_m": number(), "runs": integer(),
            "sensors": {"type": "object", "additionalProperties": object(&["coefficient", "least_squares_scale", "poles", "warnings"], json!({
                "coefficient": number(), "measured_coefficient": number(), "least_squares_scale": number(),
                "poles": {"type": "array", "items": pole}, "warnings": {"type": "array", "items": {"type": "object"}}}))}})),
        "Attach": object(&["device_id"], json!({"device_id": integer()})),
        "JobInput": object(&["name", "field_id", "implement_id", "device_id"], json!({"name": string(), "field_id": integer(),
            "implement_id": integer(), "device_id": integer(), "coefficient": number(), "calibration_id": integer(),
            "start_direction": {"type": "string", "enum": ["forward", "reverse"]}})),
        "JobListItem": object(&["id", "name", "state"], json!({"id": integer(), "name": string(), "state": string(),
            "field_id": integer(), "implement_id": integer(), "device_id": integer(), "created_ms": integer(), "finished_ms": integer()})),
        "Job": object(&["id", "state", "pass", "direction", "applying", "raw_distance_m", "distance_m", "m", "n", "rate", "speed_m_s", "warnings"], json!({
            "id": integer(), "name": string(), "state": {"type": "string", "enum": ["running", "finished"]},
            "phase": {"type": "string", "enum": ["waiting", "applying", "paused", "turning", "finished"]},
            "pass": integer(), "direction": {"type": "string", "enum": ["forward", "reverse"]}, "applying": {"type": "boolean"},
            "raw_distance_m": number(), "distance_m": number(), "m": integer(), "n": integer(), "rate": number(), "unit": string(),
            "speed_m_s": number(), "flow_kg_min": number(), "area_ha": number(), "amount_kg": number(),
            "coefficients": {"type": "object", "additionalProperties": number()},
            "warnings": {"type": "array", "items": {"type": "object"}},
            "bridge": object(&["online"], json!({"online": {"type": "boolean"}, "connected": {"type": "boolean"}, "last_seen_ms": integer()}))})),
        "KeyPress": object(&["key"], json!({"key": {"type": "string", "enum": ["pass_start", "pass_end", "pause", "resume", "marker"]}})),
        "Recompute": object(&[], json!({"coefficient": number(), "calibration_id": integer()})),
        "Stay": object(&["pass", "m", "n", "from_m", "to_m", "area_ha", "rate", "amount_kg"], json!({"pass": integer(), "m": integer(),
            "n": integer(), "from_m": number(), "to_m": number(), "area_ha": number(), "rate": number(), "amount_kg": number()})),
        "Run": object(&["readings"], json!({"readings": {"type": "array", "items": object(&["pole", "raw_m"], json!({
            "pole": integer(), "raw_m": {"type": "object", "additionalProperties": number()}}))}})),
        "Capacity": object(&["cell_length_m", "tolerance", "statistic", "sensors"], json!({"cell_length_m": number(),
            "tolerance": number(), "statistic": {"type": "string", "enum": ["mean", "max"]}, "coefficient": number(),
            "sensors": {"type": "object", "additionalProperties": object(&["allowed_error_m", "max_row_length_m"], json!({
                "coefficient": number(), "allowed_error_m": number(), "max_row_length_m": number(),
                "errors": {"type": "array", "items": object(&["true_m", "error_m"], json!({"pole": integer(), "true_m": number(),
                    "error_m": number(), "positioning_error": number(), "within_tolerance": {"type": "boolean"}}))}}))}})),
    })
}

/// The whole document.
pub(crate) fn document() -> Value {
    let mut paths = Map::new();
    for route in ROUTES {
        let entry = paths
            .entry(route.path.to_string())
            .or_insert_with(|| json!({}));
        entry[route.method.as_str().to_ascii_lowercase()] = operation(route);
    }
    json!({
        "openapi": "3.0.3",
        "info": {
            "title": "wheelgrid",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Variable-rate fertilizing without GPS. Errors are {\"error\":{\"code\",\"message\",\"details\"}}. \
                            The bridge's WebSocket protocol is in docs/bridge-protocol.md."
        },
        "components": {
            "securitySchemes": {
                "bearer": {"type": "http", "scheme": "bearer", "description": "an API token (wgu_...) or WHEELGRID_BOOTSTRAP_TOKEN"},
                "session": {"type": "apiKey", "in": "cookie", "name": "wheelgrid_session",
                            "description": "from POST /api/v1/session; requests that change something also send X-CSRF-Token"}
            },
            "schemas": schemas(),
        },
        "security": [{"bearer": []}, {"session": []}],
        "paths": paths,
    })
}

/// `GET /api/v1/openapi.json`
pub(crate) async fn serve() -> Json<Value> {
    Json(document())
}
