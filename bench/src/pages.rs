//! A 400 ha job's pages opened in a browser: a 1,000 x 1,000-cell field of 2 m cells, a
//! zone map of 1,600 zones, and a finished job that worked every cell (a million stays).
//!
//! Streaming a million samples in would take a quarter of an hour, so, as `recompute`
//! does, this makes the job through the REST API, stops the server, writes the simulated
//! tractor's thousand passes into the device log with the server's own log writer code,
//! starts the server again and finishes the job (which replays the log). It then times
//! the requests each page makes over HTTP, and opens the field page, the live map and
//! the report in headless Chromium (`tests/browser/open_pages.mjs`, playwright-core from
//! `tests/browser/node_modules`), from the navigation to the map drawn.

use crate::api::Api;
use crate::recompute::{serve, write_drive};
use anyhow::Context;
use reqwest::Method;
use serde_json::{Value, json};
use std::time::Instant;
use wheelgrid_core::grid::{LocalPoint, Origin};
use wheelgrid_core::simulate::Drive;

const ORIGIN: Origin = Origin {
    lat: 52.1,
    lon: 5.1,
    bearing_deg: 0.0,
};

/// Cells along the rows and across, of `CELL_M` each way.
const CELLS: u32 = 1_000;
const CELL_M: f64 = 2.0;

/// 40 x 40 square zones of 50 m, rates 80 to 200 kg/ha.
fn zones() -> String {
    let side = f64::from(CELLS) * CELL_M / 40.0;
    let features: Vec<Value> = (0..40)
        .flat_map(|i| (0..40).map(move |j| (i, j)))
        .map(|(i, j)| {
            let (x0, y0) = (f64::from(i) * side, f64::from(j) * side);
            let ring: Vec<Value> = [
                (0.0, 0.0),
                (side, 0.0),
                (side, side),
                (0.0, side),
                (0.0, 0.0),
            ]
            .iter()
            .map(|(dx, dy)| {
                let p = ORIGIN.to_lat_lon(LocalPoint {
                    x: x0 + dx,
                    y: y0 + dy,
                });
                json!([p.lon, p.lat])
            })
            .collect();
            json!({"type": "Feature", "properties": {"rate": 80 + (i * 7 + j * 13) % 121},
                "geometry": {"type": "Polygon", "coordinates": [ring]}})
        })
        .collect();
    json!({"type": "FeatureCollection", "features": features}).to_string()
}

/// Runs it and prints the report.
pub async fn run(repeats: usize) -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("pages.db");
    let url = format!("sqlite://{}", path.display());
    let (server, _) = serve(&url).await?;
    let api = &server.api;
    let field = api
        .call(
            Method::POST,
            "/api/v1/fields",
            json!({"name": "400 ha", "cell_length_m": CELL_M, "cell_width_m": CELL_M,
            "cells_along": CELLS, "cells_across": CELLS,
            "origin": {"lat": ORIGIN.lat, "lon": ORIGIN.lon, "bearing_deg": ORIGIN.bearing_deg}}),
        )
        .await?["id"]
        .as_i64()
        .context("field id")?;
    api.put_raw(
        &format!("/api/v1/fields/{field}/prescription?default_rate=100"),
        "application/geo+json",
        zones().into_bytes(),
    )
    .await?;
    // The study's wheel and sensors on an implement as wide as a column.
    let implement = api
        .call(
            Method::POST,
            "/api/v1/implements",
            json!({"name": "2 m", "working_width_m": CELL_M, "wheel_diameter_m": 0.62,
            "sensors": [{"name": "encoder", "pulses_per_rev": 360}, {"name": "proximity", "pulses_per_rev": 30}],
            "primary_sensor": "proximity"}),
        )
        .await?["id"]
        .as_i64()
        .context("implement id")?;
    let (device, _) = api.device("400 ha").await?;
    let job = api.job("400 ha", field, implement, device).await?;
    server.stop().await?;

    // A thousand passes of the field's 2,000 m, a sample every 2 m.
    let drive = Drive {
        passes: CELLS,
        pass_length_m: f64::from(CELLS) * CELL_M,
        speed_m_s: 4.0,
        sample_period_ms: 500,
        ..Drive::default()
    };
    let written = write_drive(path, device, drive, usize::MAX).await?;
    let (server, restored_ms) = serve(&url).await?;
    let api = &server.api;
    let started = Instant::now();
    let done = api
        .call(
            Method::POST,
            &format!("/api/v1/jobs/{job}/finish"),
            json!({}),
        )
        .await?;
    println!(
        "pages: a {CELLS} x {CELLS}-cell field ({:.0} ha), its job driven in {} samples ({} messages): \
         the server started in {restored_ms:.0} ms, finished the job in {:.0} ms; {} stays, {:.1} ha worked",
        f64::from(CELLS * CELLS) * CELL_M * CELL_M / 10_000.0,
        written.1,
        written.0,
        started.elapsed().as_secs_f64() * 1000.0,
        done["stays"],
        done["area_ha"].as_f64().unwrap_or(0.0),
    );
    // The record is sealed after the finish has answered, as office work; the pages are
    // timed once it is, and the seal's time is its own figure.
    let sealing = Instant::now();
    loop {
        let view = api
            .call(Method::GET, &format!("/api/v1/jobs/{job}"), Value::Null)
            .await?;
        if view["seal"]["current"] == true {
            println!(
                "pages: the finished job's record sealed ({} stays and a close, each hashed) {:.1} s after the finish answered",
                done["stays"],
                sealing.elapsed().as_secs_f64()
            );
            break;
        }
        anyhow::ensure!(
            sealing.elapsed().as_secs() < 600,
            "the record was not sealed in 10 minutes"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }

    // What each page asks the server for, timed over HTTP (the first time, then the best
    // of `repeats`), and its size.
    let jar = crate::office::browser(api).await?;
    let page = reqwest::Client::builder()
        .cookie_provider(jar.clone())
        .build()?;
    for path in [
        format!("/fields/{field}"),
        format!("/api/v1/fields/{field}/prescription/rates"),
        format!("/jobs/{job}"),
        format!("/jobs/{job}/report"),
        format!("/api/v1/jobs/{job}/rates"),
        format!("/api/v1/jobs/{job}/as-applied/cells"),
        format!("/api/v1/jobs/{job}/as-applied?pass=0"),
        format!("/api/v1/jobs/{job}"),
    ] {
        let (mut first, mut best, mut bytes) = (0.0, f64::INFINITY, 0);
        for i in 0..=repeats {
            let started = Instant::now();
            let body = page
                .get(format!("{}{path}", api.base()))
                .send()
                .await?
                .error_for_status()?
                .bytes()
                .await?;
            let ms = started.elapsed().as_secs_f64() * 1000.0;
            if i == 0 {
                first = ms;
            } else {
                best = f64::min(best, ms);
            }
            bytes = body.len();
        }
        println!(
            "pages: GET {path}: {:.2} MB, first {first:.0} ms, then best {best:.0} ms",
            bytes as f64 / 1e6
        );
    }
    open_in_browser(api, &jar, field, job, repeats).await?;
    server.stop().await?;
    Ok(())
}

/// Opens the three pages in headless Chromium `repeats` times each and prints what
/// `tests/browser/open_pages.mjs` measured.
async fn open_in_browser(
    api: &Api,
    jar: &reqwest::cookie::Jar,
    field: i64,
    job: i64,
    repeats: usize,
) -> anyhow::Result<()> {
    use reqwest::cookie::CookieStore as _;
    let base: reqwest::Url = api.base().parse()?;
    let cookie = jar
        .cookies(&base)
        .context("the browser's session cookie")?
        .to_str()?
        .to_string();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/browser");
    let out = tokio::process::Command::new("node")
        .arg("open_pages.mjs")
        .current_dir(dir)
        .env("WG_BASE", api.base())
        .env("WG_COOKIE", cookie)
        .env("WG_FIELD", field.to_string())
        .env("WG_JOB", job.to_string())
        .env("WG_REPEATS", repeats.to_string())
        .output()
        .await
        .context("node tests/browser/open_pages.mjs")?;
    print!("{}", String::from_utf8_lossy(&out.stdout));
    anyhow::ensure!(
        out.status.success(),
        "open_pages.mjs: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}
