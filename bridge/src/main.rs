//! `wheelgrid-bridge`: the program on the implement. See `--help` and docs/bridge.md.

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use wheelgrid_bridge::Bridge;
use wheelgrid_bridge::client::{ClientConfig, CommandSink, Dip, StdoutJson};
use wheelgrid_bridge::edge::ToEdge;
use wheelgrid_bridge::line::command_line;
use wheelgrid_bridge::source;
use wheelgrid_bridge::spool::Spool;
use wheelgrid_core::odometry::{Implement, ImplementSpec, MAX_SENSORS, SensorSpec};
use wheelgrid_core::simulate::{self, Drive, MeterDrive, MeterSpec, MeterSpecError, Simulator};
use wheelgrid_core::wire::{BridgeMessage, Command, PROTOCOL_EDGE};

/// The wheelgrid sensor bridge: streams wheel pulses and driver keys to the server,
/// buffering through network loss, and commands the rate controller from its own copy of
/// the job, whatever the link does.
///
/// Rate commands go to standard output as JSON lines, or for `serial` back to the serial
/// port as `C <applying> <rate> <flow_kg_min> <m> <n>` lines (and `<applying>:<rate>` a
/// section after them, for an implement with sections).
#[derive(Debug, Parser)]
#[command(name = "wheelgrid-bridge", version, about)]
struct Cli {
    /// The server, e.g. http://farm-pc:8080; or several servers of one fleet,
    /// comma-separated, tried in turn whenever a connection fails.
    #[arg(long, global = true, env = "WHEELGRID_SERVER")]
    server: Option<String>,
    /// The device token (POST /api/v1/devices shows it once). Prefer the environment
    /// variable, which does not show in process lists.
    #[arg(
        long,
        global = true,
        env = "WHEELGRID_DEVICE_TOKEN",
        hide_env_values = true
    )]
    token: Option<String>,
    /// Folder of the spool: messages not yet acked, kept across restarts. Without it the
    /// spool is in memory only.
    #[arg(long, global = true, env = "WHEELGRID_SPOOL")]
    spool: Option<PathBuf>,
    /// After the source ends, how long to wait for the server to ack the rest, seconds.
    #[arg(long, global = true, default_value_t = 60)]
    drain_timeout: u64,
    /// The longest wait between reconnection attempts, seconds.
    #[arg(long, global = true, default_value_t = 30)]
    max_backoff: u64,
    /// A PEM certificate (a farm's own CA, or the server's self-signed certificate) trusted
    /// for https:// servers besides the usual public roots.
    #[arg(long, global = true, env = "WHEELGRID_CA_CERT", value_name = "PEM")]
    ca_cert: Option<PathBuf>,
    /// Allow a plain http:// server on another machine: only for a cable or a network
    /// only the implement is on, since the token and readings then cross it in clear.
    #[arg(long, global = true, env = "WHEELGRID_TRUSTED_LINK",
          value_parser = clap::builder::BoolishValueParser::new())]
    trusted_link: bool,
    /// The bridge protocol: 2 runs the job on the implement (the rate never waits for
    /// the link), 1 takes every rate from the server over the link (docs/bridge.md).
    #[arg(long, global = true, default_value_t = PROTOCOL_EDGE,
          value_parser = clap::value_parser!(u32).range(1..=2))]
    protocol: u32,
    /// Write how long each sample took from being read to its command reaching the
    /// controller, in microseconds, one a line, to this file (for benchmarks).
    #[arg(long, global = true, value_name = "FILE")]
    latency_log: Option<PathBuf>,
    #[command(subcommand)]
    source: Source,
}

#[derive(Debug, Subcommand)]
enum Source {
    /// Simulate a tractor working a field: a slipping wheel with every sensor on it,
    /// pass_start and pass_end at the headlands, and with --poles a marker at every pole;
    /// with --meter a metering drive that follows the rate commands.
    Simulate(Box<SimulateArgs>),
    /// Send a file of frames (as `simulate --print` writes them), paced by their clocks.
    Replay {
        /// The file.
        file: PathBuf,
        /// Play this many times faster than real time (0: as fast as possible).
        #[arg(long, default_value_t = 1.0)]
        speedup: f64,
        /// Sensor names sent in hello.
        #[arg(long, default_value = "encoder,proximity", value_delimiter = ',')]
        sensors: Vec<String>,
    },
    /// Read the line protocol from standard input (see docs/bridge.md).
    Stdin {
        /// The sensors whose counts each S line holds, in order (a meter sensor is one
        /// more name).
        #[arg(long, default_value = "encoder,proximity", value_delimiter = ',')]
        sensors: Vec<String>,
    },
    /// Read the line protocol from a serial port and write rate commands back to it.
    Serial {
        /// The port, e.g. /dev/ttyUSB0.
        path: String,
        /// Baud rate.
        #[arg(long, default_value_t = 115_200)]
        baud: u32,
        /// The sensors whose counts each S line holds, in order (a meter sensor is one
        /// more name).
        #[arg(long, default_value = "encoder,proximity", value_delimiter = ',')]
        sensors: Vec<String>,
    },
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
    /// Press marker level with these reference marks (metres from the start edge, the
    /// first pass driving away from it), as a driver would on a field with marks.
    #[arg(long, value_name = "METRES", value_delimiter = ',')]
    marks: Vec<f64>,
    /// The driver's timing at a mark: each press lands within this many metres of it.
    #[arg(long, value_name = "METRES", default_value_t = 0.3)]
    mark_error: f64,
    /// The field's row length, where reverse passes start (the pass length when not
    /// given), for --marks on passes that end short of the far edge.
    #[arg(long, value_name = "METRES")]
    row_length: Option<f64>,
    /// Random seed: the same seed gives the same tractor.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Drive this many times faster than real time (0: as fast as the server takes it).
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Write the frames as JSON lines to standard output instead of sending them.
    #[arg(long)]
    print: bool,
    /// Drive through a dead spot: the link goes silent for this many seconds (of the
    /// drive's clock), open connections stalling and new ones failing, while the rates
    /// go on.
    #[arg(long, value_name = "SECONDS")]
    link_dip: Option<f64>,
    /// When the dead spot begins, seconds into the drive.
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    link_dip_at: f64,
    /// The boot epoch named in hello with --print.
    #[arg(long, default_value = "sim")]
    boot: String,
    /// Simulate a metering drive with a meter sensor of this name: the drive follows the
    /// rate commands the controller gets and its meter's count goes into every sample
    /// (and the name into hello). No meter without it.
    #[arg(long, value_name = "NAME")]
    meter: Option<String>,
    /// The product one meter pulse truly stands for, kg (what a perfect catch test finds).
    #[arg(long, value_name = "KG", default_value_t = 0.01, requires = "meter")]
    meter_kg_per_pulse: f64,
    /// The drive's dead time from a command to its flow starting to change, seconds of
    /// the drive's clock.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 1.5,
        requires = "meter"
    )]
    meter_delay: f64,
    /// The drive's first-order lag after the dead time (its time constant), seconds of the
    /// drive's clock: a step is half way at delay + lag ln 2.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 0.8,
        requires = "meter"
    )]
    meter_lag: f64,
    /// How far the delivered flow wanders from the command, as a fraction (its standard
    /// deviation, drifting over about a second).
    #[arg(
        long,
        value_name = "FRACTION",
        default_value_t = 0.02,
        requires = "meter"
    )]
    meter_noise: f64,
    /// The product in the hopper, kg: once that much has gone out the meter stops, as on
    /// an empty hopper. Without it the hopper never empties.
    #[arg(long, value_name = "KG", requires = "meter")]
    hopper_kg: Option<f64>,
}

impl SimulateArgs {
    fn implement(&self) -> anyhow::Result<Implement> {
        let mut sensors = Vec::new();
        for s in &self.sensors {
            let (name, p) = s
                .split_once(':')
                .with_context(|| format!("--sensors: '{s}' is not NAME:PULSES_PER_REV"))?;
            let pulses_per_rev = p
                .parse()
                .with_context(|| format!("--sensors: '{p}' is not a whole number"))?;
            sensors.push(SensorSpec::wheel(name, pulses_per_rev));
        }
        let primary_sensor = sensors.first().map(|s| s.name.clone()).unwrap_or_default();
        let wheel_sensors = sensors.len();
        if let Some(name) = &self.meter {
            if sensors.iter().any(|s| &s.name == name) {
                bail!("--meter: '{name}' is one of --sensors already");
            }
            sensors.push(SensorSpec::meter(name));
        }
        // The working width changes nothing a bridge sends; any valid one will do.
        let spec = ImplementSpec {
            metering_delay_s: 0.0,
            sections: Vec::new(),
            working_width_m: 1.0,
            wheel_diameter_m: self.wheel_diameter,
            sensors,
            primary_sensor,
        };
        Implement::new(&spec).map_err(|e| {
            // A problem with the meter's name is one with --meter, not with the sensors.
            let meter = format!("sensors[{wheel_sensors}]");
            match e.0.iter().find(|p| p.field.starts_with(&meter)) {
                Some(p) => anyhow::anyhow!("--meter: {}", p.message),
                None => anyhow::anyhow!("{e}"),
            }
        })
    }

    /// The simulated metering drive, when `--meter` asks for one, and the controller's
    /// `sink` with the drive listening in on it: the drive hears every command the
    /// controller gets.
    fn sim_meter(
        &self,
        sink: Box<dyn CommandSink>,
    ) -> anyhow::Result<(Box<dyn CommandSink>, Option<source::SimMeter>)> {
        let (Some(name), Some(drive)) = (self.meter.clone(), self.meter_drive()?) else {
            return Ok((sink, None));
        };
        let (tap, commands) = source::MeterTap::new(sink);
        let meter = source::SimMeter {
            name,
            drive,
            commands,
        };
        Ok((Box::new(tap), Some(meter)))
    }

    /// The simulated metering drive, when `--meter` asks for one.
    fn meter_drive(&self) -> anyhow::Result<Option<MeterDrive>> {
        if self.meter.is_none() {
            return Ok(None);
        }
        let spec = MeterSpec {
            kg_per_pulse: self.meter_kg_per_pulse,
            delay_s: self.meter_delay,
            lag_s: self.meter_lag,
            noise: self.meter_noise,
            hopper_kg: self.hopper_kg,
            seed: self.seed,
        };
        MeterDrive::new(spec).map(Some).map_err(|e| {
            let flag = match e {
                MeterSpecError::KgPerPulse(_) => "--meter-kg-per-pulse",
                MeterSpecError::Delay(_) => "--meter-delay",
                MeterSpecError::Lag(_) => "--meter-lag",
                MeterSpecError::Noise(_) => "--meter-noise",
                MeterSpecError::Hopper(_) => "--hopper-kg",
            };
            anyhow::anyhow!("{flag}: {e}")
        })
    }

    fn drive(&self) -> anyhow::Result<Drive> {
        if !(1..=100).contains(&self.period_ms) {
            bail!("--period-ms must be between 1 and 100");
        }
        for (flag, value) in [("--pass-length", self.pass_length), ("--speed", self.speed)] {
            if !(value.is_finite() && value > 0.0) {
                bail!("{flag} must be greater than 0");
            }
        }
        if !(self.turn.is_finite() && self.turn >= 0.0) {
            bail!("--turn must be 0 or more");
        }
        if !(self.slip.abs() < 0.5 && self.slip_variation.abs() < 0.1) {
            bail!("--slip must be within ±0.5 and --slip-variation within ±0.1");
        }
        if self.poles.is_some_and(|b| !(b.is_finite() && b > 0.0)) {
            bail!("--poles must be greater than 0");
        }
        if !(self.speedup.is_finite() && self.speedup >= 0.0) {
            bail!("--speedup must be 0 or more");
        }
        for (flag, value) in [
            ("--link-dip", self.link_dip.unwrap_or(0.0)),
            ("--link-dip-at", self.link_dip_at),
        ] {
            if !(value.is_finite() && (0.0..=86_400.0).contains(&value)) {
                bail!("{flag} must be between 0 and 86400 seconds");
            }
        }
        if let Some(bad) = self.marks.iter().find(|m| !(m.is_finite() && **m > 0.0)) {
            bail!("--marks must be distances greater than 0, got {bad}");
        }
        if !(self.mark_error.is_finite() && self.mark_error >= 0.0) {
            bail!("--mark-error must be 0 or more");
        }
        if self
            .row_length
            .is_some_and(|r| !(r.is_finite() && r >= self.pass_length))
        {
            bail!("--row-length must be at least --pass-length");
        }
        Ok(Drive {
            passes: self.passes,
            pass_length_m: self.pass_length,
            turn_m: self.turn,
            speed_m_s: self.speed,
            slip: self.slip,
            slip_variation: self.slip_variation,
            sample_period_ms: self.period_ms,
            pole_spacing_m: self.poles,
            marks_m: self.marks.clone(),
            mark_error_m: self.mark_error,
            row_length_m: self.row_length,
            start_counts: [0; MAX_SENSORS],
            seed: self.seed,
            ..Drive::default()
        })
    }
}

/// Writes commands back to a serial port as `C` lines.
struct SerialSink(Box<dyn serialport::SerialPort>);

impl CommandSink for SerialSink {
    fn command(&mut self, command: &Command) {
        let line = format!("{}\n", command_line(command));
        if let Err(e) = self.0.write_all(line.as_bytes()) {
            tracing::warn!("writing a command to the serial port: {e}");
        }
    }
}

fn print_frames(args: &SimulateArgs) -> anyhow::Result<()> {
    let implement = args.implement()?;
    let drive = args.drive()?;
    // No controller is commanded here, so a meter never turns: its count stays 0.
    let mut meter = args.meter.clone().zip(args.meter_drive()?);
    let mut out = BufWriter::new(std::io::stdout().lock());
    writeln!(out, "{}", simulate::hello(&implement, &args.boot).to_json())?;
    for step in Simulator::new(&implement, drive) {
        let mut frame = step.to_frame(&implement);
        if let (BridgeMessage::Sample(sample), Some((name, drive))) = (&mut frame, &mut meter) {
            sample
                .counts
                .insert(name.clone(), drive.advance(step.t_ms).0);
        }
        writeln!(out, "{}", frame.to_json())?;
    }
    out.flush()?;
    Ok(())
}

/// The dead spot of `--link-dip`, in the bridge's own time.
fn dip_of(args: &SimulateArgs) -> Option<Dip> {
    let length = args.link_dip?;
    let scale = if args.speedup > 0.0 {
        args.speedup
    } else {
        1.0
    };
    Some(Dip {
        at: Duration::from_secs_f64(args.link_dip_at / scale),
        length: Duration::from_secs_f64(length / scale),
    })
}

async fn stream(cli: Cli) -> anyhow::Result<()> {
    let server = cli
        .server
        .clone()
        .context("give --server URL (or WHEELGRID_SERVER)")?;
    let token = cli
        .token
        .clone()
        .context("give the device token: WHEELGRID_DEVICE_TOKEN or --token")?;
    let mut spool = match &cli.spool {
        Some(dir) => {
            Spool::open(dir).with_context(|| format!("opening the spool in {}", dir.display()))?
        }
        None => Spool::in_memory(),
    };
    let (tx, rx) = wheelgrid_bridge::edge::inlet();
    let mut sink: Box<dyn CommandSink> = Box::new(StdoutJson);
    let mut dip = None;
    // A simulated or replayed tractor waits at the headland until its bridge knows its
    // job; a real counter is read as it comes.
    let (known, waits) = tokio::sync::watch::channel(false);
    let sensors = match cli.source {
        Source::Simulate(ref args) => {
            let implement = args.implement()?;
            let drive = args.drive()?;
            dip = dip_of(args);
            let (tapped, meter) = args.sim_meter(sink)?;
            sink = tapped;
            // The simulated counters start from 0: a new boot epoch.
            spool.new_boot()?;
            let speedup = args.speedup;
            let names = implement.sensors().iter().map(|s| s.name.clone()).collect();
            let tx = tx.clone();
            let waits = waits.clone();
            tokio::spawn(async move {
                source::wait_for_job(Some(waits)).await;
                let run = source::simulate_metered(implement, drive, speedup, tx.clone(), meter);
                if let Err(e) = run.await {
                    tracing::error!("simulator: {e:#}");
                }
                let _ = tx.send(ToEdge::SourceEnded);
            });
            names
        }
        Source::Replay {
            ref file,
            speedup,
            ref sensors,
        } => {
            let text = std::fs::read_to_string(file)
                .with_context(|| format!("reading {}", file.display()))?;
            spool.new_boot()?;
            let tx = tx.clone();
            let waits = waits.clone();
            tokio::spawn(async move {
                source::wait_for_job(Some(waits)).await;
                if let Err(e) = source::replay(text, speedup, tx.clone()).await {
                    tracing::error!("replay: {e:#}");
                }
                let _ = tx.send(ToEdge::SourceEnded);
            });
            sensors.clone()
        }
        Source::Stdin { ref sensors } => {
            let stdin = std::io::BufReader::new(std::io::stdin());
            spawn_lines("stdin", stdin, source::sensor_names(sensors), tx.clone())?
        }
        Source::Serial {
            ref path,
            baud,
            ref sensors,
        } => {
            let port = serialport::new(path, baud)
                .timeout(Duration::from_secs(3600))
                .open()
                .with_context(|| format!("opening {path}"))?;
            let reader = port.try_clone().context("sharing the serial port")?;
            sink = Box::new(SerialSink(port));
            let reader = std::io::BufReader::new(reader);
            spawn_lines(
                "serial port",
                reader,
                source::sensor_names(sensors),
                tx.clone(),
            )?
        }
    };
    let config = ClientConfig {
        server,
        token,
        sensors,
        drain_timeout: Duration::from_secs(cli.drain_timeout),
        max_backoff: Duration::from_secs(cli.max_backoff.max(1)),
        trusted_link: cli.trusted_link,
        tls: wheelgrid_bridge::link::tls_config(cli.ca_cert.as_deref())?,
        protocol: cli.protocol,
        dip,
    };
    wheelgrid_bridge::run(Bridge {
        config,
        spool,
        dir: cli.spool.clone(),
        sink,
        latency_log: cli.latency_log.clone(),
        to_edge: tx,
        events: rx,
        known: Some(known),
    })
    .await
}

/// Starts the line-protocol reader of `input` (named `what` in errors) on a thread of
/// its own; answers the sensor names for hello.
fn spawn_lines(
    what: &'static str,
    input: impl std::io::BufRead + Send + 'static,
    sensors: Vec<String>,
    out: source::Out,
) -> anyhow::Result<Vec<String>> {
    let names = sensors.clone();
    std::thread::Builder::new()
        .name("counter".into())
        .spawn(move || {
            if let Err(e) = source::read_lines(input, sensors, &out) {
                tracing::error!("{what}: {e}");
            }
            let _ = out.send(ToEdge::SourceEnded);
        })
        .context("starting the counter's reader")?;
    Ok(names)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("WHEELGRID_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let result = match &cli.source {
        Source::Simulate(args) if args.print => print_frames(args),
        _ => tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .map_err(anyhow::Error::from)
            .and_then(|rt| rt.block_on(stream(cli))),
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
