//! Field accuracy over the real bridge protocol (issue 13, docs/method.md sections 7
//! to 9): a field takes reference marks and a job re-anchors at each marker press; an
//! implement with a metering delay gets each cell's rate ahead of its boundary; a boom's
//! sections each get the rate of the cell under their centre and their own record. Each
//! is checked against the test's own arithmetic.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use wheelgrid_tests::ws::{hear_type, hello, key, sample, say};
use wheelgrid_tests::{Server, send};

/// 25 cells of 40 m in one column: a 1,000 m row with a mark every 200 m.
fn long_row(marks: Value) -> Value {
    json!({"name": "Long row", "cell_length_m": 40, "cell_width_m": 3.6, "cells_along": 25,
        "cells_across": 1, "marks_m": marks})
}

fn fields_of(body: &Value) -> Vec<String> {
    body["error"]["details"]
        .as_array()
        .map(|d| {
            d.iter()
                .map(|p| p["field"].as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test]
async fn a_field_takes_reference_marks_and_names_each_bad_one() {
    let server = Server::start().await;
    let post = |field: Value| send(server.admin(Method::POST, "/api/v1/fields").json(&field));
    let (status, body) = post(long_row(json!([200, 150, 0, 1000, 400.5]))).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(
        fields_of(&body),
        ["marks_m[1]", "marks_m[2]", "marks_m[3]"],
        "{body}"
    );
    assert!(
        body["error"]["details"][0]["message"]
            .as_str()
            .is_some_and(|m| m.contains("ascending")),
        "{body}"
    );
    let mut short = long_row(json!([]));
    short["row_length_m"] = json!(900);
    let (status, body) = post(short).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(fields_of(&body), ["row_length_m"], "{body}");
    let mut field = long_row(json!([200, 400, 600, 800]));
    field["row_length_m"] = json!(985.5);
    let (status, made) = post(field).await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    assert_eq!(made["marks_m"], json!([200.0, 400.0, 600.0, 800.0]));
    assert_eq!(made["row_length_m"], 985.5);
    // A mark past the given row's end is outside it.
    let id = made["id"].as_i64().expect("id");
    let (status, body) = send(
        server
            .admin(Method::PUT, &format!("/api/v1/fields/{id}"))
            .json(
                &json!({"name": "Long row", "cell_length_m": 40, "cell_width_m": 3.6,
                "cells_along": 25, "cells_across": 1, "row_length_m": 985.5, "marks_m": [990]}),
            ),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(fields_of(&body), ["marks_m[0]"], "{body}");
}

/// The study's implement positions by its proximity switch: 30 pulses a turn of a
/// 0.62 m wheel.
fn metres(pulses: u32) -> f64 {
    f64::from(pulses) * std::f64::consts::PI * 0.62 / 30.0
}

fn pulses(raw_m: f64) -> u32 {
    (raw_m / metres(1)).round() as u32
}

/// A bridge driving the job: its frames numbered, its wheel slipping 5 %.
struct Bridge {
    ws: wheelgrid_tests::Ws,
    seq: u64,
    t_ms: u64,
    raw_m: f64,
}

impl Bridge {
    async fn say(&mut self, frame: impl FnOnce(u64, u64) -> Value) {
        self.seq += 1;
        let frame = frame(self.seq, self.t_ms);
        say(&mut self.ws, frame).await;
    }

    async fn press(&mut self, name: &str) {
        self.say(|seq, t| key(seq, t, name)).await;
        self.settle().await;
    }

    /// Drives `ground_m` of ground: each metre reads 1.05 m, a sample every 10.5 m read.
    async fn drive(&mut self, ground_m: f64) {
        for _ in 0..(ground_m / 10.0).round() as u64 {
            self.raw_m += 10.5;
            self.t_ms += 4_000;
            let p = pulses(self.raw_m);
            self.say(|seq, t| sample(seq, t, p * 12, p)).await;
        }
        self.settle().await;
    }

    /// Waits for the ack of the last frame: everything before it is in the job.
    async fn settle(&mut self) {
        while hear_type(&mut self.ws, "ack").await["seq"].as_u64() != Some(self.seq) {}
    }

    /// The raw metres the server has from the last sample.
    fn raw_read(&self) -> f64 {
        metres(pulses(self.raw_m))
    }
}

/// The job's bridge, connected and welcomed.
async fn connect(server: &Server, seeded: &wheelgrid_tests::Seeded) -> wheelgrid_tests::Ws {
    let mut ws = server
        .ws(Some(&seeded.device_token))
        .await
        .expect("connects");
    say(&mut ws, hello("b1")).await;
    hear_type(&mut ws, "welcome").await;
    ws
}

async fn job(server: &Server, id: i64) -> Value {
    let (status, job) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}"))).await;
    assert_eq!(status, StatusCode::OK);
    job
}

fn warning<'a>(job: &'a Value, code: &str) -> &'a Value {
    job["warnings"]
        .as_array()
        .and_then(|w| w.iter().find(|w| w["code"] == code))
        .unwrap_or_else(|| panic!("{code}: {job}"))
}

#[tokio::test]
async fn a_job_re_anchors_at_each_mark_over_the_real_protocol() {
    let server = Server::start().await;
    let prescription = json!({"unit": "kg/ha", "default_rate": 150, "cells": []});
    let seeded = server
        .seed_job_on(
            long_row(json!([200, 400, 600, 800])),
            prescription,
            wheelgrid_tests::paper_implement(),
            0.0,
        )
        .await;
    let id = seeded.job_id;
    let ws = connect(&server, &seeded).await;
    let mut bridge = Bridge {
        ws,
        seq: 0,
        t_ms: 0,
        raw_m: 0.0,
    };
    bridge.say(|seq, t| sample(seq, t, 0, 0)).await;
    bridge.press("pass_start").await;
    bridge.drive(200.0).await;
    // Uncorrected, the job is where the wheel says: 210 m.
    let raw_first = bridge.raw_read();
    let before = job(&server, id).await;
    assert!(
        (before["distance_m"].as_f64().unwrap() - raw_first).abs() < 1e-6,
        "{before}"
    );
    bridge.press("marker").await;
    let at_mark = job(&server, id).await;
    assert_eq!(at_mark["anchors"], 1, "{at_mark}");
    assert_eq!(at_mark["distance_m"], 200.0);
    let u = (raw_first - 200.0) / 200.0;
    assert!(
        (at_mark["coefficient"].as_f64().unwrap() - u).abs() < 1e-9,
        "{at_mark}"
    );
    // The record of the first 200 m is placed to end at the mark: each stay closed
    // before it by 200 m over the 210 m the job had (its live extent, where the job had
    // it, stays beside).
    let (_, stays) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}/as-applied"))).await;
    let stays = stays.as_array().expect("stays").clone();
    assert!(!stays.is_empty());
    let ratio = 200.0 / raw_first;
    for s in &stays {
        let placed = |live: &str, placed: &str| {
            let (live, placed) = (s[live].as_f64().unwrap(), s[placed].as_f64());
            placed.is_some_and(|p| (p - live * ratio).abs() < 1e-9 && p <= 200.0 + 1e-9)
        };
        assert!(
            placed("from_m", "placed_from_m") && placed("to_m", "placed_to_m"),
            "{s}"
        );
    }
    // Past the mark the segment's coefficient corrects: the next 200 m land within the
    // rounding of a pulse of the next mark, which then takes it exactly.
    bridge.drive(200.0).await;
    let expected = 200.0 + (bridge.raw_read() - raw_first) / (1.0 + u);
    let near = job(&server, id).await;
    assert!(
        (near["distance_m"].as_f64().unwrap() - expected).abs() < 1e-6,
        "{near} vs {expected}"
    );
    assert!((expected - 400.0).abs() < 0.1, "{expected}");
    bridge.press("marker").await;
    let second = job(&server, id).await;
    assert_eq!(
        (&second["anchors"], &second["distance_m"]),
        (&json!(2), &json!(400.0))
    );
    // A press midway between marks is no mark: it is ignored and says which is nearest.
    bridge.drive(100.0).await;
    bridge.press("marker").await;
    let missed = job(&server, id).await;
    assert_eq!(missed["anchors"], 2);
    assert_eq!(
        warning(&missed, "mark_not_found")["latest"]["mark_m"],
        600.0
    );
    // The pass ends 500 m in, half the row: the pass check says so.
    bridge.press("pass_end").await;
    let ended = job(&server, id).await;
    assert_eq!(
        warning(&ended, "pass_length")["latest"]["row_length_m"],
        1000.0
    );
}

#[tokio::test]
async fn an_implement_with_a_delay_gets_each_rate_ahead_and_the_record_says_where_it_landed() {
    let server = Server::start().await;
    let mut implement = wheelgrid_tests::paper_implement();
    implement["metering_delay_s"] = json!(2.0);
    let field = json!({"name": "Strip", "cell_length_m": 40, "cell_width_m": 3.6,
        "cells_along": 7, "cells_across": 1});
    let cells: Vec<Value> = (1..=7)
        .map(|m| json!({"m": m, "n": 1, "rate": 100 * m + 1}))
        .collect();
    let prescription = json!({"unit": "kg/ha", "default_rate": 0, "cells": cells});
    let seeded = server
        .seed_job_on(field, prescription, implement, 0.0)
        .await;
    let (_, made) = send(server.admin(
        Method::GET,
        &format!("/api/v1/implements/{}", seeded.implement_id),
    ))
    .await;
    assert_eq!(made["metering_delay_s"], 2.0);
    let mut ws = connect(&server, &seeded).await;
    say(&mut ws, sample(1, 0, 0, 0)).await;
    say(&mut ws, key(2, 0, "pass_start")).await;
    // 2.5 m/s without slip, a sample every 0.2 s: the command for cell 2 (201 kg/ha)
    // must come 5 m before its boundary at 40 m.
    // A command carries the seq of the last message its state includes: where the
    // implement was when it was decided.
    let mut seq = 2;
    let mut at = std::collections::BTreeMap::new();
    let mut sent_seq = None;
    for step in 1..=120u64 {
        let p = pulses(step as f64 * 0.5);
        seq += 1;
        at.insert(seq, metres(p));
        say(&mut ws, sample(seq, step * 200, p * 12, p)).await;
        loop {
            let frame = wheelgrid_tests::ws::hear(&mut ws).await.expect("a frame");
            if frame["type"] == "command" && frame["rate"] == 201.0 && sent_seq.is_none() {
                sent_seq = frame["seq"].as_u64();
            }
            if frame["type"] == "ack" && frame["seq"] == seq {
                break;
            }
        }
    }
    let sent_at = at[&sent_seq.expect("a command for cell 2")];
    assert!((sent_at - 35.0).abs() <= 0.5, "sent at {sent_at} m");
    let (_, stays) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/as-applied", seeded.job_id),
    ))
    .await;
    let landed = stays
        .as_array()
        .expect("stays")
        .iter()
        .find(|s| s["rate"] == 201.0)
        .map(|s| s["from_m"].as_f64().unwrap())
        .expect("201 kg/ha landed");
    assert!((landed - 40.0).abs() <= 0.5, "landed at {landed} m");
    // Nothing landed in the first 5 m: the first command took 2 s to reach the ground.
    let first = stays[0]["from_m"].as_f64().unwrap();
    assert!((first - 5.0).abs() <= 0.5, "{first}");
}

/// The test's own geometry for the boom below: 6 m columns, a 12 m boom of three 4 m
/// sections. Sections count left to right in the driving direction, so forward from the
/// pass's low `x` and in reverse from its high `x`; each meters the cell under its centre.
fn section_column(pass: u32, section: u32) -> u32 {
    let centre_from_left = 4.0 * f64::from(section) + 2.0;
    let left_edge = 12.0 * f64::from(pass);
    let x = if pass.is_multiple_of(2) {
        left_edge + centre_from_left
    } else {
        left_edge + 12.0 - centre_from_left
    };
    // A centre on a column boundary is in the column to its left (docs/method.md: a
    // boundary belongs to the lower cell).
    (x / 6.0 - 1e-9).ceil() as u32
}

fn boom_rate(m: u32, n: u32) -> f64 {
    f64::from(100 * m + 10 * n)
}

#[tokio::test]
async fn a_boom_with_marks_a_delay_and_three_sections_meters_each_sections_cell_ahead_and_records_it()
 {
    let server = Server::start().await;
    let mut implement = wheelgrid_tests::paper_implement();
    implement["working_width_m"] = json!(12.0);
    implement["metering_delay_s"] = json!(2.0);
    implement["sections"] = json!([{"width_m": 4}, {"width_m": 4}, {"width_m": 4}]);
    // A 400 m row of ten 40 m cells, four 6 m columns, a mark halfway.
    let field = json!({"name": "Boom strip", "cell_length_m": 40, "cell_width_m": 6,
        "cells_along": 10, "cells_across": 4, "marks_m": [200]});
    let cells: Vec<Value> = (1..=10)
        .flat_map(|m| (1..=4).map(move |n| json!({"m": m, "n": n, "rate": boom_rate(m, n)})))
        .collect();
    let prescription = json!({"unit": "kg/ha", "default_rate": 0, "cells": cells});
    // The calibration says 3 %; the wheel slips 5 %.
    let seeded = server
        .seed_job_on(field, prescription, implement, 0.03)
        .await;
    let (_, made) = send(server.admin(
        Method::GET,
        &format!("/api/v1/implements/{}", seeded.implement_id),
    ))
    .await;
    assert_eq!(
        made["sections"],
        json!([{"width_m": 4.0}, {"width_m": 4.0}, {"width_m": 4.0}])
    );
    let mut ws = connect(&server, &seeded).await;
    let (mut seq, mut t_ms, mut raw_m) = (0u64, 0u64, 0.0f64);
    // Every command heard, with the pass and ground position of the message it answers
    // (the tick repeats the last command each second, so a command may answer any
    // message sent, the pass_end included).
    let mut commands: Vec<(u32, f64, Value)> = Vec::new();
    // The once-a-second command can go out before the first sample is taken: it then
    // answers no message yet, seq 0, at the start of pass 0 (CI on PostgreSQL met it).
    let mut ground_at = std::collections::BTreeMap::from([(0, (0, 0.0))]);
    seq += 1;
    say(&mut ws, sample(seq, t_ms, 0, 0)).await;
    ground_at.insert(seq, (0, 0.0));
    for pass in 0..2u32 {
        seq += 1;
        say(&mut ws, key(seq, t_ms, "pass_start")).await;
        ground_at.insert(seq, (pass, 0.0));
        // 2.5 m/s over the ground, a sample every 0.2 s, each metre read as 1.05 m.
        for step in 1..=800u32 {
            let ground = f64::from(step) * 0.5;
            raw_m += 0.525;
            t_ms += 200;
            seq += 1;
            let p = pulses(raw_m);
            say(&mut ws, sample(seq, t_ms, p * 12, p)).await;
            ground_at.insert(seq, (pass, ground));
            if pass == 0 && step == 400 {
                seq += 1;
                say(&mut ws, key(seq, t_ms, "marker")).await;
                ground_at.insert(seq, (pass, ground));
            }
            loop {
                let frame = wheelgrid_tests::ws::hear(&mut ws).await.expect("a frame");
                if frame["type"] == "command" {
                    let (of_pass, at) = ground_at[&frame["seq"].as_u64().expect("seq")];
                    commands.push((of_pass, at, frame));
                } else if frame["type"] == "ack" && frame["seq"] == seq {
                    break;
                }
            }
        }
        seq += 1;
        say(&mut ws, key(seq, t_ms, "pass_end")).await;
        ground_at.insert(seq, (pass, 400.0));
        while hear_type(&mut ws, "ack").await["seq"].as_u64() != Some(seq) {}
    }
    let job = job(&server, seeded.job_id).await;
    assert_eq!(job["anchors"], 0, "pass 1 met the mark without a press");

    // Commands: each section is commanded the rates of the cells under its centre, in
    // order, and 0 ahead of the row's end. From the mark on (and all through pass 1,
    // which starts with the coefficient the mark measured) the job is where the wheel
    // is, so each rate goes out speed x delay = 5 m before its boundary.
    for pass in 0..2u32 {
        for section in 0..3u32 {
            let n = section_column(pass, section);
            let mut changes: Vec<(f64, f64)> = Vec::new();
            for (_, at, frame) in commands.iter().filter(|c| c.0 == pass) {
                let s = &frame["sections"][section as usize];
                let rate = if s["applying"] == true {
                    s["rate"].as_f64().expect("rate")
                } else {
                    0.0
                };
                if changes.last().is_none_or(|&(r, _)| r != rate) {
                    changes.push((rate, *at));
                }
            }
            let cells: Vec<u32> = if pass == 0 {
                (1..=10).collect()
            } else {
                (1..=10).rev().collect()
            };
            let mut expected: Vec<f64> = cells.iter().map(|&m| boom_rate(m, n)).collect();
            expected.push(0.0);
            let rates: Vec<f64> = changes
                .iter()
                .map(|c| c.0)
                .skip_while(|&r| r == 0.0)
                .collect();
            assert_eq!(
                rates, expected,
                "pass {pass} section {section}: {changes:?}"
            );
            for (i, &(_, at)) in changes
                .iter()
                .skip_while(|c| c.0 == 0.0)
                .enumerate()
                .skip(1)
            {
                let boundary = 40.0 * i as f64;
                if pass == 0 && boundary <= 200.0 {
                    continue;
                }
                assert!(
                    (at - (boundary - 5.0)).abs() <= 0.6,
                    "pass {pass} section {section}: the rate for the cell past {boundary} m went out at {at} m"
                );
            }
        }
    }
    // Whole-implement fields stay for a one-channel controller: its outer edge's cell.
    let last_applying = commands
        .iter()
        .rev()
        .find(|c| c.2["applying"] == true)
        .expect("an applying command");
    assert!(last_applying.2["n"].as_u64().is_some());

    // The record: each section's stays, in its own cells, with its width's area. The
    // test's ground truth: product lands 2 s after the pass starts (5 m in) and stops at
    // the row's end; in between it changes where the job believed the boundary was.
    // Before the mark that is raw (1 - 0.03) = 1.0185 x the ground, after it the ground
    // (the mark's segment measured the 5 % slip, and the record of the segment is
    // placed to end at the mark: its area is the placed extent's; past the mark, on a
    // field without a row length, nothing places the record and it is where the job
    // had it).
    let (_, stays) = send(server.admin(
        Method::GET,
        &format!("/api/v1/jobs/{}/as-applied", seeded.job_id),
    ))
    .await;
    let stays = stays.as_array().expect("stays").clone();
    let believed = |pass: u32, ground: f64| {
        if pass == 0 && ground < 200.0 {
            ground * 1.05 * 0.97
        } else {
            ground
        }
    };
    for pass in 0..2u32 {
        for section in 0..3u32 {
            let n = section_column(pass, section);
            let mine: Vec<&Value> = stays
                .iter()
                .filter(|s| s["pass"] == pass && s["section"] == section)
                .collect();
            assert!(!mine.is_empty(), "pass {pass} section {section}");
            let mut area = 0.0;
            let mut amount = 0.0;
            for s in &mine {
                assert_eq!(s["n"], n, "{s}");
                let extent = |placed: &str, live: &str| {
                    s[placed]
                        .as_f64()
                        .unwrap_or_else(|| s[live].as_f64().unwrap())
                };
                let length = extent("placed_to_m", "to_m") - extent("placed_from_m", "from_m");
                let a = s["area_ha"].as_f64().unwrap();
                assert!((a - length * 4.0 / 10_000.0).abs() < 1e-9, "{s}");
                area += a;
                amount += s["amount_kg"].as_f64().unwrap();
            }
            // Integrate the ground truth over 0.5 m steps of ground, in field order.
            let mut expected = 0.0;
            let mut g = 5.0;
            while g < 400.0 {
                let s = believed(pass, g + 0.25);
                let k = (s / 40.0).ceil().clamp(1.0, 10.0) as u32;
                let m = if pass == 0 { k } else { 11 - k };
                expected += boom_rate(m, n) * 0.5 * 4.0 / 10_000.0;
                g += 0.5;
            }
            // The 5 m dry start; then ten boundaries, each within half a metre, where
            // the rate steps by 100 kg/ha: 0.2 kg at most. (Without look-ahead each
            // boundary would be 5 m late, 2 kg; one column off, 1.6 kg.)
            eprintln!(
                "pass {pass} section {section}: {amount:.3} kg recorded, {expected:.3} kg computed"
            );
            assert!(
                (area - 395.0 * 4.0 / 10_000.0).abs() < 0.0005,
                "pass {pass} section {section}: {area} ha"
            );
            assert!(
                (amount - expected).abs() < 10.0 * 0.5 * 4.0 / 10_000.0 * 100.0,
                "pass {pass} section {section}: {amount} kg vs {expected} kg"
            );
        }
    }
    // Only section stays: the one-channel record is not kept beside them.
    assert!(stays.iter().all(|s| s["section"].is_u64()));
    let total: f64 = stays.iter().map(|s| s["amount_kg"].as_f64().unwrap()).sum();
    assert!((job["amount_kg"].as_f64().unwrap() - total).abs() < 1e-6);
}

#[tokio::test]
async fn the_real_bridge_hands_each_sections_rate_to_its_command_sink() {
    let server = Server::start().await;
    let mut implement = wheelgrid_tests::paper_implement();
    implement["working_width_m"] = json!(12.0);
    implement["sections"] = json!([{"width_m": 4}, {"width_m": 4}, {"width_m": 4}]);
    let field = json!({"name": "Boom strip", "cell_length_m": 40, "cell_width_m": 6,
        "cells_along": 3, "cells_across": 4});
    let cells: Vec<Value> = (1..=3)
        .flat_map(|m| (1..=4).map(move |n| json!({"m": m, "n": n, "rate": boom_rate(m, n)})))
        .collect();
    let prescription = json!({"unit": "kg/ha", "default_rate": 0, "cells": cells});
    let seeded = server
        .seed_job_on(field, prescription, implement, 0.038)
        .await;
    let args = [
        "--server",
        server.base.as_str(),
        "simulate",
        "--passes",
        "1",
        "--pass-length",
        "60",
        "--speedup",
        "0",
    ];
    let out = wheelgrid_tests::bridge_ran(&seeded.device_token, &args).await;
    // Standard output is the command sink: one JSON command a line, each with the
    // three sections' cells and rates (the two left sections over column 1, the right
    // one over column 2 on this first, forward pass).
    let seen: std::collections::BTreeSet<Vec<(u64, u64, u64)>> = wheelgrid_tests::stdout(&out)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|c| c["type"] == "command" && c["applying"] == true)
        .map(|c| {
            c["sections"]
                .as_array()
                .expect("sections")
                .iter()
                .map(|s| {
                    (
                        s["m"].as_u64().unwrap(),
                        s["n"].as_u64().unwrap(),
                        s["rate"].as_f64().unwrap() as u64,
                    )
                })
                .collect()
        })
        .collect();
    let expected: std::collections::BTreeSet<Vec<(u64, u64, u64)>> = (1..=2u32)
        .map(|m| {
            [1, 1, 2]
                .iter()
                .map(|&n| (u64::from(m), u64::from(n), boom_rate(m, n) as u64))
                .collect()
        })
        .collect();
    assert_eq!(seen, expected);
}
