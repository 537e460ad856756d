//! `wheelgrid-bridge`: the program on the implement that streams wheel pulses and keys.
//!
//! This first version has the slip-aware simulator as its source and writes the bridge
//! protocol's frames as JSON lines to standard output, one frame a line, exactly as it
//! will send them to a server: a log to inspect, to test a server with, or to replay.

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use std::io::{BufWriter, Write};
use std::process::ExitCode;
use wheelgrid_core::odometry::{Implement, ImplementSpec, MAX_SENSORS, SensorSpec};
use wheelgrid_core::simulate::{self, Drive, Simulator};

/// The wheelgrid sensor bridge.
#[derive(Debug, Parser)]
#[command(name = "wheelgrid-bridge", version, about)]
struct Cli {
    #[command(subcommand)]
    source: Source,
}

#[derive(Debug, Subcommand)]
enum Source {
    /// Simulate a tractor working a field and print its frames as JSON lines.
    ///
    /// The wheel slips by --slip on average, drifting by --slip-variation; every sensor
    /// on the wheel counts its own pulses. pass_start and pass_end are pressed at the
    /// headlands, and with --poles a marker at every pole along each pass.
    Simulate(SimulateArgs),
}

#[derive(Debug, clap::Args)]
struct SimulateArgs {
    /// Sensors on the wheel as NAME:PULSES_PER_REV, comma-separated.
    #[arg(
        long,
        default_value = "encoder:360,proximity:30",
        value_delimiter = ','
    )]
    sensors: Vec<String>,
    /// Wheel diameter, metres.
    #[arg(long, default_value_t = 0.62)]
    wheel_diameter: f64,
    /// Number of passes.
    #[arg(long, default_value_t = 2)]
    passes: u32,
    /// Ground length of each pass, metres.
    #[arg(long, default_value_t = 280.0)]
    pass_length: f64,
    /// Ground distance of each headland turn, metres.
    #[arg(long, default_value_t = 12.0)]
    turn: f64,
    /// Mean speed, m/s.
    #[arg(long, default_value_t = 2.5)]
    speed: f64,
    /// Mean slip as a fraction: the wheel rolls 1 + slip metres per metre of ground.
    #[arg(long, default_value_t = 0.038)]
    slip: f64,
    /// How far the slip drifts from its mean, as a fraction.
    #[arg(long, default_value_t = 0.003)]
    slip_variation: f64,
    /// Sample period, milliseconds (at most 100: bridges sample at 10 Hz or faster).
    #[arg(long, default_value_t = 100)]
    period_ms: u64,
    /// Press marker at poles this many metres apart along each pass.
    #[arg(long, value_name = "METRES")]
    poles: Option<f64>,
    /// Random seed: the same seed gives the same tractor.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The boot epoch name sent in hello.
    #[arg(long, default_value = "sim")]
    boot: String,
}

fn implement(args: &SimulateArgs) -> anyhow::Result<Implement> {
    let mut sensors = Vec::new();
    for s in &args.sensors {
        let (name, p) = s
            .split_once(':')
            .with_context(|| format!("--sensors: '{s}' is not NAME:PULSES_PER_REV"))?;
        let pulses_per_rev = p
            .parse()
            .with_context(|| format!("--sensors: '{p}' is not a whole number"))?;
        sensors.push(SensorSpec {
            name: name.to_string(),
            pulses_per_rev,
        });
    }
    let primary_sensor = sensors.first().map(|s| s.name.clone()).unwrap_or_default();
    // The working width does not change what a bridge sends; any valid one will do.
    let spec = ImplementSpec {
        working_width_m: 1.0,
        wheel_diameter_m: args.wheel_diameter,
        sensors,
        primary_sensor,
    };
    Implement::new(&spec).map_err(|e| anyhow::anyhow!("{e}"))
}

fn simulate(args: &SimulateArgs) -> anyhow::Result<()> {
    let implement = implement(args)?;
    if !(1..=100).contains(&args.period_ms) {
        bail!("--period-ms must be between 1 and 100");
    }
    for (flag, value) in [("--pass-length", args.pass_length), ("--speed", args.speed)] {
        if !(value.is_finite() && value > 0.0) {
            bail!("{flag} must be greater than 0");
        }
    }
    if !(args.turn.is_finite() && args.turn >= 0.0) {
        bail!("--turn must be 0 or more");
    }
    if !(args.slip.abs() < 0.5 && args.slip_variation.abs() < 0.1) {
        bail!("--slip must be within ±0.5 and --slip-variation within ±0.1");
    }
    if args.poles.is_some_and(|b| !(b.is_finite() && b > 0.0)) {
        bail!("--poles must be greater than 0");
    }
    let drive = Drive {
        passes: args.passes,
        pass_length_m: args.pass_length,
        turn_m: args.turn,
        speed_m_s: args.speed,
        slip: args.slip,
        slip_variation: args.slip_variation,
        sample_period_ms: args.period_ms,
        pole_spacing_m: args.poles,
        start_counts: [0; MAX_SENSORS],
        seed: args.seed,
        ..Drive::default()
    };
    let mut out = BufWriter::new(std::io::stdout().lock());
    writeln!(out, "{}", simulate::hello(&implement, &args.boot).to_json())?;
    for step in Simulator::new(&implement, drive) {
        writeln!(out, "{}", step.to_frame(&implement).to_json())?;
    }
    out.flush()?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.source {
        Source::Simulate(args) => simulate(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`| head`) is the reader's choice, not a failure.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("wheelgrid-bridge: {e:#}");
            ExitCode::FAILURE
        }
    }
}
