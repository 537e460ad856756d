//! The pages over plain HTTP: who may see them, sign-in and its CSRF, and that a viewer
//! is offered nothing that would change anything.

use reqwest::{Method, StatusCode, redirect};
use serde_json::{Value, json};
use wheelgrid_tests::{Server, send};

fn browser() -> reqwest::Client {
    reqwest::Client::builder()
        .cookie_store(true)
        .redirect(redirect::Policy::none())
        .build()
        .expect("client")
}

/// Signs in through the sign-in form, as a browser does; answers the client.
async fn sign_in(server: &Server, username: &str, password: &str) -> reqwest::Client {
    let client = browser();
    let form = client
        .get(format!("{}/login", server.base))
        .send()
        .await
        .expect("form")
        .text()
        .await
        .expect("html");
    let csrf = form
        .split("name=\"csrf\" value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("a csrf field")
        .to_string();
    let response = client
        .post(format!("{}/login", server.base))
        .form(&[
            ("username", username),
            ("password", password),
            ("csrf", &csrf),
            ("next", "/fields"),
        ])
        .send()
        .await
        .expect("sign in");
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
    client
}

#[tokio::test]
async fn every_page_needs_a_session_and_sends_others_to_sign_in() {
    let server = Server::start().await;
    let client = browser();
    for path in [
        "/",
        "/fields",
        "/fields/new",
        "/implements",
        "/devices",
        "/calibrations",
        "/jobs",
        "/jobs/1",
        "/jobs/1/cab",
        "/jobs/1/report",
        "/calibrations/1/errors.svg",
    ] {
        let response = client
            .get(format!("{}{path}", server.base))
            .send()
            .await
            .expect("answer");
        assert_eq!(response.status(), StatusCode::SEE_OTHER, "{path}");
        let location = response.headers()["location"].to_str().expect("location");
        assert!(location.starts_with("/login?next="), "{path} -> {location}");
    }
    // A bearer token is for the API, not the pages.
    let response = server.admin(Method::GET, "/").send().await.expect("answer");
    assert!(
        response.url().path().starts_with("/login") || response.status() == StatusCode::SEE_OTHER
    );
    // Static files and the sign-in page are open.
    let css = client
        .get(format!("{}/static/app.css", server.base))
        .send()
        .await
        .expect("css");
    assert_eq!(css.status(), StatusCode::OK);
    assert_eq!(css.headers()["content-type"], "text/css; charset=utf-8");
}

#[tokio::test]
async fn sign_in_checks_its_csrf_cookie_and_a_stale_form_is_refused() {
    let server = Server::start().await;
    let (status, _) = send(
        server
            .admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": "vera", "password": "a-long-password-1", "role": "viewer"})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    // A forged form (no matching cookie) does not sign in.
    let response = browser()
        .post(format!("{}/login", server.base))
        .form(&[
            ("username", "vera"),
            ("password", "a-long-password-1"),
            ("csrf", "forged"),
            ("next", "/"),
        ])
        .send()
        .await
        .expect("answer");
    assert!(
        response.headers()["location"]
            .to_str()
            .expect("location")
            .contains("error=expired")
    );
    assert!(
        response.headers().get("set-cookie").is_none(),
        "no session for a forged form"
    );
    // The real form does; the one-time password leads to the password page first, which
    // then leads on to the page asked for.
    let client = sign_in(&server, "vera", "a-long-password-1").await;
    let response = client
        .get(format!("{}/fields", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.headers()["location"], "/password?next=/fields");
    // Signing out needs the session's CSRF token.
    let response = client
        .post(format!("{}/logout", server.base))
        .form(&[("csrf", "wrong")])
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn a_viewer_sees_everything_and_is_offered_no_change() {
    let server = Server::start().await;
    let _ = server.user_token("vera", "viewer").await;
    send(
        server
            .admin(Method::POST, "/api/v1/fields")
            .json(&wheelgrid_tests::north_12()),
    )
    .await;
    send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&wheelgrid_tests::paper_implement()),
    )
    .await;
    let client = sign_in(&server, "vera", "another-long-password").await;
    for (path, must_show, must_not_show) in [
        ("/fields", "North 12", "New field"),
        ("/fields/1", "Prescription", "Upload"),
        ("/implements", "2BFJ-6", "Add implement"),
        ("/devices", "Device", "Register"),
        ("/calibrations", "Run", "Create"),
        ("/jobs", "Job", "Start a job"),
    ] {
        let response = client
            .get(format!("{}{path}", server.base))
            .send()
            .await
            .expect("answer");
        assert_eq!(response.status(), StatusCode::OK, "{path}");
        let html = response.text().await.expect("html");
        assert!(html.contains(must_show), "{path} shows {must_show}");
        assert!(
            !html.contains(must_not_show),
            "{path} offers a viewer '{must_not_show}'"
        );
    }
    let response = client
        .get(format!("{}/fields/new", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::FORBIDDEN);
    let response = client
        .get(format!("{}/fields/99", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::NOT_FOUND);
    assert!(
        response
            .text()
            .await
            .expect("html")
            .contains("no field with id 99")
    );
}

/// A job on a strip of ten 40 m cells whose rows end at 396 m, with a reference mark
/// halfway, started with a coefficient of 2 % given by hand, its wheel slipping 3.8 %:
/// the real bridge's simulator drives two passes, pressing marker level with the mark and
/// pass_end at the row's end. Answers the job's id.
async fn anchored_job(server: &Server) -> i64 {
    let field = json!({"name": "Anchored strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 10, "cells_across": 2, "marks_m": [200], "row_length_m": 396});
    let prescription = json!({"unit": "kg/ha", "default_rate": 150, "cells": []});
    let mut implement = wheelgrid_tests::paper_implement();
    implement["name"] = json!("2BFJ-6 (anchored)");
    let seeded = server
        .seed_job_with("anchored-bridge", field, prescription, implement, 0.02)
        .await;
    wheelgrid_tests::simulate_passes(server, &seeded, 2, 396.0, Some("200")).await;
    seeded.job_id
}

/// Page `path` as `client` sees it, which must answer 200.
async fn page(server: &Server, client: &reqwest::Client, path: &str) -> String {
    let response = client
        .get(format!("{}{path}", server.base))
        .send()
        .await
        .expect("answer");
    assert_eq!(response.status(), StatusCode::OK, "{path}");
    response.text().await.expect("html")
}

/// The text of the element with `id` in `html` (its first text, up to the next tag).
fn text_of<'a>(html: &'a str, id: &str) -> &'a str {
    html.split(&format!("id=\"{id}\""))
        .nth(1)
        .and_then(|s| s.split_once('>'))
        .and_then(|(_, s)| s.split('<').next())
        .unwrap_or_else(|| panic!("no #{id}"))
}

#[tokio::test]
async fn the_report_draws_the_slip_learned_and_says_how_far_the_record_moved() {
    let server = Server::start().await;
    let (client, _) = server.signed_in("vera", "viewer").await;
    let report = async |id: i64| page(&server, &client, &format!("/jobs/{id}/report")).await;

    // A field without anchors: nothing learned, nothing placed, and the report says why.
    let plain = server.seed_job(0.038).await;
    let html = report(plain.job_id).await;
    assert!(!html.contains("<svg"), "no profile to draw");
    assert_eq!(
        text_of(&html, "slip-words"),
        "No slip profile: no pass has yet measured a segment of at least 100 m between two anchors (reference marks, or a row length on the field, and this field has neither)."
    );
    assert_eq!(
        text_of(&html, "placed"),
        "None of the record was placed after the fact: the field has no reference marks and no row length, so no pass could meet an anchor to place it by."
    );

    // Two passes over a field with a mark and a row length.
    let id = anchored_job(&server).await;
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}"))).await;
    let profile = &view["slip_profile"];
    assert_eq!(profile["passes"], json!([0, 1]), "{view}");
    let known: Vec<f64> = profile["slip"]
        .as_array()
        .expect("bins")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(!known.is_empty(), "{profile}");
    let (lo, hi) = known
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &u| (lo.min(u), hi.max(u)));
    let html = report(id).await;
    // The profile drawn inline, a step a bin, beside the coefficient given by hand as a
    // flat dashed line.
    let svg = html
        .split("<svg")
        .nth(1)
        .and_then(|s| s.split("</svg>").next())
        .expect("an inline svg");
    assert!(svg.contains(r#"id="slip-plot""#), "{svg}");
    let d = svg
        .split(r#"class="profile" d=""#)
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("the profile's path");
    assert!(
        d.starts_with('M') && d.matches('H').count() == known.len(),
        "{d}"
    );
    assert!(
        svg.contains(r#"class="reference""#) && svg.contains("given 2.00 %"),
        "{svg}"
    );
    assert!(svg.contains("metres from the start edge") && svg.contains("slip u (%)"));
    let words = text_of(&html, "slip-words");
    println!("{words}");
    assert!(
        words.starts_with(&format!(
            "Learned from passes 1–2, in 10 m stretches from the start edge: {:.2} % to {:.2} % (what the job corrects pass 3 with",
            lo * 100.0,
            hi * 100.0
        )),
        "{words}"
    );
    assert!(
        words.contains("Dashed: the coefficient given by hand, 2.00 %"),
        "{words}"
    );

    // How far the record moved, against the test's own sums over the JSON record.
    let (_, stays) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}/as-applied"))).await;
    let ends: Vec<f64> = stays
        .as_array()
        .expect("stays")
        .iter()
        .filter(|s| s.get("placed_from_m").is_some())
        .flat_map(|s| {
            [("placed_from_m", "from_m"), ("placed_to_m", "to_m")].map(|(placed, live)| {
                (s[placed].as_f64().unwrap() - s[live].as_f64().unwrap()).abs()
            })
        })
        .collect();
    assert!(ends.len() >= 4, "{stays}");
    let mean = ends.iter().sum::<f64>() / ends.len() as f64;
    let max = ends.iter().copied().fold(0.0, f64::max);
    let placed = text_of(&html, "placed");
    println!("{placed}");
    assert!(
        placed.starts_with(&format!(
            "The record was placed after the fact: {} stays moved by {mean:.2} m on average, {max:.2} m at most",
            ends.len() / 2
        )),
        "{placed}"
    );
    // The 1.8 % the given coefficient left uncorrected put the record metres out by the
    // mark (1.8 % of 200 m is 3.6 m).
    assert!(max > 2.0, "{placed}");
}

/// The first number in `text`: `12.3` of "12.3 lb (5.6 kg)".
fn first_number(text: &str) -> f64 {
    let start = text.find(|c: char| c.is_ascii_digit()).expect("a number");
    let rest = &text[start..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    rest[..end].parse().expect("a number")
}

#[tokio::test]
async fn each_user_reads_the_pages_in_their_own_units_and_the_record_keeps_the_prescriptions() {
    const KG_PER_LB: f64 = 0.453_592_37;
    const HA_PER_ACRE: f64 = 0.404_685_642_24;
    let server = Server::start().await;
    let seeded = server.seed_job(0.038).await;
    wheelgrid_tests::simulate_passes(&server, &seeded, 2, 280.0, None).await;
    let id = seeded.job_id;
    let (una, csrf) = server.signed_in("una", "viewer").await;
    let (vic, _) = server.signed_in("vic", "viewer").await;
    let page = async |client: &reqwest::Client, path: &str| page(&server, client, path).await;
    let export = async || {
        let response = server
            .admin(
                Method::GET,
                &format!("/api/v1/jobs/{id}/as-applied?format=csv"),
            )
            .send()
            .await
            .expect("csv");
        response.text().await.expect("csv")
    };
    let csv_before = export().await;
    assert!(csv_before.lines().count() > 10, "{csv_before}");

    // Every user starts in each prescription's own units: this one is kg/ha.
    let (status, me) = send(una.get(format!("{}/api/v1/me", server.base))).await;
    assert_eq!(
        (status, me["units"].clone()),
        (StatusCode::OK, json!("as_given")),
        "{me}"
    );
    let metric = page(&una, &format!("/jobs/{id}/report")).await;
    let kg = text_of(&metric, "total-amount");
    assert!(kg.ends_with(" kg"), "{kg}");
    let ha = text_of(&metric, "total-area");
    assert!(ha.ends_with(" ha") && !ha.contains("ac"), "{ha}");
    assert!(
        metric.contains("N <small>(kg/ha)</small>"),
        "the stays' nutrient column"
    );

    // A choice that is not one is refused, naming the field; a good one is kept.
    let put = |units: &str| {
        una.put(format!("{}/api/v1/me", server.base))
            .header("x-csrf-token", &csrf)
            .json(&json!({ "units": units }))
    };
    let (status, body) = send(put("imperial")).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(body.to_string().contains("units"), "{body}");
    let (status, me) = send(put("us")).await;
    assert_eq!(
        (status, me["units"].clone()),
        (StatusCode::OK, json!("us")),
        "{me}"
    );
    // Without the session's CSRF token the change is refused.
    let (status, _) = send(
        una.put(format!("{}/api/v1/me", server.base))
            .json(&json!({"units": "metric"})),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);

    // Now her report reads in pounds and acres, converted exactly from the same figures.
    let us = page(&una, &format!("/jobs/{id}/report")).await;
    let lb = text_of(&us, "total-amount");
    assert!(lb.ends_with(" lb"), "{lb}");
    let (lb, kg) = (first_number(lb), first_number(kg));
    assert!(
        (lb - kg / KG_PER_LB).abs() <= 0.05 / KG_PER_LB + 0.05,
        "{lb} lb against {kg} kg"
    );
    let ac = text_of(&us, "total-area");
    let (acres, hectares) = (first_number(ac), first_number(ha));
    assert!(ac.contains(" ac (") && ac.ends_with(" ha)"), "{ac}");
    assert!(
        (acres - hectares / HA_PER_ACRE).abs() <= 0.0006 / HA_PER_ACRE + 0.0005,
        "{ac}"
    );
    assert!(us.contains("N <small>(lb/ac)</small>"));
    assert!(
        us.contains(r#"<meta name="units" content="us">"#),
        "the scripts read it"
    );
    let fields = page(&una, "/fields").await;
    assert!(fields.contains(" ac ("), "the fields list gives acres");

    // Another user still reads kilograms, and the record, the API and the exports keep
    // the prescription's own unit whatever anyone reads.
    let other = page(&vic, &format!("/jobs/{id}/report")).await;
    assert!(text_of(&other, "total-amount").ends_with(" kg"));
    assert_eq!(export().await, csv_before);
    let (_, view) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}"))).await;
    assert_eq!(view["unit"], json!("kg/ha"), "{view}");

    // The application record's page, once the job is finished: the amount in pounds (the
    // kilograms beside, which a record must give) and the area in acres for her, in
    // kilograms for him; the record's JSON as stored.
    let (status, _) = send(server.admin(Method::POST, &format!("/api/v1/jobs/{id}/finish"))).await;
    assert_eq!(status, StatusCode::OK);
    wheelgrid_tests::sealed(&server, id, 1).await;
    let span = "from=2020-01-01&to=2029-12-31";
    let block = |html: &str, class: &str| {
        let after = html
            .split(&format!("id=\"application-{id}\""))
            .nth(1)
            .expect("the job's block");
        after
            .split(&format!("class=\"{class}\">"))
            .nth(1)
            .and_then(|s| s.split('<').next())
            .expect("its figure")
            .to_string()
    };
    let hers = page(&una, &format!("/records?{span}")).await;
    let his = page(&vic, &format!("/records?{span}")).await;
    let (her_amount, his_amount) = (block(&hers, "amount"), block(&his, "amount"));
    assert!(
        her_amount.contains(" lb (") && her_amount.contains(" kg) ·"),
        "{her_amount}"
    );
    assert!(his_amount.contains(" kg ·"), "{his_amount}");
    assert!(block(&hers, "area").contains(" ac ("), "{hers}");
    assert!(block(&his, "area").ends_with(" ha"), "{his}");
    let (lb, kg) = (first_number(&her_amount), first_number(&his_amount));
    assert!(
        (lb - kg / KG_PER_LB).abs() <= 0.05 / KG_PER_LB + 0.05,
        "{lb} lb, {kg} kg"
    );
    let (status, record) =
        send(server.admin(Method::GET, &format!("/api/v1/records?{span}"))).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(record[0]["unit"], json!("kg"), "{record}");

    // The bootstrap token is no user and has no settings.
    let (status, body) = send(
        server
            .admin(Method::PUT, "/api/v1/me")
            .json(&json!({"units": "us"})),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
}
