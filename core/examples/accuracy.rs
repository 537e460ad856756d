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
/// A driver's press is within this many metres of the mark (0.2 s at 2.5 m/s).
const MARK_ERROR_M: f64 = 0.5;

fn field() -> SlipField {
    SlipField {
        amplitude: 0.01,
        correlation_m: 150.0,
        drift_per_pass: 0.15,
    }
}

fn drive(seed: u64, row_m: f64, marks: bool) -> Drive {
    Drive {
        passes: PASSES,
        pass_length_m: row_m,
        slip: 0.038,
        slip_field: Some(field()),
        marks_m: if marks {
            (1..)
                .map(|i| f64::from(i) * MARK_SPACING_M)
                .take_while(|&m| m < row_m)
                .collect()
        } else {
            Vec::new()
        },
        mark_error_m: MARK_ERROR_M,
        seed,
        ..Drive::default()
    }
}

/// The study's coefficient from a 150 m run from the start edge, poles every 25 m.
fn calibrate(implement: &Implement, seed: u64) -> f64 {
    let run = Drive {
        passes: 1,
        pass_length_m: 150.0,
        pole_spacing_m: Some(25.0),
        marks_m: Vec::new(),
        ..drive(seed, 150.0, false)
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

/// What one way of positioning gives over every pass of every seed.
#[derive(Default)]
struct Tally {
    errors: Vec<f64>,
    passes: usize,
    flagged: usize,
}

impl Tally {
    fn quantile(&self, q: f64) -> f64 {
        let mut sorted = self.errors.clone();
        sorted.sort_by(f64::total_cmp);
        let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
        sorted.get(i).copied().unwrap_or(f64::NAN)
    }
}

fn run(
    implement: &Implement,
    row_m: f64,
    correction: Correction,
    marks: bool,
    tally: &mut Tally,
    seed: u64,
) {
    let cells = (row_m / CELL_M).ceil() as u32;
    let grid = field_grid(cells);
    let prescription =
        Prescription::from_cells(&grid, "kg/ha", 150.0, Vec::new(), DEFAULT_MAX_RATE)
            .expect("prescription");
    let d = drive(seed, row_m, marks);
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
        },
    };
    let mut job = Job::new(config);
    let boundaries: Vec<f64> = (1..cells).map(|k| f64::from(k) * CELL_M).collect();
    let mut crossed = vec![false; boundaries.len()];
    let mut prev: Option<(f64, f64)> = None;
    for step in Simulator::new(implement, d) {
        let events = job.feed(step.input());
        for e in &events {
            match e {
                Event::PassStarted { .. } => {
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
                    tally.errors.push((at - b).abs());
                }
            }
        }
        prev = Some((s, t));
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
    println!(
        "Boundary error, metres (|true place - boundary| when the job changes cell), {SEEDS} seeds x {PASSES} passes, 40 m cells; slip 3.8 % +- about 1 % along the row (correlation 150 m), drifting across passes; marks every {MARK_SPACING_M} m pressed within +-{MARK_ERROR_M} m.\n"
    );
    println!("| row | positioning | boundaries | p50 | p95 | max | passes the pass check flags |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    for row_m in [250.0, 500.0, 1000.0] {
        let ways: [(&str, bool, bool); 3] = [
            ("no correction", false, false),
            ("single coefficient (150 m run)", true, false),
            ("single coefficient + marks every 200 m", true, true),
        ];
        for (name, corrected, marks) in ways {
            let mut tally = Tally::default();
            for seed in 1..=SEEDS {
                let correction = if corrected {
                    Correction::Coefficient(calibrate(&implement, seed))
                } else {
                    Correction::NONE
                };
                run(&implement, row_m, correction, marks, &mut tally, seed);
            }
            println!(
                "| {row_m} m | {name} | {} | {:.2} | {:.2} | {:.2} | {} of {} |",
                tally.errors.len(),
                tally.quantile(0.5),
                tally.quantile(0.95),
                tally.quantile(1.0),
                tally.flagged,
                tally.passes
            );
        }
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
