//! What a farm sets up before its first job, made through the API: the demo field and
//! its prescription, the study's implement and calibration run, a bridge device, the
//! product (urea), and the running job that ties them together, with a note.

use crate::api::Api;
use anyhow::Context as _;
use reqwest::Method;
use serde_json::{Value, json};

/// The study's calibration run, built in so the demo runs from anywhere.
const PAPER_RUN_CSV: &str = include_str!("../../examples/paper-calibration.csv");

/// Cells along the demo field's 280 m rows.
pub(crate) const ALONG: u32 = 7;
/// Columns across the demo field, each five passes of the 3.6 m implement.
pub(crate) const ACROSS: u32 = 4;
/// The demo field's reference marks: the driver presses marker level with each, and the
/// live map shows the job re-anchoring there.
pub(crate) const MARKS_M: [f64; 2] = [100.0, 200.0];
/// The demo field's rows end a metre inside its last cells: the row's end is a mark too,
/// and the job learns the field's slip pass by pass (docs/method.md section 13).
pub(crate) const ROW_M: f64 = 279.0;

/// What the drive needs of the seeded farm.
pub(crate) struct Farm {
    /// The running job.
    pub(crate) job_id: i64,
    /// The bridge device's token.
    pub(crate) device_token: String,
}

/// Seeds the farm, every name carrying `tag`, and prints what was made.
pub(crate) async fn seed(api: &Api, tag: &str) -> anyhow::Result<Farm> {
    let (field_id, prescribed_kg) = field(api, tag).await?;
    let implement_id = implement(api, tag).await?;
    let calibration_id = calibration(api, tag, implement_id).await?;
    let (device_id, device) = api
        .create(
            "/api/v1/devices",
            json!({"name": format!("demo bridge {tag}")}),
        )
        .await?;
    let device_token = device["token"]
        .as_str()
        .context("device token")?
        .to_string();
    // The product it spreads, so the record gives the nitrogen applied.
    let (product_id, _) = api
        .create(
            "/api/v1/products",
            json!({"name": format!("Urea 46 {tag}"), "n_percent": 46, "p2o5_percent": 0,
                "k2o_percent": 0, "s_percent": 0}),
        )
        .await?;
    let (job_id, job) = api
        .create(
            "/api/v1/jobs",
            json!({"name": format!("Demo field {tag}, urea"), "field_id": field_id, "implement_id": implement_id,
                "device_id": device_id, "calibration_id": calibration_id, "start_direction": "forward",
                "product_id": product_id}),
        )
        .await?;
    // What a driver notes before setting off; the report shows the latest version.
    api.call(
        Method::PUT,
        &format!("/api/v1/jobs/{job_id}/notes"),
        Some(json!({"text": "Dry, 12 °C, wind W 3 m/s; winter wheat at tillering (BBCH 25). Driver: demo."})),
    )
    .await?;
    println!(
        "seeded: field {field_id} ({ALONG} x {ACROSS} cells, {prescribed_kg:.1} kg prescribed), implement {implement_id}, \
         calibration {calibration_id} (u = {:.4} % proximity), device {device_id}, product {product_id} (urea, 46 % N), \
         job {job_id} with a note",
        job["coefficients"]["proximity"].as_f64().unwrap_or(0.0) * 100.0
    );
    Ok(Farm {
        job_id,
        device_token,
    })
}

/// The demo field and its prescription, rates rising towards the far corner (120 to
/// 210 kg/ha); answers its id and the product prescribed.
async fn field(api: &Api, tag: &str) -> anyhow::Result<(i64, f64)> {
    let (field_id, _) = api
        .create(
            "/api/v1/fields",
            json!({"name": format!("Demo field {tag}"), "cell_length_m": 40, "cell_width_m": 18, "lean_deg": 0,
                "cells_along": ALONG, "cells_across": ACROSS, "marks_m": MARKS_M, "row_length_m": ROW_M,
                "origin": {"lat": 43.83, "lon": 125.35, "bearing_deg": 12.5}}),
        )
        .await?;
    let cells: Vec<Value> = (1..=ALONG)
        .flat_map(|m| {
            (1..=ACROSS).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * (m + n)}))
        })
        .collect();
    let summary = api
        .call(
            Method::PUT,
            &format!("/api/v1/fields/{field_id}/prescription"),
            Some(json!({"unit": "kg/ha", "default_rate": 150, "cells": cells})),
        )
        .await?;
    let prescribed_kg = summary["summary"]["total_product"].as_f64().unwrap_or(0.0);
    Ok((field_id, prescribed_kg))
}

/// The study's implement, the 2BFJ-6 with an encoder and a proximity sensor, and a meter
/// on its feed roller with two catch tests (docs/method.md section 12).
async fn implement(api: &Api, tag: &str) -> anyhow::Result<i64> {
    let (implement_id, _) = api
        .create(
            "/api/v1/implements",
            json!({"name": format!("2BFJ-6 (the study's) {tag}"),
                "working_width_m": 3.6, "wheel_diameter_m": 0.62,
                "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30},
                    {"name": "meter", "kind": "meter"}],
                "primary_sensor": "proximity"}),
        )
        .await?;
    // The roller turned while the product was caught in a bucket and weighed, twice.
    for (pulses, kg) in CATCH_TESTS {
        api.create(
            &format!("/api/v1/implements/{implement_id}/catch-tests"),
            json!({"pulses": pulses, "kg": kg}),
        )
        .await?;
    }
    Ok(implement_id)
}

/// The demo implement's catch tests: about the simulated drive's 0.01 kg a pulse.
const CATCH_TESTS: [(u32, f64); 2] = [(2_500, 25.1), (2_480, 24.7)];

/// The study's calibration of the implement, poles every 25 m, with its runs.
async fn calibration(api: &Api, tag: &str, implement_id: i64) -> anyhow::Result<i64> {
    let (calibration_id, _) = api
        .create(
            "/api/v1/calibrations",
            json!({"name": format!("The study's run, poles every 25 m {tag}"), "implement_id": implement_id,
                "pole_spacing_m": 25, "kind": "calibration"}),
        )
        .await?;
    let runs = wheelgrid_core::calibration::parse_runs_csv(PAPER_RUN_CSV, 25.0)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for run in &runs {
        api.call(
            Method::POST,
            &format!("/api/v1/calibrations/{calibration_id}/runs"),
            Some(serde_json::to_value(run)?),
        )
        .await?;
    }
    Ok(calibration_id)
}
