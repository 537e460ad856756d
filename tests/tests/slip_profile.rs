//! The field's slip, learned (issue 27, docs/method.md section 13), over the real bridge
//! protocol: the row's end is a mark when the field knows its row length, each segment
//! between two anchors measures the wheel's slip into a profile along the row, the next
//! pass reckons through that profile bin by bin, and the record of a closed segment is
//! placed between its anchors. The wheel here slips 3 % on the first half of the row and
//! 5 % on the second, and every figure checked is the test's own arithmetic on the pulses
//! it sent and the marks it pressed at.

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use wheelgrid_tests::relay::until;
use wheelgrid_tests::tractor::{Commands, holds, start_bridge};
use wheelgrid_tests::ws::{hear_type, hello, key, sample, say};
use wheelgrid_tests::{Seeded, Server, send};

/// The row's true length: it ends 35 m into the last of 25 cells of 40 m, so a reverse
/// pass meets a place `x` metres from the start edge at `995 - x` into the pass.
const ROW_M: f64 = 995.0;
/// Where the wheel's slip changes, metres from the start edge.
const HALF_M: f64 = ROW_M / 2.0;
/// The implement's working width (the study's), metres.
const WIDTH_M: f64 = 3.6;
/// The job's calibration coefficient: a raw metre is 0.96 m until a segment is measured.
const COEFFICIENT: f64 = 0.04;
/// The pass check's tolerance on this row: max(2 % of 995 m, 2 m).
const TOLERANCE_M: f64 = 19.9;
/// The profile's bins along the row.
const BIN_M: f64 = 10.0;

/// The wheel's slip at a place along the row: raw metres per metre of ground, less one.
fn slip_at(x: f64) -> f64 {
    if x < HALF_M { 0.03 } else { 0.05 }
}

/// The raw metres the wheel reads driving from `x0` to `x1` along the row (either way).
fn raw_over(x0: f64, x1: f64) -> f64 {
    let (a, b) = (x0.min(x1), x0.max(x1));
    let first = b.min(HALF_M) - a.min(HALF_M);
    let second = b.max(HALF_M) - a.max(HALF_M);
    first * (1.0 + slip_at(0.0)) + second * (1.0 + slip_at(ROW_M))
}

/// The study's implement positions by its proximity switch: 30 pulses a turn of a
/// 0.62 m wheel.
fn metres(pulses: u32) -> f64 {
    f64::from(pulses) * std::f64::consts::PI * 0.62 / 30.0
}

fn pulses(raw_m: f64) -> u32 {
    (raw_m / metres(1)).round() as u32
}

/// 25 cells of 40 m along, three columns of the implement's width (one a pass), a row
/// of 995 m; each cell's rate names it (`100 + m + n / 10`).
fn field(marks_m: &[f64]) -> (Value, Value) {
    let field = json!({"name": "Slipping row", "cell_length_m": 40, "cell_width_m": WIDTH_M,
        "cells_along": 25, "cells_across": 3, "row_length_m": ROW_M, "marks_m": marks_m});
    let cells: Vec<Value> = (1..=25)
        .flat_map(|m| (1..=3).map(move |n| json!({"m": m, "n": n, "rate": rate(m, n)})))
        .collect();
    (
        field,
        json!({"unit": "kg/ha", "default_rate": 0, "cells": cells}),
    )
}

fn rate(m: u32, n: u32) -> f64 {
    100.0 + f64::from(m) + f64::from(n) / 10.0
}

/// One segment a pass measured: the pass, its extent along the row (metres from the
/// start edge) and its slip `u = (raw - true) / true`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    pass: u32,
    from_x: f64,
    to_x: f64,
    u: f64,
}

/// A bin's extent along the row.
fn bin(i: usize) -> (f64, f64) {
    let lo = i as f64 * BIN_M;
    (lo, (lo + BIN_M).min(ROW_M))
}

/// The test's profile for pass `pass`, per 10 m bin of the row (docs/method.md section
/// 13). Each other pass is drawn along the row as the line through its segments' middles
/// (flat before the first and past the last), taken at the middle of each bin's part a
/// segment covers, and moved by one offset per segment so that the segment's
/// length-weighted mean is the slip it measured. A bin's slip is then the mean over the
/// passes, each weighted `2^-(|pass - p| - 1)` times the share of the bin its segment
/// covers.
fn bins_for(pass: u32, segments: &[Segment]) -> Vec<Option<f64>> {
    let n = (ROW_M / BIN_M).ceil() as usize;
    let (mut sum, mut weight) = (vec![0.0; n], vec![0.0; n]);
    let mut passes: Vec<u32> = segments.iter().map(|s| s.pass).collect();
    passes.sort_unstable();
    passes.dedup();
    for p in passes.into_iter().filter(|&p| p != pass) {
        let w = 0.5f64.powi(pass.abs_diff(p) as i32 - 1);
        let mut mine: Vec<Segment> = segments.iter().filter(|s| s.pass == p).copied().collect();
        mine.sort_by(|a, b| a.from_x.total_cmp(&b.from_x));
        let middles: Vec<(f64, f64)> = mine
            .iter()
            .map(|s| ((s.from_x + s.to_x) / 2.0, s.u))
            .collect();
        let line = |x: f64| {
            let (first, last) = (middles[0], middles[middles.len() - 1]);
            if x <= first.0 {
                return first.1;
            }
            if x >= last.0 {
                return last.1;
            }
            let pair = middles
                .windows(2)
                .find(|w| w[0].0 <= x && x < w[1].0)
                .expect("between two middles");
            pair[0].1 + (pair[1].1 - pair[0].1) * (x - pair[0].0) / (pair[1].0 - pair[0].0)
        };
        for s in &mine {
            let parts: Vec<(usize, f64, f64)> = (0..n)
                .filter_map(|i| {
                    let (lo, hi) = bin(i);
                    let (a, b) = (s.from_x.max(lo), s.to_x.min(hi));
                    (b > a).then(|| (i, b - a, line((a + b) / 2.0)))
                })
                .collect();
            let covered: f64 = parts.iter().map(|p| p.1).sum();
            let mean = parts.iter().map(|p| p.1 * p.2).sum::<f64>() / covered;
            for (i, length, u) in parts {
                let (lo, hi) = bin(i);
                let share = length / (hi - lo);
                sum[i] += w * share * (u + s.u - mean);
                weight[i] += w * share;
            }
        }
    }
    sum.iter()
        .zip(&weight)
        .map(|(&s, &w)| (w > 0.0).then(|| s / w))
        .collect()
}

/// The raw metres a profile says a wheel reads over the whole row: each bin's length
/// times `1 + u`.
fn raw_of_row(bins: &[Option<f64>]) -> f64 {
    bins.iter()
        .enumerate()
        .map(|(i, u)| {
            let (lo, hi) = bin(i);
            (hi - lo) * (1.0 + u.expect("every bin measured"))
        })
        .sum()
}

/// The bins in the order a pass meets them, each as its extent in metres into the pass
/// and its slip.
fn stretches(bins: &[Option<f64>], forward: bool) -> Vec<(f64, f64, Option<f64>)> {
    let extent = |i: usize| (i as f64 * BIN_M, (i as f64 * BIN_M + BIN_M).min(ROW_M));
    if forward {
        (0..bins.len())
            .map(|i| (extent(i).0, extent(i).1, bins[i]))
            .collect()
    } else {
        (0..bins.len())
            .rev()
            .map(|i| (ROW_M - extent(i).1, ROW_M - extent(i).0, bins[i]))
            .collect()
    }
}

/// The test's dead reckoning: from an anchor `(raw_a, s_a)` (raw metres into the pass,
/// metres into the pass), `raw` raw metres into the pass are this many metres into it,
/// a raw metre being `1 / (1 + u)` m in a bin of slip `u`, and `factor` m where the
/// profile knows nothing (and past the row's end).
fn reckon(bins: &[Option<f64>], forward: bool, anchor: (f64, f64), raw: f64, factor: f64) -> f64 {
    let (raw_a, mut s) = anchor;
    let mut left = raw - raw_a;
    for (_, hi, u) in stretches(bins, forward) {
        if hi <= s {
            continue;
        }
        let raw_per_m = u.map_or(1.0 / factor, |u| 1.0 + u);
        let need = (hi - s) * raw_per_m;
        if left <= need {
            return s + left / raw_per_m;
        }
        left -= need;
        s = hi;
    }
    s + left * factor
}

/// The profile's slip where the implement is, `s` metres into the pass.
fn slip_here(bins: &[Option<f64>], forward: bool, s: f64) -> Option<f64> {
    stretches(bins, forward)
        .into_iter()
        .find(|&(lo, hi, _)| lo <= s && s < hi)
        .and_then(|(_, _, u)| u)
}

/// The tractor's wheel, slipping as [`slip_at`] says: where along the row it is, what
/// it has read, and the clock of its drive at 2.5 m/s.
#[derive(Debug, Default)]
struct Wheel {
    /// Ground driven since the job began.
    ground_m: f64,
    /// Where along the row, metres from the start edge.
    x: f64,
    /// What the wheel has read since the job began, exactly.
    raw_m: f64,
}

impl Wheel {
    fn t_ms(&self) -> u64 {
        (self.ground_m / 2.5 * 1000.0).round() as u64
    }

    fn pulses(&self) -> u32 {
        pulses(self.raw_m)
    }

    /// To `x` along the row.
    fn roll_to(&mut self, x: f64) {
        self.raw_m += raw_over(self.x, x);
        self.ground_m += (x - self.x).abs();
        self.x = x;
    }

    /// The steps to `x` along the row, `most_m` or less each.
    fn stops(&self, x: f64, most_m: f64) -> Vec<f64> {
        let from = self.x;
        let steps = ((x - from).abs() / most_m).ceil().max(1.0);
        (1..=steps as u32)
            .map(|i| from + (x - from) * f64::from(i) / steps)
            .collect()
    }

    /// A step of the headland turn: off the row, the wheel reading true.
    fn turn(&mut self, metres: f64) {
        self.raw_m += metres;
        self.ground_m += metres;
    }
}

/// A protocol-1 bridge on the tractor, its frames numbered.
struct Tractor {
    ws: wheelgrid_tests::Ws,
    seq: u64,
    wheel: Wheel,
    /// The pulses the bridge last sent, and when the pass began.
    pulses: u32,
    pass_start_pulses: u32,
}

impl Tractor {
    async fn connect(server: &Server, seeded: &Seeded) -> Tractor {
        let mut ws = server
            .ws(Some(&seeded.device_token))
            .await
            .expect("connects");
        say(&mut ws, hello("b1")).await;
        hear_type(&mut ws, "welcome").await;
        let mut tractor = Tractor {
            ws,
            seq: 0,
            wheel: Wheel::default(),
            pulses: 0,
            pass_start_pulses: 0,
        };
        tractor.send_sample().await;
        tractor
    }

    /// Sends a frame and waits for its ack: everything before it is in the job.
    async fn say(&mut self, frame: impl FnOnce(u64, u64) -> Value) {
        self.seq += 1;
        let frame = frame(self.seq, self.wheel.t_ms());
        say(&mut self.ws, frame).await;
        while hear_type(&mut self.ws, "ack").await["seq"].as_u64() != Some(self.seq) {}
    }

    async fn send_sample(&mut self) {
        self.pulses = self.wheel.pulses();
        let p = self.pulses;
        self.say(|seq, t| sample(seq, t, p * 12, p)).await;
    }

    async fn press(&mut self, name: &str) {
        if name == "pass_start" {
            self.pass_start_pulses = self.pulses;
        }
        self.say(|seq, t| key(seq, t, name)).await;
    }

    /// One sample at `x` along the row.
    async fn step_to(&mut self, x: f64) {
        self.wheel.roll_to(x);
        self.send_sample().await;
    }

    /// To `x` along the row, a sample every 10 m or less.
    async fn go_to(&mut self, x: f64) {
        for stop in self.wheel.stops(x, 10.0) {
            self.step_to(stop).await;
        }
    }

    /// The headland turn, 8 m, to `x` on the row.
    async fn turn(&mut self, x: f64) {
        for _ in 0..2 {
            self.wheel.turn(4.0);
            self.send_sample().await;
        }
        self.wheel.x = x;
    }

    /// The raw metres into the pass the job has from the last sample.
    fn pass_raw(&self) -> f64 {
        metres(self.pulses) - metres(self.pass_start_pulses)
    }
}

async fn job(server: &Server, id: i64) -> Value {
    let (status, job) = send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}"))).await;
    assert_eq!(status, StatusCode::OK, "{job}");
    job
}

async fn stays_of(server: &Server, id: i64, pass: u32) -> Vec<Value> {
    let (status, stays) =
        send(server.admin(Method::GET, &format!("/api/v1/jobs/{id}/as-applied"))).await;
    assert_eq!(status, StatusCode::OK, "{stays}");
    stays
        .as_array()
        .expect("stays")
        .iter()
        .filter(|s| s["pass"] == pass)
        .cloned()
        .collect()
}

fn f(value: &Value, name: &str) -> f64 {
    value[name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name}: {value}"))
}

fn close(got: f64, expected: f64, tolerance: f64, what: &str) {
    assert!(
        (got - expected).abs() <= tolerance,
        "{what}: got {got}, expected {expected} (off by {})",
        got - expected
    );
}

fn warning<'a>(job: &'a Value, code: &str) -> Option<&'a Value> {
    job["warnings"]
        .as_array()
        .and_then(|w| w.iter().find(|w| w["code"] == code))
}

/// The profile the job shows, bin by bin, against the test's.
fn assert_profile(job: &Value, pass: u32, passes: &[u32], expected: &[Option<f64>]) {
    let profile = &job["slip_profile"];
    assert_eq!(profile["pass"], pass, "{profile}");
    assert_eq!(profile["passes"], json!(passes), "{profile}");
    assert_eq!(profile["bin_m"], BIN_M, "{profile}");
    assert_eq!(profile["row_length_m"], ROW_M, "{profile}");
    let slip = profile["slip"].as_array().expect("slip");
    assert_eq!(slip.len(), 100, "{profile}");
    for (i, (got, want)) in slip.iter().zip(expected).enumerate() {
        let want = want.unwrap_or_else(|| panic!("bin {i} measured by the test"));
        close(
            got.as_f64().unwrap_or(f64::NAN),
            want,
            1e-9,
            &format!("pass {pass}'s slip in bin {i}"),
        );
    }
}

/// The stays of a pass in order, placed: each begins where the one before ended, the
/// first at the pass start and the last at the row's end, each with its placed length's
/// area and its rate's amount.
fn assert_placed_tiling(stays: &[Value], pass: u32, end_m: f64) {
    let mut at = 0.0;
    for s in stays {
        let (from, to) = (f(s, "placed_from_m"), f(s, "placed_to_m"));
        close(from, at, 1e-6, &format!("pass {pass}: the start of {s}"));
        assert!(to > from, "{s}");
        close(
            f(s, "area_ha"),
            (to - from) * WIDTH_M / 10_000.0,
            1e-12,
            &format!("the area of {s}"),
        );
        close(
            f(s, "amount_kg"),
            f(s, "rate") * f(s, "area_ha"),
            1e-9,
            &format!("the amount of {s}"),
        );
        at = to;
    }
    close(at, end_m, 1e-6, &format!("the end of pass {pass}"));
}

#[tokio::test]
async fn a_pass_ended_near_the_rows_end_is_placed_on_it_and_a_stopped_one_is_placed_nowhere() {
    let server = Server::start().await;
    let (field, prescription) = field(&[]);
    let seeded = server
        .seed_job_on(
            field,
            prescription,
            wheelgrid_tests::paper_implement(),
            COEFFICIENT,
        )
        .await;
    let id = seeded.job_id;
    let mut tractor = Tractor::connect(&server, &seeded).await;

    // Pass 0, forward, no marks: the driver ends it at the row's end, where the job has
    // 0.96 of what the wheel read (3 % and 5 % slip): 1.6 m short of 995 m.
    tractor.press("pass_start").await;
    tractor.go_to(ROW_M).await;
    let raw = tractor.pass_raw();
    let live_end = raw * (1.0 - COEFFICIENT);
    assert!(
        (1.0..=2.0).contains(&(ROW_M - live_end)),
        "the test's drive: the job has the row's end at {live_end} m"
    );
    close(
        f(&job(&server, id).await, "distance_m"),
        live_end,
        1e-6,
        "the live distance at the row's end",
    );
    tractor.press("pass_end").await;
    let turning = job(&server, id).await;
    assert!(warning(&turning, "pass_length").is_none(), "{turning}");
    assert_eq!(
        turning["anchors"], 1,
        "the row's end is an anchor: {turning}"
    );
    // The segment from the pass start to the row's end measured the row's mean slip,
    // which is now in force and the whole row's profile for pass 1.
    let u = (raw - ROW_M) / ROW_M;
    close(
        f(&turning, "coefficient"),
        u,
        1e-9,
        "the coefficient in force",
    );
    let row = [Segment {
        pass: 0,
        from_x: 0.0,
        to_x: ROW_M,
        u,
    }];
    assert_profile(&turning, 1, &[0], &bins_for(1, &row));

    // The record: 25 stays, live at the cell boundaries the job had, placed by
    // 995 / live_end about the pass start, so the last ends at the row's end.
    let ratio = ROW_M / live_end;
    let stays = stays_of(&server, id, 0).await;
    assert_eq!(stays.len(), 25, "{stays:?}");
    for (i, s) in stays.iter().enumerate() {
        let live_from = 40.0 * i as f64;
        let live_to = if i == 24 {
            live_end
        } else {
            40.0 * (i + 1) as f64
        };
        assert_eq!((&s["m"], &s["n"]), (&json!(i + 1), &json!(1)), "{s}");
        close(f(s, "from_m"), live_from, 1e-6, "a live start");
        close(f(s, "to_m"), live_to, 1e-6, "a live end");
        close(
            f(s, "placed_from_m"),
            live_from * ratio,
            1e-6,
            "a placed start",
        );
        close(f(s, "placed_to_m"), live_to * ratio, 1e-6, "a placed end");
    }
    close(
        f(&stays[24], "placed_to_m"),
        ROW_M,
        1e-6,
        "the last stay's end",
    );
    assert_placed_tiling(&stays, 0, ROW_M);
    close(
        f(&turning, "area_ha"),
        ROW_M * WIDTH_M / 10_000.0,
        1e-9,
        "the job's area",
    );

    // Pass 1, back: the driver stops 40 m short of the start edge and ends the pass
    // there. The job reckons through the profile (a raw metre is 1 / (1 + u) m all
    // along), so it has the pass some 40 m short of the row: not the row's end, nothing
    // placed, and the pass check says so.
    tractor.turn(ROW_M).await;
    tractor.press("pass_start").await;
    tractor.go_to(40.0).await;
    let live_stop = tractor.pass_raw() / (1.0 + u);
    assert!(
        ROW_M - live_stop > TOLERANCE_M,
        "the test's drive: {live_stop} m"
    );
    tractor.press("pass_end").await;
    let stopped = job(&server, id).await;
    let check = warning(&stopped, "pass_length").unwrap_or_else(|| panic!("{stopped}"));
    assert_eq!(check["count"], 1, "{check}");
    assert_eq!(check["latest"]["pass"], 1, "{check}");
    assert_eq!(check["latest"]["row_length_m"], ROW_M, "{check}");
    close(
        f(&check["latest"], "distance_m"),
        live_stop,
        1e-6,
        "the stopped pass's length",
    );
    assert_eq!(stopped["anchors"], 0, "{stopped}");
    // Nothing learned from pass 1: pass 2 has what pass 0 measured, at weight 1/2.
    assert_profile(&stopped, 2, &[0], &bins_for(2, &row));
    // Driven back from the row's end, 35 m into cell 25: that stretch of cell 25, cells
    // 24 to 2, and the first 0.4 m of cell 1 the job had it in when it stopped.
    let stays = stays_of(&server, id, 1).await;
    assert_eq!(stays.len(), 25, "{stays:?}");
    close(
        f(&stays[0], "to_m"),
        35.0,
        1e-6,
        "cell 25's end, driven back",
    );
    for s in &stays {
        assert!(
            s.get("placed_from_m").is_none() && s.get("placed_to_m").is_none(),
            "a stopped pass places nothing: {s}"
        );
        close(
            f(s, "area_ha"),
            (f(s, "to_m") - f(s, "from_m")) * WIDTH_M / 10_000.0,
            1e-12,
            &format!("the live area of {s}"),
        );
    }
    close(f(&stays[24], "to_m"), live_stop, 1e-6, "the last live end");
}

/// The marks of the rows below, metres from the start edge.
const MARKS: [f64; 2] = [305.0, 655.0];

/// What pass 0 below measured: the raw metres into the pass at each press.
struct Pass0 {
    /// At the marker by 305 m (0.4 m past it), by 655 m (0.3 m before it), and at
    /// `pass_end` (1 m before the row's end).
    raw: [f64; 3],
}

impl Pass0 {
    /// The live distance at each press: 0.96 a raw metre to the first mark, then the
    /// slip each segment measured.
    fn live(&self) -> [f64; 3] {
        let [r1, r2, r3] = self.raw;
        let [u1, u2, _] = self.slips();
        [
            r1 * (1.0 - COEFFICIENT),
            MARKS[0] + (r2 - r1) / (1.0 + u1),
            MARKS[1] + (r3 - r2) / (1.0 + u2),
        ]
    }

    /// `u = (raw - true) / true` of each segment: to the first mark, between the marks,
    /// to the row's end.
    fn slips(&self) -> [f64; 3] {
        let [r1, r2, r3] = self.raw;
        [
            (r1 - MARKS[0]) / MARKS[0],
            (r2 - r1 - (MARKS[1] - MARKS[0])) / (MARKS[1] - MARKS[0]),
            (r3 - r2 - (ROW_M - MARKS[1])) / (ROW_M - MARKS[1]),
        ]
    }

    fn segments(&self) -> Vec<Segment> {
        let [u1, u2, u3] = self.slips();
        vec![
            Segment {
                pass: 0,
                from_x: 0.0,
                to_x: MARKS[0],
                u: u1,
            },
            Segment {
                pass: 0,
                from_x: MARKS[0],
                to_x: MARKS[1],
                u: u2,
            },
            Segment {
                pass: 0,
                from_x: MARKS[1],
                to_x: ROW_M,
                u: u3,
            },
        ]
    }
}

/// A job on a row with marks at 305 m and 655 m, and its bridge.
async fn marked_job(server: &Server) -> (i64, Tractor) {
    let (field, prescription) = field(&MARKS);
    let seeded = server
        .seed_job_on(
            field,
            prescription,
            wheelgrid_tests::paper_implement(),
            COEFFICIENT,
        )
        .await;
    let tractor = Tractor::connect(server, &seeded).await;
    (seeded.job_id, tractor)
}

/// Pass 0, forward: the driver presses the marker 0.4 m past the first mark and 0.3 m
/// before the second, and `pass_end` 1 m before the row's end (where the job, having the
/// last segment's 5 % slip corrected by the middle one's 3.7 %, has the implement some
/// 4 m past it, still inside the last cell). Checks the job where it re-anchored.
async fn drive_pass_0(server: &Server, id: i64, tractor: &mut Tractor) -> Pass0 {
    let mut raw = [0.0; 3];
    tractor.press("pass_start").await;
    for (i, (x, key)) in [
        (MARKS[0] + 0.4, "marker"),
        (MARKS[1] - 0.3, "marker"),
        (ROW_M - 1.0, "pass_end"),
    ]
    .into_iter()
    .enumerate()
    {
        tractor.go_to(x).await;
        raw[i] = tractor.pass_raw();
        let pass = Pass0 { raw };
        close(
            f(&job(server, id).await, "distance_m"),
            pass.live()[i],
            1e-6,
            &format!("the live distance at press {i} of pass 0"),
        );
        tractor.press(key).await;
        if i < 2 {
            let anchored = job(server, id).await;
            assert_eq!(anchored["anchors"], i + 1, "{anchored}");
            assert_eq!(anchored["distance_m"], MARKS[i], "{anchored}");
            close(
                f(&anchored, "coefficient"),
                pass.slips()[i],
                1e-9,
                "the segment's slip in force",
            );
        }
    }
    let pass = Pass0 { raw };
    assert!(
        (pass.live()[2] - ROW_M).abs() <= TOLERANCE_M,
        "the test's drive: pass 0 ends at {} m",
        pass.live()[2]
    );
    pass
}

#[tokio::test]
async fn the_next_pass_reckons_through_the_slip_the_passes_before_measured_bin_by_bin() {
    let server = Server::start().await;
    let (id, mut tractor) = marked_job(&server).await;
    let pass0 = drive_pass_0(&server, id, &mut tractor).await;
    let mut segments = pass0.segments();
    let [ua, ub, uc] = pass0.slips();
    eprintln!("pass 0 measured u = {ua:.6}, {ub:.6}, {uc:.6}");
    assert!(
        ua < ub && ub < uc,
        "the test's wheel slips more along the row"
    );

    // What pass 0 measured is pass 1's profile: each bin the slip of the segment over
    // it, and the two bins a mark splits half of each.
    let turning = job(&server, id).await;
    let bins1 = bins_for(1, &segments);
    assert_profile(&turning, 1, &[0], &bins1);
    // The line through the segments' middles keeps each segment's mean: the profile
    // reckons the whole row at exactly the raw metres pass 0 read over it, and the first
    // and last bins, before the first middle and past the last, are those segments' own
    // slips moved by their offsets only.
    close(
        raw_of_row(&bins1),
        pass0.raw[2],
        1e-6,
        "the row's raw metres in pass 1's profile",
    );
    assert!(
        bins1[0] != bins1[29],
        "a slip that changes along the row is followed"
    );

    // Pass 1, back from the row's end: at every sample the job is where the test's own
    // reckoning through the bins puts it, from the pass start and then from the mark at
    // 655 m (340 m into the pass), which the driver passes by 0.4 m before pressing.
    tractor.turn(ROW_M).await;
    tractor.press("pass_start").await;
    // Past the row's end, the correction in force: the last segment measured.
    let mut factor = 1.0 / (1.0 + uc);
    let mut anchor = (0.0, 0.0);
    let mut stops: Vec<(f64, bool)> = Vec::new();
    let mut x = ROW_M;
    while x - 10.0 > MARKS[1] - 0.4 {
        x -= 10.0;
        stops.push((x, false));
    }
    stops.push((MARKS[1] - 0.4, true));
    x = MARKS[1] - 0.4;
    while x - 10.0 > -0.6 {
        x -= 10.0;
        stops.push((x, false));
    }
    stops.push((-0.6, false));
    let mut checked = 0;
    let mut raw_at_mark = f64::NAN;
    for (x, press) in stops {
        tractor.step_to(x).await;
        let raw = tractor.pass_raw();
        let expected = reckon(&bins1, false, anchor, raw, factor);
        let now = job(&server, id).await;
        close(
            f(&now, "distance_m"),
            expected,
            1e-6,
            &format!("pass 1's distance at x = {x} m, {raw} m raw"),
        );
        if let Some(u) = slip_here(&bins1, false, expected) {
            close(
                f(&now, "coefficient"),
                u,
                1e-9,
                &format!("pass 1's coefficient at x = {x} m"),
            );
        }
        checked += 1;
        if press {
            tractor.press("marker").await;
            let anchored = job(&server, id).await;
            assert_eq!(anchored["anchors"], 1, "{anchored}");
            assert_eq!(anchored["distance_m"], ROW_M - MARKS[1], "{anchored}");
            anchor = (raw, ROW_M - MARKS[1]);
            raw_at_mark = raw;
            factor = 1.0 / (1.0 + (raw - anchor.1) / anchor.1);
        }
    }
    assert!(checked > 90, "{checked} samples checked");
    let raw_end = tractor.pass_raw();
    let live_end = reckon(&bins1, false, anchor, raw_end, factor);
    assert!((live_end - ROW_M).abs() <= TOLERANCE_M, "{live_end}");
    tractor.press("pass_end").await;

    // Pass 1 measured from the row's end to the mark, and from the mark to the start
    // edge (the row's end of a reverse pass): pass 2's profile weighs it 1 and pass 0 1/2.
    let ud = (raw_at_mark - (ROW_M - MARKS[1])) / (ROW_M - MARKS[1]);
    let ue = (raw_end - raw_at_mark - MARKS[1]) / MARKS[1];
    eprintln!("pass 1 measured u = {ud:.6}, {ue:.6}");
    segments.push(Segment {
        pass: 1,
        from_x: MARKS[1],
        to_x: ROW_M,
        u: ud,
    });
    segments.push(Segment {
        pass: 1,
        from_x: 0.0,
        to_x: MARKS[1],
        u: ue,
    });
    let turning = job(&server, id).await;
    assert!(warning(&turning, "pass_length").is_none(), "{turning}");
    assert_profile(&turning, 2, &[0, 1], &bins_for(2, &segments));
    // Pass 2 weighs pass 1 at 1 and pass 0 at 1/2: over the whole row, the raw metres
    // its profile reckons are the 2:1 mean of what the two passes read.
    close(
        raw_of_row(&bins_for(2, &segments)),
        (raw_end + 0.5 * pass0.raw[2]) / 1.5,
        1e-6,
        "the row's raw metres in pass 2's profile",
    );

    // Pass 1's record is placed between its anchors, end to end. The driver pressed
    // pass_end 0.6 m past the start edge, where the job had the implement at `live_end`:
    // what it had past the row's end is outside the field, so the record stops at the
    // row's end in the job's reckoning, placed by the last segment's ratio like the rest.
    let (a, row) = (ROW_M - MARKS[1], ROW_M);
    let end = a + (row - a) * (row - a) / (live_end - a);
    assert!(live_end > row && row - end < 0.7, "{live_end} {end}");
    assert_placed_tiling(&stays_of(&server, id, 1).await, 1, end);
}

#[tokio::test]
async fn the_stays_of_a_closed_segment_are_placed_between_its_anchors() {
    let server = Server::start().await;
    let (id, mut tractor) = marked_job(&server).await;
    let pass0 = drive_pass_0(&server, id, &mut tractor).await;
    let live = pass0.live();
    // The test's drive: each press in the cell of its mark (cells 8 and 17), so the
    // stays there run on across the anchor.
    assert!(280.0 < live[0] && live[0] <= 320.0, "{live:?}");
    assert!(640.0 < live[1] && live[1] <= 680.0, "{live:?}");
    assert!(960.0 < live[2] && live[2] <= 1000.0, "{live:?}");
    // Each segment's live stretch placed about its first anchor by true / live.
    let placed = |x: f64| {
        if x <= MARKS[0] {
            x * MARKS[0] / live[0]
        } else if x <= MARKS[1] {
            MARKS[0] + (x - MARKS[0]) * (MARKS[1] - MARKS[0]) / (live[1] - MARKS[0])
        } else {
            MARKS[1] + (x - MARKS[1]) * (ROW_M - MARKS[1]) / (live[2] - MARKS[1])
        }
    };
    // The live boundaries: the cells' (before the first mark's cell ends, in the first
    // segment's reckoning; after, in the anchors'), and where the pass ended.
    let boundaries: Vec<f64> = (0..25)
        .map(|k| 40.0 * f64::from(k))
        .chain([live[2]])
        .collect();
    let stays = stays_of(&server, id, 0).await;
    assert_eq!(stays.len(), 25, "{stays:?}");
    for (i, s) in stays.iter().enumerate() {
        let m = i as u32 + 1;
        assert_eq!((&s["m"], &s["n"]), (&json!(m), &json!(1)), "{s}");
        let (from, to) = (boundaries[i], boundaries[i + 1]);
        close(
            f(s, "placed_from_m"),
            placed(from),
            1e-6,
            &format!("cell {m}'s placed start"),
        );
        close(
            f(s, "placed_to_m"),
            placed(to),
            1e-6,
            &format!("cell {m}'s placed end"),
        );
        close(
            f(s, "area_ha"),
            (placed(to) - placed(from)) * WIDTH_M / 10_000.0,
            1e-12,
            &format!("cell {m}'s area"),
        );
        close(
            f(s, "amount_kg"),
            rate(m, 1) * (placed(to) - placed(from)) * WIDTH_M / 10_000.0,
            1e-9,
            &format!("cell {m}'s amount"),
        );
        // Live where no anchor came between its ends: where the job had it.
        if ![8, 17].contains(&m) {
            close(
                f(s, "from_m"),
                from,
                1e-6,
                &format!("cell {m}'s live start"),
            );
            close(f(s, "to_m"), to, 1e-6, &format!("cell {m}'s live end"));
        }
    }
    // The marks' stays take each side's placing: cell 8 from 280 m live in the first
    // segment to 320 m live in the second.
    close(
        f(&stays[7], "placed_from_m"),
        280.0 * MARKS[0] / live[0],
        1e-6,
        "cell 8's start",
    );
    close(
        f(&stays[7], "placed_to_m"),
        MARKS[0] + 15.0 * 350.0 / (live[1] - MARKS[0]),
        1e-6,
        "cell 8's end",
    );
    close(f(&stays[24], "placed_to_m"), ROW_M, 1e-6, "the row's end");
    assert_placed_tiling(&stays, 0, ROW_M);
    let view = job(&server, id).await;
    close(
        f(&view, "area_ha"),
        ROW_M * WIDTH_M / 10_000.0,
        1e-9,
        "the job's area",
    );
    let amount: f64 = stays.iter().map(|s| f(s, "amount_kg")).sum();
    close(f(&view, "amount_kg"), amount, 1e-9, "the job's amount");
}

/// A microcontroller's counter on the tractor, printed in the line protocol (its clock
/// a second ahead of the drive's): the whole drive written before the bridge reads it.
#[derive(Default)]
struct Counter {
    lines: String,
    wheel: Wheel,
    pulses: u32,
    pass_start_pulses: u32,
    /// The pass under way, if any.
    pass: Option<u32>,
    passes: u32,
    /// Every sample's raw metres into pass 1.
    pass_1: Vec<f64>,
}

impl Counter {
    fn t_ms(&self) -> u64 {
        self.wheel.t_ms() + 1_000
    }

    fn sample(&mut self) {
        self.pulses = self.wheel.pulses();
        let line = format!("S {} {} {}\n", self.t_ms(), self.pulses * 12, self.pulses);
        self.lines.push_str(&line);
        if self.pass == Some(1) {
            self.pass_1.push(self.pass_raw());
        }
    }

    fn press(&mut self, key: &str) {
        match key {
            "pass_start" => {
                self.pass_start_pulses = self.pulses;
                self.pass = Some(self.passes);
                self.passes += 1;
            }
            "pass_end" => self.pass = None,
            _ => {}
        }
        let line = format!("K {} {key}\n", self.t_ms());
        self.lines.push_str(&line);
    }

    /// To `x` along the row, a sample every 2.5 m or less; answers the raw metres into
    /// the pass there.
    fn go_to(&mut self, x: f64) -> f64 {
        for stop in self.wheel.stops(x, 2.5) {
            self.wheel.roll_to(stop);
            self.sample();
        }
        self.pass_raw()
    }

    /// The headland turn, 8 m, to `x` on the row.
    fn turn(&mut self, x: f64) {
        self.wheel.turn(8.0);
        self.sample();
        self.wheel.x = x;
    }

    fn pass_raw(&self) -> f64 {
        metres(self.pulses) - metres(self.pass_start_pulses)
    }
}

#[tokio::test]
async fn a_protocol_2_bridge_reckons_through_the_same_profile_as_the_server() {
    let server = Server::start().await;
    let (field, prescription) = field(&MARKS);
    let seeded = server
        .seed_job_on(
            field,
            prescription,
            wheelgrid_tests::paper_implement(),
            COEFFICIENT,
        )
        .await;
    let commands: Commands = Arc::new(Mutex::new(Vec::new()));
    let spool = tempfile::tempdir().expect("spool");
    let mut bridge = start_bridge(
        &seeded.device_token,
        &server.base,
        spool.path(),
        "2",
        &commands,
    );
    assert!(
        until(Duration::from_secs(20), || holds(&commands, seeded.job_id)).await,
        "the bridge never had its job"
    );
    // The drive of the tests above, a sample every 2.5 m of ground.
    let mut counter = Counter::default();
    counter.sample();
    counter.press("pass_start");
    let r1 = counter.go_to(MARKS[0] + 0.4);
    counter.press("marker");
    let r2 = counter.go_to(MARKS[1] - 0.3);
    counter.press("marker");
    let r3 = counter.go_to(ROW_M - 1.0);
    counter.press("pass_end");
    counter.turn(ROW_M);
    counter.press("pass_start");
    let r4 = counter.go_to(MARKS[1] - 0.4);
    counter.press("marker");
    let r5 = counter.go_to(-0.6);
    counter.press("pass_end");
    {
        use tokio::io::AsyncWriteExt as _;
        let stdin = bridge.stdin.as_mut().expect("the counter");
        stdin
            .write_all(counter.lines.as_bytes())
            .await
            .expect("the bridge reads its counter");
    }
    bridge.drain().await;

    let (_, device) = send(server.admin(
        Method::GET,
        &format!("/api/v1/devices/{}", seeded.device_id),
    ))
    .await;
    let messages = device["messages"].as_u64().expect("messages");
    let view = job(&server, seeded.job_id).await;
    assert_eq!(view["commands_checked"].as_u64(), Some(messages), "{view}");
    assert_eq!(view["commands_diverged"].as_u64().unwrap_or(0), 0, "{view}");
    assert!(warning(&view, "command_diverged").is_none(), "{view}");

    // The profile both copies learned is the drive's.
    let pass0 = Pass0 { raw: [r1, r2, r3] };
    let mut segments = pass0.segments();
    let [_, _, uc] = pass0.slips();
    let ud = (r4 - (ROW_M - MARKS[1])) / (ROW_M - MARKS[1]);
    let ue = (r5 - r4 - MARKS[1]) / MARKS[1];
    let bins1 = bins_for(1, &segments);
    segments.extend([
        Segment {
            pass: 1,
            from_x: MARKS[1],
            to_x: ROW_M,
            u: ud,
        },
        Segment {
            pass: 1,
            from_x: 0.0,
            to_x: MARKS[1],
            u: ue,
        },
    ]);
    assert_profile(&view, 2, &[0, 1], &bins_for(2, &segments));
    // The check could fail: a copy reckoning pass 1 by the marks alone (the last
    // segment's slip in force, then the mark's) has the implement in another cell than
    // the profile does at some of the samples it was compared at.
    let apart = counter
        .pass_1
        .iter()
        .filter(|&&raw| {
            let (by_profile, by_marks) = if raw < r4 {
                (
                    reckon(&bins1, false, (0.0, 0.0), raw, 1.0 / (1.0 + uc)),
                    raw / (1.0 + uc),
                )
            } else {
                let s = ROW_M - MARKS[1];
                (
                    reckon(&bins1, false, (r4, s), raw, 1.0 / (1.0 + ud)),
                    s + (raw - r4) / (1.0 + ud),
                )
            };
            (by_profile / 40.0).ceil() != (by_marks / 40.0).ceil()
        })
        .count();
    eprintln!(
        "{messages} messages checked; in {apart} of pass 1's {} samples the marks alone \
         would have had another cell",
        counter.pass_1.len()
    );
    assert!(apart > 0, "the drive cannot tell the two copies apart");
}
