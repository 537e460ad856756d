//! Calibration runs through the API: the paper's run gives the core's coefficients.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_core::calibration::{Calibration, CalibrationKind, CalibrationSpec, Run};
use wheelgrid_tests::{Server, paper_implement, paper_run, send};

async fn setup(server: &Server, body: Value) -> (StatusCode, Value) {
    send(
        server
            .admin(Method::POST, "/api/v1/calibrations")
            .json(&body),
    )
    .await
}

async fn implement(server: &Server) -> i64 {
    let (_, implement) = send(
        server
            .admin(Method::POST, "/api/v1/implements")
            .json(&paper_implement()),
    )
    .await;
    implement["id"].as_i64().expect("id")
}

#[tokio::test]
async fn the_papers_run_typed_in_gives_the_same_u_as_the_core() {
    let server = Server::start().await;
    let imp = implement(&server).await;
    let (status, made) = setup(&server, json!({"name":"North 12, autumn","implement_id":imp,"pole_spacing_m":25,"kind":"calibration"})).await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    let id = made["id"].as_i64().expect("id");
    assert_eq!(made["runs"], 0);
    let (status, result) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{id}/runs"))
            .json(&paper_run()),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{result}");
    let (_, result) = send(server.admin(Method::GET, &format!("/api/v1/calibrations/{id}"))).await;

    let run: Run = serde_json::from_value(paper_run()).expect("a run");
    let core = Calibration::new(CalibrationSpec {
        kind: CalibrationKind::Calibration,
        pole_spacing_m: 25.0,
        sensors: vec!["encoder".into(), "proximity".into()],
        coefficients: Default::default(),
    })
    .expect("setup")
    .report(&[run])
    .expect("report");
    for sensor in ["encoder", "proximity"] {
        let api_u = result["sensors"][sensor]["coefficient"]
            .as_f64()
            .expect("u");
        assert_eq!(Some(api_u), core.sensors[sensor].coefficient, "{sensor}");
    }
    assert!(
        (result["sensors"]["encoder"]["coefficient"]
            .as_f64()
            .expect("u")
            - 0.038036)
            .abs()
            < 5e-7
    );
    assert!(
        (result["sensors"]["proximity"]["coefficient"]
            .as_f64()
            .expect("u")
            - 0.038337)
            .abs()
            < 5e-7
    );
    let pole1 = &result["sensors"]["encoder"]["poles"][0];
    assert_eq!(
        (
            pole1["pole"].as_i64(),
            pole1["true_m"].as_f64(),
            pole1["raw_m"].as_f64()
        ),
        (Some(1), Some(25.0), Some(26.12))
    );
    assert!((pole1["relative_error"].as_f64().expect("u_1") - 0.0448).abs() < 1e-12);
    assert!(
        (result["sensors"]["encoder"]["least_squares_scale"]
            .as_f64()
            .expect("k")
            - 1.036273)
            .abs()
            < 5e-7
    );
    assert_eq!(result["name"], "North 12, autumn");
    assert_eq!(result["runs"], 1);

    // Capacity: uncorrected, 50 m rows at 40 m cells and 6 %; the example field of docs/api.md.
    let (status, cap) = send(server.admin(
        Method::GET,
        &format!(
            "/api/v1/calibrations/{id}/capacity?cell_length_m=40&tolerance=0.06&coefficient=0"
        ),
    ))
    .await;
    assert_eq!(status, StatusCode::OK, "{cap}");
    assert_eq!(cap["sensors"]["encoder"]["max_row_length_m"], 50.0);
    assert!(
        (cap["sensors"]["encoder"]["allowed_error_m"]
            .as_f64()
            .expect("allowed")
            - 2.4)
            .abs()
            < 1e-12
    );
    assert_eq!(cap["statistic"], "mean");
    let (status, cap) = send(server.admin(
        Method::GET,
        &format!(
            "/api/v1/calibrations/{id}/capacity?cell_length_m=40&tolerance=0.06&statistic=max"
        ),
    ))
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(cap["sensors"]["proximity"]["max_row_length_m"], 150.0);
    assert_eq!(cap["statistic"], "max");
    let (_, list) = send(server.admin(Method::GET, "/api/v1/calibrations")).await;
    assert_eq!(list[0]["runs"], 1);
}

#[tokio::test]
async fn a_validation_uses_the_given_coefficients_over_several_runs() {
    let server = Server::start().await;
    let imp = implement(&server).await;
    let (status, made) = setup(
        &server,
        json!({"name":"check","implement_id":imp,"pole_spacing_m":25,"kind":"validation",
        "coefficients":{"encoder":0.0339,"proximity":0.0339}}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    let id = made["id"].as_i64().expect("id");
    for raw in [[25.9, 25.8], [26.0, 26.2]] {
        let run = json!({"readings":[{"pole":1,"raw_m":{"encoder":raw[0],"proximity":raw[1]}}]});
        let (status, body) = send(
            server
                .admin(Method::POST, &format!("/api/v1/calibrations/{id}/runs"))
                .json(&run),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
    }
    let (_, result) = send(server.admin(Method::GET, &format!("/api/v1/calibrations/{id}"))).await;
    let pole = &result["sensors"]["encoder"]["poles"][0];
    assert_eq!(result["sensors"]["encoder"]["coefficient"], 0.0339);
    assert!(
        (pole["raw_m"].as_f64().expect("raw") - 25.95).abs() < 1e-9,
        "the mean over runs"
    );
    let errors = [
        (25.9f64 * (1.0 - 0.0339) - 25.0).abs(),
        (26.0f64 * (1.0 - 0.0339) - 25.0).abs(),
    ];
    assert!(
        (pole["error_mean_m"].as_f64().expect("mean") - (errors[0] + errors[1]) / 2.0).abs() < 1e-9
    );
    assert!((pole["error_max_m"].as_f64().expect("max") - errors[0].max(errors[1])).abs() < 1e-9);
}

#[tokio::test]
async fn bad_setups_runs_and_questions_name_every_field() {
    let server = Server::start().await;
    let imp = implement(&server).await;
    let cases = [
        (
            json!({"name":"","implement_id":imp,"pole_spacing_m":25,"kind":"calibration"}),
            vec!["name"],
        ),
        (
            json!({"name":"x","implement_id":999,"pole_spacing_m":25,"kind":"calibration"}),
            vec!["implement_id"],
        ),
        (
            json!({"name":"x","implement_id":imp,"pole_spacing_m":0,"kind":"calibration"}),
            vec!["pole_spacing_m"],
        ),
        (
            json!({"name":"x","implement_id":imp,"pole_spacing_m":25,"kind":"guess"}),
            vec!["kind"],
        ),
        (
            json!({"name":"x","implement_id":imp,"pole_spacing_m":25,"kind":"validation","coefficients":{"encoder":0.03}}),
            vec!["coefficients.proximity"],
        ),
    ];
    for (body, fields) in cases {
        let (status, answer) = setup(&server, body.clone()).await;
        // An implement that is not there is a conflict with what is stored, not bad input.
        let expected = if fields == ["implement_id"] {
            StatusCode::CONFLICT
        } else {
            StatusCode::UNPROCESSABLE_ENTITY
        };
        assert_eq!(status, expected, "{body}: {answer}");
        let named: Vec<String> = answer["error"]["details"]
            .as_array()
            .expect("details")
            .iter()
            .map(|d| d["field"].as_str().unwrap_or("").to_string())
            .collect();
        assert_eq!(named, fields, "{body}: {answer}");
    }
    let (_, made) = setup(
        &server,
        json!({"name":"x","implement_id":imp,"pole_spacing_m":25,"kind":"calibration"}),
    )
    .await;
    let id = made["id"].as_i64().expect("id");
    let bad_run = json!({"readings":[{"pole":2,"raw_m":{"encoder":52.0,"proximity":52.1}},{"pole":1,"raw_m":{"encoder":-1,"wheel":3}}]});
    let (status, answer) = send(
        server
            .admin(Method::POST, &format!("/api/v1/calibrations/{id}/runs"))
            .json(&bad_run),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    let fields = answer["error"]["details"].to_string();
    for f in [
        "readings[1].pole",
        "readings[1].raw_m.encoder",
        "readings[1].raw_m.wheel",
        "readings[1].raw_m.proximity",
    ] {
        assert!(fields.contains(f), "{f} in {fields}");
    }
    let (_, after) = send(server.admin(Method::GET, &format!("/api/v1/calibrations/{id}"))).await;
    assert_eq!(after["runs"], 0, "a bad run is not stored");
    let (status, answer) = send(server.admin(
        Method::GET,
        &format!("/api/v1/calibrations/{id}/capacity?cell_length_m=-4&tolerance=2"),
    ))
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    let (status, _) = send(server.admin(
        Method::GET,
        &format!("/api/v1/calibrations/{id}/capacity?cell_length_m=abc&tolerance=0.06"),
    ))
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    let (status, _) =
        send(server.admin(Method::DELETE, &format!("/api/v1/calibrations/{id}"))).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
}

#[tokio::test]
async fn a_run_with_a_typing_error_shows_as_one_and_can_be_removed() {
    let server = Server::start().await;
    let imp = implement(&server).await;
    let (_, made) = setup(
        &server,
        json!({"name":"Typo","implement_id":imp,"pole_spacing_m":25,"kind":"calibration"}),
    )
    .await;
    let id = made["id"].as_i64().expect("id");
    let runs = format!("/api/v1/calibrations/{id}/runs");
    send(server.admin(Method::POST, &runs).json(&paper_run())).await;
    let mut typo = paper_run();
    typo["readings"][0]["raw_m"]["encoder"] = json!(2612.0);
    let (status, with_typo) = send(server.admin(Method::POST, &runs).json(&typo)).await;
    assert_eq!(status, StatusCode::CREATED, "{with_typo}");
    let list = with_typo["run_list"].as_array().expect("run_list");
    assert_eq!(list.len(), 2);
    assert_eq!(list[0]["source"], "typed");
    assert_eq!(list[0]["poles"], 6);
    assert!(list[0]["worst_deviation"].as_f64().expect("deviation") < 0.05);
    let worst = list[1]["worst_deviation"].as_f64().expect("deviation");
    assert!((worst - (2612.0 - 25.0) / 25.0).abs() < 1e-9, "{worst}");
    let skewed = with_typo["sensors"]["encoder"]["coefficient"]
        .as_f64()
        .expect("u");
    assert!(skewed > 1.0, "the typo skews u to {skewed}");

    let typo_id = list[1]["id"].as_i64().expect("run id");
    let (status, without) = send(server.admin(Method::DELETE, &format!("{runs}/{typo_id}"))).await;
    assert_eq!(status, StatusCode::OK, "{without}");
    assert_eq!(without["runs"], 1);
    assert_eq!(without["run_list"].as_array().map(Vec::len), Some(1));
    let u = without["sensors"]["encoder"]["coefficient"]
        .as_f64()
        .expect("u");
    assert!((u - 0.038036).abs() < 5e-7, "{u}");

    // Once gone, or of another setup, or by a viewer: refused.
    let (status, gone) = send(server.admin(Method::DELETE, &format!("{runs}/{typo_id}"))).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{gone}");
    assert_eq!(
        gone["error"]["message"],
        format!("calibration {id} has no run {typo_id}")
    );
    let (status, _) = send(server.admin(Method::DELETE, &format!("{runs}/abc"))).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    let viewer = server.user_token("looker", "viewer").await;
    let (status, _) = send(server.as_token(
        Method::DELETE,
        &format!("{runs}/{}", list[0]["id"]),
        &viewer,
    ))
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
}
