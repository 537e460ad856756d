//! The along-row position error at every cell boundary, from the seeded simulator whose
//! slip varies along the row (docs/accuracy.md): the tables of
//! `docs/accuracy.md`.
//!
//!     cargo run --release -p wheelgrid-core --example accuracy
//!
//! For each row length and way of positioning, every pass of every seed is driven through
//! the job state machine, and at each moment the job moves its cell across a boundary the
//! implement's true place is compared with the boundary's (interpolated between the two
//! messages around the crossing). The single coefficient is measured as the study does:
//! a 150 m run from the start edge with a pole every 25 m, `u` the mean of the poles'
//! relative errors.
//!
//! A second table measures look-ahead: an implement metering with a 2 s delay, its rate
//! changing from cell to cell, driven with an exact correction so that the record's
//! places are true ones; where each new rate landed on the ground against its boundary,
//! with and without look-ahead.

use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{Accuracy, Event, Job, JobConfig, Phase};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::{Drive, Emitted, Simulator, SlipField};
use wheelgrid_core::units::Direction;

const CELL_M: f64 = 40.0;
const SEEDS: u64 = 8;
const PASSES: u32 = 12;
const MARK_SPACING_M: f64 = 200.0;
/// A driver's press is within this many metres of the mark (0.2 s at 2.5 m/s), and of
/// the row's end ...
const MARK_ERROR_M: f64 = 0.5;
/// ... or, for a careful driver, of the mark within this many.
const CAREFUL_MARK_ERROR_M: f64 = 0.3;

/// The two slip fields: the shorter waves of the first tables, and a second field,
/// smoother and longer.
const FIELDS: [(&str, SlipField); 2] = [
    (
        "wavelengths 105 m to 450 m",
        SlipField {
            amplitude: 0.01,
            wavelengths_m: (105.0, 450.0),
            drift_per_pass: 0.15,
        },
    ),
    (
        "wavelengths 250 m to 1.5 km",
        SlipField {
            amplitude: 0.01,
            wavelengths_m: (250.0, 1500.0),
            drift_per_pass: 0.15,
        },
    ),
];

fn drive(field: SlipField, seed: u64, row_m: f64, marks: bool, mark_error_m: f64) -> Drive {
    Drive {
        passes: PASSES,
        pass_length_m: row_m,
        slip: 0.038,
        slip_field: Some(field),
        marks_m: if marks {
            (1..)
                .map(|i| f64::from(i) * MARK_SPACING_M)
                .take_while(|&m| m < row_m)
                .collect()
        } else {
            Vec::new()
        },
        mark_error_m,
        pass_end_error_m: MARK_ERROR_M,
        seed,
        ..Drive::default()
    }
}

/// The study's coefficient from a 150 m run from the start edge, poles every 25 m.
fn calibrate(implement: &Implement, field: SlipField, seed: u64) -> f64 {
    let run = Drive {
        passes: 1,
        pass_length_m: 150.0,
        pole_spacing_m: Some(25.0),
        marks_m: Vec::new(),
        pass_end_error_m: 0.0,
        ..drive(field, seed, 150.0, false, 0.0)
    };
    let primary = implement.primary();
    let mut last_raw = 0.0;
    let mut errors = Vec::new();
    for step in Simulator::new(implement, run) {
        match step.emitted {
            Emitted::Sample(counts) => {
                let pulses = counts.get(primary).map_or(0, |c| c.0);
                last_raw = implement.raw_distance_m(primary, u64::from(pulses));
            }
            Emitted::Key(wheelgrid_core::units::Key::Marker) => {
                errors.push((last_raw - step.true_distance_m) / step.true_distance_m);
            }
            Emitted::Key(_) => {}
        }
    }
    errors.iter().sum::<f64>() / errors.len() as f64
}

/// A field of 40 m cells, `cells` along, a 3.6 m column for every pass.
fn field_grid(cells: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: CELL_M,
        cell_width_m: 3.6,
        lean_deg: 0.0,
        cells_along: cells,
        cells_across: PASSES,
    })
    .expect("grid")
}

/// A way of positioning.
#[derive(Debug, Clone, Copy)]
struct Way {
    name: &'static str,
    /// The single coefficient of a 150 m run (else none).
    corrected: bool,
    /// Marks every 200 m.
    marks: bool,
    /// The row's end as a mark and the slip profile (docs/method.md section 13).
    learning: bool,
    /// The driver's presses at the marks are within this many metres.
    press_m: f64,
}

const WAYS: [Way; 6] = [
    Way {
        name: "no correction",
        corrected: false,
        marks: false,
        learning: false,
        press_m: MARK_ERROR_M,
    },
    Way {
        name: "single coefficient (150 m run)",
        corrected: true,
        marks: false,
        learning: false,
        press_m: MARK_ERROR_M,
    },
    Way {
        name: "+ marks every 200 m, each segment's slip for the next",
        corrected: true,
        marks: true,
        learning: false,
        press_m: MARK_ERROR_M,
    },
    Way {
        name: "+ the row's end as a mark, slip profile",
        corrected: true,
        marks: false,
        learning: true,
        press_m: MARK_ERROR_M,
    },
    Way {
        name: "+ marks every 200 m and the row's end, slip profile",
        corrected: true,
        marks: true,
        learning: true,
        press_m: MARK_ERROR_M,
    },
    Way {
        name: "+ marks every 200 m pressed within 0.3 m, and the row's end, slip profile",
        corrected: true,
        marks: true,
        learning: true,
        press_m: CAREFUL_MARK_ERROR_M,
    },
];

/// What one way of positioning gives over every pass of every seed: the live boundary
/// errors and the placed record's, each with its pass.
#[derive(Default)]
struct Tally {
    errors: Vec<(u32, f64)>,
    placed: Vec<(u32, f64)>,
    passes: usize,
    flagged: usize,
}

/// p50, p95 and max of the errors of the passes `keep` takes.
fn quantiles_of(errors: &[(u32, f64)], keep: impl Fn(u32) -> bool) -> (usize, f64, f64, f64) {
    let mut sorted: Vec<f64> = errors.iter().filter(|e| keep(e.0)).map(|e| e.1).collect();
    if sorted.is_empty() {
        return (0, f64::NAN, f64::NAN, f64::NAN);
    }
    let n = sorted.len();
    let (p50, p95, max) = quantiles(&mut sorted);
    (n, p50, p95, max)
}

fn run(
    implement: &Implement,
    field: SlipField,
    row_m: f64,
    way: Way,
    seed: u64,
    tally: &mut Tally,
) {
    let correction = if way.corrected {
        Correction::Coefficient(calibrate(implement, field, seed))
    } else {
        Correction::NONE
    };
    let cells = (row_m / CELL_M).ceil() as u32;
    let grid = field_grid(cells);
    // The rate changes at every boundary, so each one is where a rate change landed.
    let rates: Vec<_> = grid
        .cells()
        .map(|c| (c, if c.m % 2 == 0 { 100.0 } else { 200.0 }))
        .collect();
    let prescription = Prescription::from_cells(&grid, "kg/ha", 150.0, rates, DEFAULT_MAX_RATE)
        .expect("prescription");
    let d = drive(field, seed, row_m, way.marks, way.press_m);
    let config = JobConfig {
        grid,
        implement: implement.clone(),
        prescription: prescription.into(),
        corrections: vec![correction; implement.sensors().len()],
        start_direction: Direction::Forward,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Accuracy {
            marks_m: d.marks_m.clone(),
            row_length_m: Some(row_m),
            residual_per_m: 0.0,
            without_look_ahead: false,
            without_profile: !way.learning,
        },
    };
    let mut job = Job::new(config);
    // The boundaries in metres into a pass: a pass driven back starts at the row's end,
    // inside the grid's last cell when the row is not a whole number of cells.
    let lead = f64::from(cells) * CELL_M - row_m;
    let boundaries_of = |direction: Direction| -> Vec<f64> {
        let lead = if direction == Direction::Reverse {
            lead
        } else {
            0.0
        };
        (1..cells).map(|k| f64::from(k) * CELL_M - lead).collect()
    };
    let mut boundaries = boundaries_of(Direction::Forward);
    let mut crossed = vec![false; boundaries.len()];
    // Where each boundary truly was when the job crossed it: (pass, boundary, true place).
    let mut truths: Vec<(u32, f64, f64)> = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    for step in Simulator::new(implement, d) {
        let events = job.feed(step.input());
        for e in &events {
            match e {
                Event::PassStarted { direction, .. } => {
                    boundaries = boundaries_of(*direction);
                    crossed.iter_mut().for_each(|c| *c = false);
                    prev = None;
                }
                Event::PassEnded { distance_m, .. } => {
                    tally.passes += 1;
                    if (distance_m - row_m).abs() > (0.02 * row_m).max(2.0) {
                        tally.flagged += 1;
                    }
                }
                _ => {}
            }
        }
        if job.phase() != Phase::Applying {
            prev = None;
            continue;
        }
        let s = job.state().distance_m;
        let t = step.true_distance_m;
        if let Some((s0, t0)) = prev {
            for (b, done) in boundaries.iter().zip(crossed.iter_mut()) {
                if !*done && s0 < *b && *b <= s {
                    *done = true;
                    let at = t0 + (b - s0) / (s - s0) * (t - t0);
                    tally.errors.push((step.pass, (at - b).abs()));
                    truths.push((step.pass, *b, at));
                }
            }
        }
        prev = Some((s, t));
    }
    // The placed record: the stay the job closed at each boundary, where the record
    // places its end now, against where the implement truly was.
    for (pass, b, at) in truths {
        let placed = job
            .stays()
            .iter()
            .find(|s| s.pass == pass && (s.to_m - b).abs() < 1e-9)
            .and_then(|s| s.placed_to_m);
        if let Some(placed) = placed {
            tally.placed.push((pass, (placed - at).abs()));
        }
    }
}

/// Where each new rate landed, against its boundary, with a 2 s delay.
fn landing_errors(look_ahead: bool, seed: u64, out: &mut Vec<f64>) {
    let mut spec = ImplementSpec::study();
    spec.metering_delay_s = 2.0;
    let delayed = Implement::new(&spec).expect("implement");
    let grid = field_grid(25);
    let rates: Vec<_> = grid
        .cells()
        .map(|c| (c, f64::from(100 + 10 * c.m)))
        .collect();
    let prescription =
        Prescription::from_cells(&grid, "kg/ha", 0.0, rates, DEFAULT_MAX_RATE).expect("rates");
    let drive = Drive {
        passes: PASSES,
        pass_length_m: 1000.0,
        slip: 0.038,
        slip_variation: 0.0,
        seed,
        ..Drive::default()
    };
    let config = JobConfig {
        grid,
        implement: delayed.clone(),
        prescription: prescription.into(),
        corrections: vec![Correction::Scale(1.038); delayed.sensors().len()],
        start_direction: Direction::Forward,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Accuracy {
            without_look_ahead: !look_ahead,
            ..Accuracy::default()
        },
    };
    let job = Job::replay(config, Simulator::new(&delayed, drive).map(|s| s.input()));
    for w in job.stays().windows(2) {
        if w[0].pass == w[1].pass && w[0].rate != w[1].rate && w[0].rate > 0.0 {
            let boundary = (w[1].from_m / CELL_M).round() * CELL_M;
            out.push((w[1].from_m - boundary).abs());
        }
    }
}

fn quantiles(errors: &mut [f64]) -> (f64, f64, f64) {
    errors.sort_by(f64::total_cmp);
    let at = |q: f64| errors[((errors.len() as f64 - 1.0) * q).round() as usize];
    (at(0.5), at(0.95), at(1.0))
}

fn main() {
    let implement = Implement::new(&ImplementSpec::study()).expect("the study's implement");
    let mut first_pass = Vec::new();
    for (field_name, field) in FIELDS {
        println!(
            "Boundary error, metres (|true place - boundary| when the job changes cell), {SEEDS} seeds x {PASSES} passes, 40 m cells; slip 3.8 % +- about 1 % along the row ({field_name}), drifting across passes; marks every {MARK_SPACING_M} m and the row's end pressed within +-{MARK_ERROR_M} m. Placed: the record's end of each stay closed at a boundary, placed after the fact, against the true place.\n"
        );
        println!(
            "| row | positioning | boundaries | p50 | p95 | max | placed p50 | placed p95 | placed max | passes the pass check flags |"
        );
        println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        for row_m in [250.0, 500.0, 1000.0] {
            for way in WAYS {
                let mut tally = Tally::default();
                for seed in 1..=SEEDS {
                    run(&implement, field, row_m, way, seed, &mut tally);
                }
                let (n, p50, p95, max) = quantiles_of(&tally.errors, |_| true);
                let placed = match quantiles_of(&tally.placed, |_| true) {
                    (0, ..) => "| — | — | —".to_string(),
                    (_, a, b, c) => format!("| {a:.2} | {b:.2} | {c:.2}"),
                };
                println!(
                    "| {row_m} m | {} | {n} | {p50:.2} | {p95:.2} | {max:.2} {placed} | {} of {} |",
                    way.name, tally.flagged, tally.passes
                );
                if way.learning {
                    let (_, _, first, _) = quantiles_of(&tally.errors, |p| p == 0);
                    let (_, _, later, _) = quantiles_of(&tally.errors, |p| p > 0);
                    first_pass.push(format!(
                        "| {field_name} | {row_m} m | {} | {first:.2} | {later:.2} |",
                        way.name
                    ));
                }
            }
        }
        println!();
    }
    println!("The live p95 of the first pass (nothing learned yet) against the passes after it.\n");
    println!("| field | row | positioning | p95, first pass | p95, passes 2 to {PASSES} |");
    println!("|---|---|---|---:|---:|");
    for line in first_pass {
        println!("{line}");
    }
    println!(
        "\nWhere each new rate landed on the ground, metres from its boundary: a 2 s metering delay, 2.5 m/s +-5 %, samples at 10 Hz, {SEEDS} seeds x {PASSES} passes of 1,000 m.\n"
    );
    println!("| commands | rate changes | p50 | p95 | max |");
    println!("|---|---:|---:|---:|---:|");
    for (name, look_ahead) in [
        ("at the boundary (no look-ahead)", false),
        ("looking ahead speed x delay", true),
    ] {
        let mut errors = Vec::new();
        for seed in 1..=SEEDS {
            landing_errors(look_ahead, seed, &mut errors);
        }
        let n = errors.len();
        let (p50, p95, max) = quantiles(&mut errors);
        println!("| {name} | {n} | {p50:.2} | {p95:.2} | {max:.2} |");
    }
}
