//! The OpenAPI 3.1 document at `/api/v1/openapi.json`, built from [`crate::api::ROUTES`] so
//! it lists exactly the routes the server has.

use crate::api::{ROUTES, Route, calibrations, devices, fields, implements, users};
use crate::auth::Access;
use crate::service;
use axum::Json;
use schemars::generate::SchemaSettings;
use schemars::{Schema, SchemaGenerator};
use serde_json::{Map, Value, json};

fn schema_ref(name: &str) -> Value {
    match name.strip_suffix("[]") {
        Some(item) => {
            json!({"type": "array", "items": {"$ref": format!("#/components/schemas/{item}")}})
        }
        None => json!({"$ref": format!("#/components/schemas/{name}")}),
    }
}

/// The names of a path's `{parameters}`, in order; every one is a numeric id.
fn path_parameters(path: &str) -> impl Iterator<Item = &str> {
    path.split('/')
        .filter_map(|s| s.strip_prefix('{')?.strip_suffix('}'))
}

/// The query parameters of a query type, one a property of its schema.
fn query_parameters(query: fn(&mut SchemaGenerator) -> Schema) -> Vec<Value> {
    let mut generator = SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let mut schema = query(&mut generator).to_value();
    integer_bounds(&mut schema);
    let required = schema["required"].as_array().cloned().unwrap_or_default();
    let Some(properties) = schema["properties"].as_object() else {
        return Vec::new();
    };
    properties
        .iter()
        .map(|(name, property)| {
            let mut property = property.clone();
            // A query's value is text or absent, never `null` (a tool would send the word).
            if let Some(Value::Array(types)) = property.get_mut("type") {
                types.retain(|t| t != "null");
            }
            let mut parameter = json!({"name": name, "in": "query",
                "required": required.contains(&json!(name)), "schema": property});
            if let Some(description) = property.get("description") {
                parameter["description"] = description.clone();
            }
            parameter
        })
        .collect()
}

/// The media type and body schema of an answer in `?format=` `format`, JSON aside.
fn format_media(format: &str) -> Option<(&'static str, Value)> {
    match format {
        "csv" => Some(("text/csv", json!({"type": "string"}))),
        "geojson" => Some(("application/geo+json", json!({"type": "object"}))),
        "shapefile" | "isoxml" => Some((
            "application/zip",
            json!({"type": "string", "format": "binary"}),
        )),
        _ => None,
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
    let mut parameters = Vec::new();
    for name in path_parameters(route.path) {
        parameters.push(
            // Ids are the database's positive 64-bit integers; past that, 400.
            json!({"name": name, "in": "path", "required": true,
                "schema": {"type": "integer", "format": "int64", "minimum": 1, "maximum": i64::MAX}}),
        );
    }
    if let Some(query) = route.query {
        parameters.extend(query_parameters(query));
    }
    if !parameters.is_empty() {
        op.insert("parameters".into(), Value::Array(parameters.clone()));
    }
    if let Some(body) = route.body {
        let content = if body == "PrescriptionUpload" {
            json!({
                "text/csv": {"schema": {"type": "string", "minLength": 1, "description": "header m,n,rate then one cell a line"}},
                "application/json": {"schema": schema_ref("Prescription")},
                "application/geo+json": {"schema": {"type": "object", "description": "FeatureCollection of polygons with a numeric rate property"}},
                "application/zip": {"schema": {"type": "string", "format": "binary", "minLength": 1, "description": "a zipped Shapefile: one polygon layer (.shp, .shx, .dbf, and .prj when present) in WGS84 longitude/latitude or a WGS84 UTM zone, the rate a numeric attribute (?rate_field=); or ISO 11783-10 TaskData: TASKDATA/TASKDATA.XML with its binary files (?task=)"}},
                "application/xml": {"schema": {"type": "string", "minLength": 1, "description": "an ISO 11783-10 TASKDATA.XML, version 3 or 4, its task's treatment zones as polygons"}}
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
    let mut ok = match answer {
        Some(schema) => {
            json!({"description": "success", "content": {"application/json": {"schema": schema_ref(schema)}}})
        }
        None => json!({"description": "success"}),
    };
    // A `?format=` other than JSON answers in its own media type.
    let formats = parameters
        .iter()
        .find(|p| p["name"] == "format")
        .and_then(|p| p["schema"]["enum"].as_array())
        .cloned()
        .unwrap_or_default();
    for format in formats.iter().filter_map(Value::as_str) {
        if let Some((media, schema)) = format_media(format) {
            ok["content"][media] = json!({"schema": schema});
        }
    }
    responses.insert(status.to_string(), ok);
    let error = json!({"description": "error", "content": {"application/json": {"schema": schema_ref("Error")}}});
    // Every answer but success is an `Error`: a bad query or body (400), a credential
    // missing or wrong (401) or not enough (403, or a one-time password to change
    // first), an id that is not there (404), a state that forbids it (409), a body too large (413) or of another media type (415) or that fails
    // its checks (422), a request that took too long (408), office threads too busy
    // (503), a fault of the server's own (500).
    let mut codes = vec!["400", "408", "500", "503"];
    if route.access != Access::Public {
        // 422 also for a query that fails its checks.
        codes.extend(["401", "403", "409", "422"]);
    } else if route.body.is_some() {
        // Signing in: a wrong name or password.
        codes.push("401");
    }
    // An id that is not there; and a sign-out with an API token, which has no session.
    if route.path.contains("{id}") || route.path == "/api/v1/session" {
        codes.push("404");
    }
    if route.body.is_some() {
        codes.extend(["413", "415", "422"]);
    }
    // Routes that check a password: too many wrong ones wait (429, Retry-After); a live
    // feed past the user's few open ones (429 `too_many_feeds`).
    if (route.path.starts_with("/api/v1/session") && route.body.is_some())
        || route.path.ends_with("/live")
    {
        codes.push("429");
    }
    codes.sort_unstable();
    codes.dedup();
    for code in codes {
        responses.insert(code.into(), error.clone());
    }
    op.insert("responses".into(), Value::Object(responses));
    Value::Object(op)
}

/// The schemas of the components: derived from the types the handlers take and answer
/// (with serde's renames, tags, flattening and optional fields), so they cannot drift
/// from what the server does. Each is named as the route table names it.
fn schemas() -> Map<String, Value> {
    let mut generator = SchemaSettings::draft2020_12()
        .with(|s| s.definitions_path = "/components/schemas".into())
        .into_generator();
    generator.subschema_for::<crate::error::ErrorBody>();
    generator.subschema_for::<crate::Health>();
    generator.subschema_for::<users::LoginBody>();
    generator.subschema_for::<service::users::SessionView>();
    generator.subschema_for::<service::users::PasswordBody>();
    generator.subschema_for::<users::MeView>();
    generator.subschema_for::<users::MeChangeBody>();
    generator.subschema_for::<service::users::UserView>();
    generator.subschema_for::<users::NewUserBody>();
    generator.subschema_for::<users::UserChangeBody>();
    generator.subschema_for::<users::TokenView>();
    generator.subschema_for::<users::NewTokenBody>();
    generator.subschema_for::<fields::FieldBody>();
    generator.subschema_for::<fields::FieldView>();
    generator.subschema_for::<service::prescriptions::UploadAnswer>();
    generator.subschema_for::<wheelgrid_core::prescription::RateRaster>();
    generator.subschema_for::<implements::ImplementBody>();
    generator.subschema_for::<implements::ImplementView>();
    generator.subschema_for::<service::metering::CatchTestBody>();
    generator.subschema_for::<implements::CatchTestView>();
    generator.subschema_for::<devices::DeviceBody>();
    generator.subschema_for::<devices::DeviceView>();
    generator.subschema_for::<devices::CountsView>();
    generator.subschema_for::<service::calibrations::CalibrationBody>();
    generator.subschema_for::<service::calibrations::RenameBody>();
    generator.subschema_for::<calibrations::CalibrationSummary>();
    generator.subschema_for::<service::calibrations::CalibrationView>();
    generator.subschema_for::<wheelgrid_core::calibration::Run>();
    generator.subschema_for::<wheelgrid_core::calibration::CapacityReport>();
    generator.subschema_for::<calibrations::AttachBody>();
    generator.subschema_for::<service::jobs::JobBody>();
    generator.subschema_for::<crate::service::job_view::JobListItem>();
    generator.subschema_for::<crate::service::job_view::JobView>();
    generator.subschema_for::<service::jobs::KeyBody>();
    generator.subschema_for::<service::jobs::RecomputeBody>();
    generator.subschema_for::<service::jobs::RecomputePreview>();
    generator.subschema_for::<service::jobs::ArchiveBody>();
    generator.subschema_for::<wheelgrid_core::job::Stay>();
    generator.subschema_for::<crate::service::job_view::CellRecord>();
    generator.subschema_for::<service::products::ProductBody>();
    generator.subschema_for::<service::products::ProductView>();
    generator.subschema_for::<service::notes::NotesBody>();
    generator.subschema_for::<service::notes::NotesView>();
    generator.subschema_for::<service::records::Application>();
    generator.subschema_for::<crate::api::records::SettingsBody>();
    let mut schemas = generator.take_definitions(true);
    // The JSON upload form is read by the prescription parser, not by serde: its shape
    // is the parser's, written out here.
    schemas.insert(
        "Prescription".into(),
        json!({"type": "object", "required": ["cells"], "properties": {
            "unit": {"type": "string", "pattern": unit_pattern()}, "default_rate": {"type": "number", "minimum": 0},
            "cells": {"type": "array", "items": {"type": "object", "required": ["m", "n", "rate"],
                "properties": {"m": {"type": "integer", "minimum": 1}, "n": {"type": "integer", "minimum": 1},
                    "rate": {"type": "number", "minimum": 0}}}}}}),
    );
    for schema in schemas.values_mut() {
        integer_bounds(schema);
        tuples_as_items(schema);
    }
    // An upload names no field beside these: the parser refuses any other.
    schemas["Prescription"]["additionalProperties"] = json!(false);
    schemas["Prescription"]["properties"]["cells"]["items"]["additionalProperties"] = json!(false);
    // The record of a job with a product gives each stay its nutrients (the exports add
    // them beside the core's stay).
    if let Some(Value::Object(stay)) = schemas
        .get_mut("Stay")
        .and_then(|s| s.get_mut("properties"))
    {
        stay.insert(
            "nutrients".into(),
            json!({"description": "For a job with a product: the stay's nutrients, from its measured amount where it has one, else its commanded one",
                "anyOf": [{"$ref": "#/components/schemas/Nutrients"}, {"type": "null"}]}),
        );
    }
    for (body, property) in NAMED_BODIES {
        if let Some(Value::Object(name)) = schemas
            .get_mut(*body)
            .and_then(|s| s.get_mut("properties"))
            .and_then(|p| p.get_mut(*property))
        {
            // The pattern says the length too, counted as the server counts it.
            name.remove("minLength");
            name.remove("maxLength");
            name.insert("pattern".into(), name_pattern().into());
        }
    }
    schemas
}

/// The bodies, and their property, checked by `service::check_name`.
const NAMED_BODIES: &[(&str, &str)] = &[
    ("FieldInput", "name"),
    ("ImplementInput", "name"),
    ("NewDevice", "name"),
    ("CalibrationInput", "name"),
    ("CalibrationChange", "name"),
    ("JobInput", "name"),
    ("NewToken", "name"),
    ("ProductInput", "name"),
    ("Settings", "farm_name"),
];

/// `service::check_name` as a pattern: 1 to `MAX_NAME_CHARS` characters once the spaces
/// at its ends are trimmed, none of them a control or text-direction character
/// (`validate::hidden_char`). The spaces trimmed are those that are not control
/// characters themselves.
fn name_pattern() -> String {
    let middle = crate::service::MAX_NAME_CHARS - 2;
    format!(
        "^[{SPACE}]*[^{SPACE}{HIDDEN}](?:[^{HIDDEN}]{{0,{middle}}}[^{SPACE}{HIDDEN}])?[{SPACE}]*$"
    )
}

/// A rate's unit as the prescription reader takes it (docs/api.md, "Prescriptions"): a
/// product unit without spaces at its ends or hidden characters, then `/ha` or `/ac`, at
/// most `MAX_UNIT_CHARS` characters in all.
pub(crate) fn unit_pattern() -> String {
    let middle = wheelgrid_core::prescription::MAX_UNIT_CHARS - "/ha".len() - 2;
    format!("^[^{SPACE}{HIDDEN}](?:[^{HIDDEN}]{{0,{middle}}}[^{SPACE}{HIDDEN}])?/(?:ha|ac)$")
}

/// The control and text-direction characters `validate::hidden_char` refuses, as a
/// pattern's character range.
const HIDDEN: &str = r"\u0000-\u001F\u007F-\u009F\u061C\u200E\u200F\u202A-\u202E\u2066-\u2069";

/// The spaces Rust's `trim` takes from a text's ends that are not [`HIDDEN`] already.
const SPACE: &str = r" \u00A0\u1680\u2000-\u200A\u2028\u2029\u202F\u205F\u3000";

/// Gives every integer of a sized format (`uint32`, `int64`, ...) the bounds of its type,
/// which schemars leaves out: past them the server answers 422, so the document says so.
fn integer_bounds(schema: &mut Value) {
    match schema {
        Value::Object(map) => {
            let bounds = match map.get("format").and_then(Value::as_str) {
                Some("uint8") => Some((0, i128::from(u8::MAX))),
                Some("uint16") => Some((0, i128::from(u16::MAX))),
                Some("uint32") => Some((0, i128::from(u32::MAX))),
                Some("uint64" | "uint") => Some((0, i128::from(u64::MAX))),
                Some("int32") => Some((i128::from(i32::MIN), i128::from(i32::MAX))),
                Some("int64" | "int") => Some((i128::from(i64::MIN), i128::from(i64::MAX))),
                _ => None,
            };
            if let Some((min, max)) = bounds {
                map.entry("minimum").or_insert_with(|| integer(min));
                map.entry("maximum").or_insert_with(|| integer(max));
            }
            map.values_mut().for_each(integer_bounds);
        }
        Value::Array(items) => items.iter_mut().for_each(integer_bounds),
        _ => {}
    }
}

/// Writes a tuple's `prefixItems` (JSON Schema 2020-12) as `items` any of them: some
/// OpenAPI tools read `prefixItems` as the older drafts' `items` array and refuse the
/// document. The tuples here are pairs of whole numbers, whose bounds stay.
fn tuples_as_items(schema: &mut Value) {
    match schema {
        Value::Object(map) => {
            if let Some(prefix) = map.remove("prefixItems") {
                map.insert("items".into(), json!({"anyOf": prefix}));
            }
            map.values_mut().for_each(tuples_as_items);
        }
        Value::Array(items) => items.iter_mut().for_each(tuples_as_items),
        _ => {}
    }
}

/// An integer of any 64-bit type as a JSON number.
fn integer(v: i128) -> Value {
    match (i64::try_from(v), u64::try_from(v)) {
        (Ok(i), _) => json!(i),
        (_, Ok(u)) => json!(u),
        _ => Value::Null,
    }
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
        "openapi": "3.1.0",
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
            "schemas": Value::Object(schemas()),
        },
        "security": [{"bearer": []}, {"session": []}],
        "paths": paths,
    })
}

/// `GET /api/v1/openapi.json`
pub(crate) async fn serve() -> Json<Value> {
    Json(document())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sized_integer_carries_its_types_bounds() {
        fn visit(v: &Value, found: &mut Vec<(String, Value, Value)>) {
            match v {
                Value::Object(map) => {
                    if let Some(format) = map.get("format").and_then(Value::as_str)
                        && format.contains("int")
                    {
                        found.push((
                            format.into(),
                            map["minimum"].clone(),
                            map["maximum"].clone(),
                        ));
                    }
                    map.values().for_each(|v| visit(v, found));
                }
                Value::Array(items) => items.iter().for_each(|v| visit(v, found)),
                _ => {}
            }
        }
        let mut found = Vec::new();
        visit(&document(), &mut found);
        assert!(
            found
                .iter()
                .any(|(f, _, max)| f == "uint32" && max == &json!(u32::MAX))
        );
        assert!(
            found
                .iter()
                .any(|(f, min, _)| f == "int64" && min == &json!(1)),
            "path ids"
        );
        for (format, min, max) in &found {
            assert!(
                min.is_number() && max.is_number(),
                "{format}: {min} to {max}"
            );
        }
    }

    #[test]
    fn every_schema_a_route_names_is_in_the_document() {
        let document = document();
        let schemas = &document["components"]["schemas"];
        let named = ROUTES
            .iter()
            .flat_map(|r| [r.body, r.answer.1])
            .flatten()
            .map(|name| name.trim_end_matches("[]"))
            .filter(|name| *name != "PrescriptionUpload");
        for name in named.chain(["Error"]) {
            assert!(schemas.get(name).is_some(), "no schema {name}");
        }
    }

    #[test]
    fn a_query_is_described_parameter_by_parameter() {
        let document = document();
        let parameters =
            &document["paths"]["/api/v1/calibrations/{id}/capacity"]["get"]["parameters"];
        let named = |name: &str| {
            parameters
                .as_array()
                .and_then(|all| all.iter().find(|p| p["name"] == name))
                .cloned()
                .unwrap_or_else(|| panic!("no parameter {name}: {parameters}"))
        };
        assert_eq!(named("id")["in"], "path");
        assert_eq!(named("cell_length_m")["required"], true);
        assert_eq!(named("tolerance")["in"], "query");
        assert_eq!(named("statistic")["required"], false);
        let statistic = named("statistic")["schema"]["anyOf"][0]["oneOf"].clone();
        let values: Vec<&Value> = statistic
            .as_array()
            .into_iter()
            .flatten()
            .map(|v| &v["const"])
            .collect();
        assert_eq!(values, [&json!("mean"), &json!("max")]);
    }
}
