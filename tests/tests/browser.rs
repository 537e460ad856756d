//! The pages in a real headless browser: Debian's Chromium driven by Playwright
//! (`tests/browser/pages.mjs`). `.ci/test` installs both on a fresh machine.

use reqwest::{Method, StatusCode};
use serde_json::json;
use std::process::Command;
use wheelgrid_tests::{Server, binary, north_12, paper_implement, send, workspace_root};

#[tokio::test]
async fn the_pages_work_in_a_browser() {
    let browser_dir = workspace_root().join("tests/browser");
    assert!(
        browser_dir.join("node_modules/playwright-core").exists()
            && std::path::Path::new("/usr/bin/chromium").exists(),
        "the browser tests need Chromium and playwright-core: run `bash .ci/test` (it installs them), \
         or `apt-get install chromium` and `npm ci --prefix tests/browser`"
    );
    let server = Server::start().await;
    let (status, _) = send(server.admin(Method::POST, "/api/v1/users").json(&json!({
        "username": "office", "password": "one-time-password-1", "role": "operator"})))
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, _) = send(server.admin(Method::POST, "/api/v1/users").json(&json!({
        "username": "chief", "password": "one-time-password-2", "role": "admin"})))
    .await;
    assert_eq!(status, StatusCode::CREATED);
    // The implement the browser calibrates; the live job's is the same kind, named apart.
    let mut implement = paper_implement();
    implement["name"] = json!("2BFJ-6 (calibrated here)");
    send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&implement),
    )
    .await;
    // The live job, streamed by the bridge the browser test starts.
    let live = server.seed_job(0.038).await;
    // A second job, driven only from the cab page.
    let (cab_device, _) = server.device("cab-phone").await;
    let mut field = north_12();
    field["name"] = json!("Cab field");
    let (_, field) = send(server.admin(Method::POST, "/api/v1/fields").json(&field)).await;
    let field_id = field["id"].as_i64().expect("field");
    send(
        server
            .admin(
                Method::PUT,
                &format!("/api/v1/fields/{field_id}/prescription"),
            )
            .json(&json!({"default_rate": 150, "cells": []})),
    )
    .await;
    let (status, cab_job) = send(server.admin(Method::POST, "/api/v1/jobs").json(&json!({
        "name": "Cab job", "field_id": field_id, "implement_id": live.implement_id, "device_id": cab_device}))).await;
    assert_eq!(status, StatusCode::CREATED, "{cab_job}");
    // A boom of three sections over 6 m columns whose rate names the column.
    let mut boom = paper_implement();
    boom["name"] = json!("Boom 12 m");
    boom["working_width_m"] = json!(12);
    boom["sections"] = json!([{"width_m": 4}, {"width_m": 4}, {"width_m": 4}]);
    let boom_field = json!({"name": "Boom field", "cell_length_m": 40, "cell_width_m": 6,
        "cells_along": 7, "cells_across": 4});
    let cells: Vec<_> = (1..=7)
        .flat_map(|m| (1..=4).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * n})))
        .collect();
    let boom_job = server
        .seed_job_with(
            "boom-bridge",
            boom_field,
            json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
            boom,
            0.038,
        )
        .await;
    // A short strip for the dead spot: 80 m rows of two cells, a bridge on the implement
    // (protocol 2) whose counter the browser test prints itself, no slip.
    let dip_field = json!({"name": "Dip strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 2, "cells_across": 2});
    let dip_cells: Vec<_> = (1..=2)
        .flat_map(|m| (1..=2).map(move |n| json!({"m": m, "n": n, "rate": 100 * m + 10 * n})))
        .collect();
    let mut dip_implement = paper_implement();
    dip_implement["name"] = json!("2BFJ-6 (dip)");
    let dip_job = server
        .seed_job_with(
            "dip-bridge",
            dip_field,
            json!({"unit": "kg/ha", "default_rate": 0, "cells": dip_cells}),
            dip_implement,
            0.0,
        )
        .await;
    // A 300 m row of 1 m cells driven once: a pass of about 300 stays, more than the
    // report's table lists before it is asked for the rest.
    let long_field = json!({"name": "Long strip", "cell_length_m": 1, "cell_width_m": 3.6,
        "cells_along": 300, "cells_across": 1});
    let mut long_implement = paper_implement();
    long_implement["name"] = json!("2BFJ-6 (long strip)");
    let long_job = server
        .seed_job_with(
            "long-bridge",
            long_field,
            json!({"unit": "kg/ha", "default_rate": 120, "cells": []}),
            long_implement,
            0.0,
        )
        .await;
    wheelgrid_tests::simulate_passes(&server, &long_job, 1, 300.0, None).await;
    // The product the job started from the form spreads.
    let (status, _) = send(server.admin(Method::POST, "/api/v1/products").json(&json!({
        "name": "Urea 46", "n_percent": 46, "p2o5_percent": 0, "k2o_percent": 0, "s_percent": 0})))
    .await;
    assert_eq!(status, StatusCode::CREATED);
    // A bridge with nothing attached: the browser starts a job on it from the form.
    let (_, free_token) = server.device("field-bridge").await;
    let shots = std::env::var("WG_SHOTS")
        .unwrap_or_else(|_| server.dir.path().join("shots").display().to_string());
    let output = tokio::task::spawn_blocking({
        let base = server.base.clone();
        let bridge = binary("wheelgrid-bridge");
        let live_job = live.job_id.to_string();
        let cab_job = cab_job["id"].to_string();
        move || {
            Command::new("node")
                .arg("pages.mjs")
                .current_dir(browser_dir)
                .env("WG_BASE", base)
                .env("WG_USER", "office")
                .env("WG_PASS", "one-time-password-1")
                .env("WG_ADMIN", "chief")
                .env("WG_ADMIN_PASS", "one-time-password-2")
                .env("WG_LIVE_JOB", live_job)
                .env("WG_CAB_JOB", cab_job)
                .env("WG_BRIDGE", bridge)
                .env("WG_DEVICE_TOKEN", live.device_token)
                .env("WG_FREE_DEVICE_TOKEN", free_token)
                .env("WG_BOOM_JOB", boom_job.job_id.to_string())
                .env("WG_BOOM_TOKEN", boom_job.device_token)
                .env("WG_DIP_JOB", dip_job.job_id.to_string())
                .env("WG_DIP_TOKEN", dip_job.device_token)
                .env("WG_LONG_JOB", long_job.job_id.to_string())
                .env("WG_SHOTS", shots)
                .output()
                .expect("node runs")
        }
    })
    .await
    .expect("joined");
    let out = String::from_utf8_lossy(&output.stdout);
    let err = String::from_utf8_lossy(&output.stderr);
    // The steps' lines and the measured figures, shown with --nocapture.
    println!("{out}");
    assert!(
        output.status.success(),
        "browser tests failed:\n{out}\n{err}"
    );
    assert!(out.contains(" passed, 0 failed"), "{out}");
}

/// The slip learned along the row on the live map and the report
/// (`tests/browser/slip.mjs`): a job on a strip of ten 40 m cells whose rows end at
/// 396 m, with a reference mark halfway, started with 2 % given by hand; the script
/// drives it two passes with the real bridge's simulator while it watches.
#[tokio::test]
async fn the_live_map_draws_the_slip_learned_along_the_row() {
    let browser_dir = workspace_root().join("tests/browser");
    assert!(
        browser_dir.join("node_modules/playwright-core").exists()
            && std::path::Path::new("/usr/bin/chromium").exists(),
        "the browser tests need Chromium and playwright-core: run `bash .ci/test`"
    );
    let server = Server::start().await;
    let field = json!({"name": "Anchored strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 10, "cells_across": 2, "marks_m": [200], "row_length_m": 396});
    let cells: Vec<_> = (1..=10)
        .flat_map(|m| (1..=2).map(move |n| json!({"m": m, "n": n, "rate": 100 + 10 * m + n})))
        .collect();
    let seeded = server
        .seed_job_on(
            field,
            json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
            paper_implement(),
            0.02,
        )
        .await;
    server.signed_in("agronomist", "viewer").await;
    let shots = std::env::var("WG_SHOTS").ok();
    let output = tokio::task::spawn_blocking({
        let base = server.base.clone();
        let bridge = binary("wheelgrid-bridge");
        move || {
            let mut command = Command::new("node");
            command
                .arg("slip.mjs")
                .current_dir(browser_dir)
                .env("WG_BASE", base)
                .env("WG_USER", "agronomist")
                .env("WG_PASS", "another-long-password")
                .env("WG_JOB", seeded.job_id.to_string())
                .env("WG_BRIDGE", bridge)
                .env("WG_DEVICE_TOKEN", seeded.device_token);
            if let Some(shots) = shots {
                command.env("WG_SHOTS", shots);
            }
            command.output().expect("node runs")
        }
    })
    .await
    .expect("joined");
    let out = String::from_utf8_lossy(&output.stdout);
    let err = String::from_utf8_lossy(&output.stderr);
    println!("{out}");
    assert!(
        output.status.success(),
        "the slip in the browser:\n{out}\n{err}"
    );
    let seen: serde_json::Value = serde_json::from_str(out.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("{e}: {out}"));
    // The band's pixel is the colour of the profile's first known bin.
    assert_eq!(seen["band"]["pixel"], seen["band"]["want"], "{seen}");
    assert!(
        seen["band"]["bins"].as_u64().is_some_and(|n| n > 0),
        "{seen}"
    );
}
