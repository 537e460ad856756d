//! `wheelgrid demo`: a simulated tractor works a demo field through the job state machine.
//!
//! The demo field, implement and prescription are the ones a new user would set up first;
//! the correction comes from the study's own calibration run (examples/). The tractor is
//! the slip-aware simulator with both of the study's sensors on one wheel, and the job is
//! exactly the state machine the server runs, fed the frames a bridge would send.

use anyhow::Context;
use std::fmt::Write as _;
use wheelgrid_core::calibration::{self, Calibration, CalibrationKind, CalibrationSpec};
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{Event, Input, Job, JobConfig, KeyPress, Sample};
use wheelgrid_core::odometry::{Implement, ImplementSpec, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::{Drive, Emitted, Simulator};
use wheelgrid_core::units::Direction;

/// The study's calibration run, built in so the demo runs from anywhere.
pub const PAPER_RUN_CSV: &str = include_str!("../../examples/paper-calibration.csv");

/// The demo field: 7 cells of 40 m along 280 m rows, 4 columns of 18 m (five passes of
/// the 3.6 m implement each).
pub fn demo_grid() -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 18.0,
        lean_deg: 0.0,
        cells_along: 7,
        cells_across: 4,
    })
    .expect("the demo grid is valid")
}

/// The study's implement: a 3.6 m applicator, a 0.62 m wheel, both sensors.
pub fn demo_implement() -> ImplementSpec {
    ImplementSpec {
        working_width_m: 3.6,
        wheel_diameter_m: 0.62,
        sensors: vec![
            SensorSpec {
                name: "encoder".into(),
                pulses_per_rev: 360,
            },
            SensorSpec {
                name: "proximity".into(),
                pulses_per_rev: 30,
            },
        ],
        primary_sensor: "proximity".into(),
    }
}

/// A prescription that rises towards the far corner, 120 to 210 kg/ha.
pub fn demo_prescription(grid: &FieldGrid) -> Prescription {
    let cells: Vec<_> = grid
        .cells()
        .map(|c| (c, f64::from(100 + 10 * (c.m + c.n))))
        .collect();
    Prescription::from_cells(grid, "kg/ha", 150.0, cells).expect("the demo prescription is valid")
}

/// Runs the demo and answers its report.
pub fn run_offline(seed: u64) -> anyhow::Result<String> {
    let grid = demo_grid();
    let implement = Implement::new(&demo_implement()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let prescription = demo_prescription(&grid);
    let runs =
        calibration::parse_runs_csv(PAPER_RUN_CSV, 25.0).map_err(|e| anyhow::anyhow!("{e}"))?;
    let paper = Calibration::new(CalibrationSpec {
        kind: CalibrationKind::Calibration,
        pole_spacing_m: 25.0,
        sensors: calibration::sensor_names(&runs),
        coefficients: Default::default(),
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?
    .report(&runs)
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let corrections: Vec<Correction> = implement
        .sensors()
        .iter()
        .map(|s| {
            paper
                .sensors
                .get(&s.name)
                .and_then(|r| r.correction())
                .unwrap_or_default()
        })
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "wheelgrid demo: a simulated tractor on a 7 x 4-cell field (40 m x 18 m cells)"
    );
    for (s, c) in implement.sensors().iter().zip(&corrections) {
        let _ = writeln!(
            out,
            "  {} coefficient from the study's calibration run: {:.4} %",
            s.name,
            (1.0 - c.factor()) * 100.0
        );
    }
    let passes = 4 * 5;
    let drive = Drive {
        passes,
        pass_length_m: 279.0,
        seed,
        ..Drive::default()
    };
    let config = JobConfig {
        grid: grid.clone(),
        implement: implement.clone(),
        prescription: prescription.clone(),
        corrections,
        start_direction: Direction::Forward,
    };
    let mut job = Job::new(config);
    for step in Simulator::new(&implement, drive) {
        let input = match step.emitted {
            Emitted::Sample(counts) => Input::Sample(Sample {
                seq: step.seq,
                t_ms: step.t_ms,
                counts,
            }),
            Emitted::Key(key) => Input::Key(KeyPress {
                seq: Some(step.seq),
                t_ms: step.t_ms,
                key,
            }),
        };
        for event in job.feed(input) {
            if let Event::PassEnded { pass, distance_m } = event {
                let stays: Vec<_> = job.stays().iter().filter(|s| s.pass == pass).collect();
                let kg: f64 = stays.iter().map(|s| s.amount_kg).sum();
                let cells: Vec<String> = stays.iter().map(|s| format!("{}", s.m)).collect();
                let n = stays.first().map(|s| s.n).unwrap_or(0);
                let _ = writeln!(
                    out,
                    "  pass {pass:>2} {:<7} column {n}: cells {:<13} {distance_m:6.1} m corrected ({:5.1} m true), {kg:5.2} kg",
                    if pass % 2 == 0 { "forward" } else { "reverse" },
                    cells.join(","),
                    step.true_distance_m,
                );
            }
        }
    }
    job.finish();
    let state = job.state();
    let summary = prescription.summary();
    let _ = writeln!(
        out,
        "worked {:.3} ha of {:.3} ha, {:.1} kg applied ({:.1} kg prescribed for the whole field), {} stays recorded",
        state.area_ha,
        summary.area_ha,
        state.amount_kg,
        summary.total_product,
        job.stays().len()
    );
    if !state.warnings.is_empty() {
        let _ = writeln!(
            out,
            "warnings: {}",
            serde_json::to_string(&state.warnings).context("warnings")?
        );
    }
    Ok(out)
}
