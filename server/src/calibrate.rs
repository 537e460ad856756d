//! `wheelgrid calibrate`: a hand-logged pole run in, the study's tables out.

use crate::cli::CalibrateArgs;
use anyhow::{Context, bail};
use std::fmt::Write as _;
use std::io::Read as _;
use wheelgrid_core::calibration::{
    self, Calibration, CalibrationKind, CalibrationReport, CalibrationSpec, CapacityQuery,
    CapacityReport,
};

/// Reads the file, computes, and prints to stdout.
pub(crate) fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let text = if args.file.as_os_str() == "-" {
        let mut text = String::new();
        std::io::stdin()
            .read_to_string(&mut text)
            .context("reading standard input")?;
        text
    } else {
        std::fs::read_to_string(&args.file)
            .with_context(|| format!("reading {}", args.file.display()))?
    };
    let name = args.file.display().to_string();
    print!("{}", render(&name, &text, args)?);
    Ok(())
}

/// The whole output for one file, as text or JSON.
pub(crate) fn render(name: &str, text: &str, args: &CalibrateArgs) -> anyhow::Result<String> {
    let runs = calibration::parse_runs_csv(text, args.spacing)
        .map_err(|bad| anyhow::anyhow!("{name}:\n{bad}"))?;
    let calibration = Calibration::new(CalibrationSpec {
        kind: CalibrationKind::Calibration,
        pole_spacing_m: args.spacing,
        sensors: calibration::sensor_names(&runs),
        coefficients: Default::default(),
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let report = calibration
        .report(&runs)
        .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    let query = CapacityQuery {
        cell_length_m: args.cell_length,
        tolerance: args.tolerance,
        statistic: args.statistic.into(),
        coefficient: None,
    };
    let corrected = calibration
        .capacity(&runs, &query)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let uncorrected = calibration
        .capacity(
            &runs,
            &CapacityQuery {
                coefficient: Some(0.0),
                ..query
            },
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    if report.sensors.is_empty() {
        bail!("{name}: no sensor columns");
    }
    if args.json {
        let json = serde_json::json!({
            "calibration": report,
            "capacity": corrected,
            "capacity_uncorrected": uncorrected,
        });
        return Ok(format!("{}\n", serde_json::to_string_pretty(&json)?));
    }
    Ok(tables(name, &report, &corrected, &uncorrected))
}

fn tables(
    name: &str,
    report: &CalibrationReport,
    corrected: &CapacityReport,
    uncorrected: &CapacityReport,
) -> String {
    let mut out = String::new();
    let runs = if report.runs == 1 {
        "1 run".to_string()
    } else {
        format!("{} runs", report.runs)
    };
    let _ = writeln!(
        out,
        "{name}: {runs}, poles every {} m",
        report.pole_spacing_m
    );
    for (sensor, s) in &report.sensors {
        let _ = writeln!(out, "\n{sensor}");
        let _ = writeln!(
            out,
            "  {:>4}  {:>9}  {:>9}  {:>8}  {:>13}  {:>9}  {:>9}",
            "pole", "true (m)", "raw (m)", "u_i (%)", "corrected (m)", "error (m)", "worst (m)"
        );
        for p in &s.poles {
            let _ = writeln!(
                out,
                "  {:>4}  {:>9.2}  {:>9.2}  {:>8.4}  {:>13.3}  {:>9.3}  {:>9.3}",
                p.pole,
                p.true_m,
                p.raw_m,
                p.relative_error * 100.0,
                p.corrected_m,
                p.error_mean_m,
                p.error_max_m
            );
        }
        match (s.coefficient, s.least_squares_scale) {
            (Some(u), Some(k)) => {
                let _ = writeln!(
                    out,
                    "  u = {:.4} %   least-squares scale k = {k:.6}",
                    u * 100.0
                );
            }
            (Some(u), None) => {
                let _ = writeln!(out, "  u = {:.4} %", u * 100.0);
            }
            _ => {}
        }
        for w in &s.warnings {
            let _ = writeln!(out, "  warning: {}", w.message);
        }
    }
    let allowed = corrected.tolerance * corrected.cell_length_m;
    let _ = writeln!(
        out,
        "\nsupported row length ({} m cells, {} % tolerance: {allowed:.2} m allowed, {} error over runs)",
        corrected.cell_length_m,
        corrected.tolerance * 100.0,
        match corrected.statistic {
            calibration::Statistic::Mean => "mean",
            calibration::Statistic::Max => "worst",
        }
    );
    let _ = writeln!(
        out,
        "  {:<12} {:>10} {:>12}",
        "sensor", "corrected", "uncorrected"
    );
    for (sensor, c) in &corrected.sensors {
        let last_pole = c.errors.last().map(|e| e.true_m);
        let u = uncorrected
            .sensors
            .get(sensor)
            .map(|u| u.max_row_length_m)
            .unwrap_or(0.0);
        let mark = |len: f64| {
            if Some(len) == last_pole {
                format!("{len} m+")
            } else {
                format!("{len} m")
            }
        };
        let _ = writeln!(
            out,
            "  {:<12} {:>10} {:>12}",
            sensor,
            mark(c.max_row_length_m),
            mark(u)
        );
    }
    out.push_str(
        "  (+: every pole of the run is within tolerance; a longer run may support more)\n",
    );
    out
}
