//! The `wheelgrid` command line: its subcommands and their flags.

use crate::calibrate;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use wheelgrid_core::calibration::Statistic;

/// Variable-rate fertilizing without GPS: wheel pulses to grid cell to rate.
#[derive(Debug, Parser)]
#[command(name = "wheelgrid", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Compute the correction coefficient of a hand-logged run past marker poles.
    ///
    /// FILE is a CSV with a header line: a `pole` (number) or `true_m` (metres) column, an
    /// optional `run` column when the file holds several runs, and one `<sensor>_m` column
    /// of raw distance per sensor. Prints, per sensor, each pole's true and raw distance,
    /// relative error u_i, corrected distance and remaining error; the coefficient u; the
    /// least-squares scale; and the longest row the calibration supports.
    Calibrate(CalibrateArgs),
    /// Run the demo: a simulated tractor with slipping wheel works a demo field, corrected
    /// by the study's calibration, through the same job state machine the server runs.
    Demo {
        /// Random seed of the simulated tractor.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// Flags of `wheelgrid calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The CSV file of pole readings (`-` for standard input).
    pub file: PathBuf,
    /// Distance between neighbouring poles, metres.
    #[arg(long, value_name = "METRES")]
    pub spacing: f64,
    /// Cell length l1 for the supported row length, metres.
    #[arg(long, value_name = "METRES", default_value_t = 40.0)]
    pub cell_length: f64,
    /// Largest positioning error allowed, as a fraction of a cell (0.06 for 6 %).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.06)]
    pub tolerance: f64,
    /// Judge each pole by the mean or the worst error over runs.
    #[arg(long, value_enum, default_value_t = StatisticArg::Mean)]
    pub statistic: StatisticArg,
    /// Print the results as JSON (the API's shapes) instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// `--statistic` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StatisticArg {
    /// The mean error over runs.
    Mean,
    /// The worst error over runs.
    Max,
}

impl From<StatisticArg> for Statistic {
    fn from(s: StatisticArg) -> Statistic {
        match s {
            StatisticArg::Mean => Statistic::Mean,
            StatisticArg::Max => Statistic::Max,
        }
    }
}

/// Runs a parsed command line; errors are printed to stderr and give exit code 1.
pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Demo { seed } => crate::demo::run_offline(seed).map(|report| print!("{report}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wheelgrid: {e:#}");
            ExitCode::FAILURE
        }
    }
}
