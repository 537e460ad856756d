//! A job: the state machine that turns a bridge's samples and the driver's keys into the
//! current cell, the target rate and the as-applied record.
//!
//! A [`Job`] is fed [`Input`]s in log order and answers the [`Event`]s each one caused.
//! It owns no clock and does no I/O, so the same inputs always give the same state and the
//! same record: the server keeps only the log and recomputes a job from it after a
//! restart, or with another correction when the operator asks.
//!
//! The phases follow docs/method.md section 3. A job starts [`Phase::Waiting`] at the
//! headland, not applying. `pass_start` begins a pass (distance from 0, applying);
//! `pause` and `resume` stop and restart application within it while distance keeps
//! counting; `pass_end` closes the pass, flips the direction and starts the turn, whose
//! distance counts towards no pass. A key that makes no sense in the current phase is
//! ignored with a warning rather than guessed at: a forgotten `pass_end` must not silently
//! renumber the passes.
//!
//! A job fails closed on a rate it must not meter (docs/api.md: no command ever carries a
//! non-finite number, and no rate above the ceiling is commanded). When the implement
//! enters a cell whose prescribed rate is not finite or is above [`JobConfig::max_rate`],
//! the job does not apply there: the target rate goes to 0, the state says not applying,
//! nothing of that stretch enters the as-applied record, and the standing warning
//! [`Warning::RateRefused`] is raised, once per entering of such a cell (the samples
//! inside it raise nothing more; pausing and resuming there enters it again). The cell is
//! still tracked as the current one, so its far boundary is found and the next cell is
//! entered as usual. The warning clears on entering a cell with a good rate, on leaving
//! the field (the outside warning takes over) and at `pass_end`. A prescription checked
//! under the same ceiling never has such a cell; the job checks again because its
//! ceiling and the one a stored prescription was checked under may differ.
//!
//! For the same reason [`Job::state`] never carries a non-finite number: should a
//! distance, the speed, the flow, the area or the amount ever not be finite (an unusable
//! correction, or totals overflowing under a ceiling of `f64::INFINITY`), it is stated as
//! 0 and the job as not applying, so the command built from the state stops the
//! controller. A distance that is not finite locates no cell, so no cell is entered until
//! it is finite again; and a stay that would carry a non-finite figure is left out of the
//! record, as a refused stretch is.
//!
//! The record is what the rate controller had, not only what the job commanded. Each
//! input can come with what the controller got as a result of it ([`Control`]): the
//! job's own command (the job runs on the implement, or the command reached it in time),
//! nothing new (a protocol-1 bridge's backlog), or what a protocol-2 bridge reports it
//! commanded. Where the controller had another rate than the job commands, the record
//! says the controller's, with [`Stay::commanded`] false; where it was not metering,
//! nothing. A bridge's report that differs from the job's own command is a bug, warned
//! as [`Warning::CommandDiverged`].
//!
//! The parts: `machine` is the state machine proper, `timeline` wraps it as [`Job`] with
//! the recent past a late key is placed back into (docs/method.md section 10),
//! [`control`] the command and what the controller got, [`setup`] what a job is computed
//! with as it is stored and sent, and [`recorded`] a job's inputs in the compact form a
//! bridge is sent them in.

pub mod control;
mod machine;
pub mod recorded;
pub mod setup;
mod timeline;

pub use control::{Commanded, Control, command_of, stop_command};
pub use setup::JobSetup;
pub use timeline::{CHECKPOINT_EVERY_MS, HISTORY_MS, Job};

use crate::correction::Correction;
use crate::grid::FieldGrid;
use crate::odometry::{Implement, SensorCounts, SensorId};
use crate::prescription::Prescription;
use crate::units::{CellIndex, Direction, Key};
use serde::{Serialize, Serializer};
use std::sync::Arc;

/// The sensor cross-check compares the last this-many metres of the primary sensor.
pub const DISAGREEMENT_WINDOW_M: f64 = 20.0;
/// Over the window, a relative difference above this raises the disagreement warning.
pub const DISAGREEMENT_RAISE: f64 = 0.02;
/// The warning clears when the difference falls back to this; the gap between the two
/// keeps a difference hovering at 2 % from raising and clearing on every sample.
pub const DISAGREEMENT_CLEAR: f64 = 0.015;
/// Speed is measured over at least this much of the bridge's clock.
pub const SPEED_WINDOW_MS: u64 = 1_000;
/// `command_diverged` is raised at most once in this much of the bridge's clock.
pub const DIVERGED_EVERY_MS: u64 = 60_000;

/// Checkpoints of the cross-check are kept this far apart along the primary's distance,
/// so the window holds a few dozen of them whatever the sample rate.
const CHECKPOINT_SPACING_M: f64 = 0.5;

/// One sample of a bridge, converted from the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// The bridge's sequence number within its boot.
    pub seq: u64,
    /// The bridge's clock, ms since boot.
    pub t_ms: u64,
    /// Cumulative counts per sensor of the implement.
    pub counts: SensorCounts,
}

/// One key press, from the bridge's keypad (with its `seq`) or from a page or the API.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyPress {
    /// The bridge's sequence number, when the key came from the bridge.
    pub seq: Option<u64>,
    /// The bridge's clock when the key was pressed (for office keys, the latest known).
    pub t_ms: u64,
    /// Which key.
    pub key: Key,
}

/// What a job is fed, in log order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// The bridge began a new counter epoch: its counts and `seq` restart.
    Boot,
    /// Counts at one moment.
    Sample(Sample),
    /// A key press.
    Key(KeyPress),
}

/// Where the job is in its work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// At the headland before the first pass.
    Waiting,
    /// In a pass, applying.
    Applying,
    /// In a pass, not applying; distance keeps counting.
    Paused,
    /// Between `pass_end` and the next `pass_start`.
    Turning,
    /// Finished: inputs are no longer read.
    Finished,
}

/// The job's fixed inputs: where, with what, and how distance is corrected.
#[derive(Debug, Clone)]
pub struct JobConfig {
    /// The field's grid.
    pub grid: FieldGrid,
    /// The implement and its sensors.
    pub implement: Implement,
    /// The rate for every cell; shared, not copied (a 4,000,000-cell field's rates are
    /// 32 MB).
    pub prescription: Arc<Prescription>,
    /// The correction of each sensor, by [`SensorId`]; a sensor without one is uncorrected.
    pub corrections: Vec<Correction>,
    /// The direction of the first pass.
    pub start_direction: Direction,
    /// The highest rate the job meters, per hectare in the prescription's unit: a cell
    /// whose rate is above it is not applied ([`Warning::RateRefused`]). The server passes
    /// its `WHEELGRID_MAX_RATE`, [`crate::limits::DEFAULT_MAX_RATE`] unless configured;
    /// `f64::INFINITY` refuses only non-finite rates, and a NaN refuses every rate.
    pub max_rate: f64,
    /// What the meter sensors' pulses are worth, and when the measured rate is off
    /// (docs/method.md section 12).
    pub metering: Metering,
    /// Reference marks and the pass check (docs/method.md section 7).
    pub accuracy: Accuracy,
}

/// The measured rate differs from the commanded one by more than this fraction (unless
/// the server's `WHEELGRID_OFF_RATE` says otherwise) ...
pub const DEFAULT_OFF_RATE: f64 = 0.10;
/// ... over more than this much travel, for the job to warn `off_rate`.
pub const OFF_RATE_MIN_M: f64 = 5.0;
/// `meter_stopped`: no meter pulse for this long while applying.
pub const METER_STOPPED_MS: u64 = 1_000;
/// The most cells one `off_rate` warning names.
pub const MAX_OFF_RATE_CELLS: usize = 64;
/// The most off-rate stretches the live state shows.
pub const OFF_RATES_SHOWN: usize = 50;
/// The most off-rate stretches a job keeps (the warning's count goes on).
pub const MAX_OFF_RATES: usize = 1_000;

/// What the meter sensors' pulses are worth (docs/method.md section 12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metering {
    /// Product per meter pulse, from the implement's catch tests, in the prescription's
    /// unit of product (kg, or litres for a liquid). `None`: the job has no measured
    /// figures, whether or not the implement has a meter.
    pub kg_per_pulse: Option<f64>,
    /// How far the measured rate may differ from the commanded one, a fraction.
    pub off_rate: f64,
}

impl Default for Metering {
    fn default() -> Metering {
        Metering {
            kg_per_pulse: None,
            off_rate: DEFAULT_OFF_RATE,
        }
    }
}

/// Why the measured rate was off the commanded one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum OffRateCause {
    /// No meter pulses for a second while applying: an empty hopper, a broken drive.
    MeterStopped,
    /// Within the metering system's response time after a rate change.
    MeterLag,
    /// Steadily below: a wrong catch test, a worn roller, bridging product.
    MeterLow,
    /// Steadily above.
    MeterHigh,
}

/// A stretch of a pass where the measured rate was off the commanded one.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct OffRate {
    /// The pass.
    pub pass: u32,
    /// The section whose meter it was, when the implement meters each.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub section: Option<u32>,
    /// Where it began, corrected metres into the pass.
    pub from_m: f64,
    /// Where it ended (so far, while it lasts).
    pub to_m: f64,
    /// The cells it crossed, `[m, n]`, in order (at most [`MAX_OFF_RATE_CELLS`]).
    pub cells: Vec<[u32; 2]>,
    /// Why, as far as can be told.
    pub cause: OffRateCause,
    /// The commanded rate over the stretch, per hectare.
    pub rate: f64,
    /// The measured rate over it.
    pub measured_rate: f64,
}

/// What a job knows of the field beyond its grid, to keep a long row in tolerance
/// (docs/method.md section 7). The default has no marks and no known residual:
/// the job then positions exactly as the study does, and only the pass check is added.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Accuracy {
    /// Known positions along the rows, metres from the start edge, ascending.
    pub marks_m: Vec<f64>,
    /// The row length the pass check compares a pass with; the grid's `Mmax l1` when
    /// `None`.
    pub row_length_m: Option<f64>,
    /// The calibration's residual error per metre (a fraction), which `uncertainty_m`
    /// grows by; 0 when unknown.
    pub residual_per_m: f64,
    /// Command each cell's rate at its boundary even when the implement meters with a
    /// delay: what a controller without look-ahead does, for comparison
    /// (docs/accuracy.md). Off by default: jobs look ahead.
    pub without_look_ahead: bool,
    /// Position with the marks alone, as docs/method.md section 7 has it: no row end as a
    /// mark and no slip profile, each segment's slip in force for the next, for comparison
    /// (docs/accuracy.md). Off by default: jobs learn the field's slip (section 13).
    pub without_profile: bool,
}

/// The most reference marks a field may carry.
pub const MAX_MARKS: usize = 1_000;
/// Neighbouring marks are at least this far apart.
pub const MIN_MARK_SPACING_M: f64 = 1.0;

impl Accuracy {
    /// Checks a field's marks and row length against its grid, naming each bad one
    /// (`marks_m[3]`, `row_length_m`).
    pub fn check(
        marks_m: &[f64],
        row_length_m: Option<f64>,
        grid_row_m: f64,
        cell_m: f64,
        c: &mut crate::validate::Checker,
    ) {
        use crate::validate::number;
        if let Some(row) = row_length_m
            && (!row.is_finite() || row <= grid_row_m - cell_m || row > grid_row_m)
        {
            c.problem(
                "row_length_m",
                format!(
                    "must be more than {} m and at most {} m (the last cell of the grid holds the row's end), got {}",
                    number(grid_row_m - cell_m),
                    number(grid_row_m),
                    number(row)
                ),
            );
            return;
        }
        let row = row_length_m.unwrap_or(grid_row_m);
        if marks_m.len() > MAX_MARKS {
            c.problem(
                "marks_m",
                format!("at most {MAX_MARKS} marks, got {}", marks_m.len()),
            );
            return;
        }
        let mut last: Option<f64> = None;
        for (i, &mark) in marks_m.iter().enumerate() {
            let field = format!("marks_m[{i}]");
            if !mark.is_finite() || mark <= 0.0 || mark >= row {
                c.problem(
                    field,
                    format!(
                        "must be inside the row, between 0 and {} m from the start edge, got {}",
                        number(row),
                        number(mark)
                    ),
                );
            } else if let Some(before) = last.filter(|&b| mark < b + MIN_MARK_SPACING_M) {
                c.problem(
                    field,
                    format!(
                        "must be at least {MIN_MARK_SPACING_M} m past the mark before it ({} m): list the marks in ascending order, each once",
                        number(before)
                    ),
                );
            } else {
                last = Some(mark);
            }
        }
    }
}

/// A marker press re-anchors when a mark is within this many metres, at least.
pub const CAPTURE_MIN_M: f64 = 10.0;
/// ... or within this fraction of the corrected distance since the last anchor.
pub const CAPTURE_FRACTION: f64 = 0.1;
/// A segment shorter than this re-anchors the position but keeps the coefficient in force.
pub const MIN_SEGMENT_M: f64 = 100.0;
/// A segment's coefficient is clamped to this size (docs/api.md's limit on coefficients).
pub const SEGMENT_COEFFICIENT_LIMIT: f64 = 0.5;
/// The pass check warns when a pass differs from the row by more than this fraction ...
pub const PASS_LENGTH_FRACTION: f64 = 0.02;
/// ... and by more than this many metres.
pub const PASS_LENGTH_MIN_M: f64 = 2.0;
/// The slip profile is kept in bins this long along the row, at least (docs/method.md
/// section 13) ...
pub const PROFILE_BIN_M: f64 = 10.0;
/// ... and in at most this many bins, however long the row.
pub const MAX_PROFILE_BINS: usize = 1_000;
/// The profile keeps what this many passes measured, the latest.
pub const PROFILE_PASSES: usize = 6;

/// The field's slip as the job has learned it, pass by pass (docs/method.md section 13):
/// the slip `u` it corrects `pass` with at each place along the row, from what the
/// passes before measured there.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct SlipProfile {
    /// The pass these figures correct: the current one, or the next while turning.
    pub pass: u32,
    /// Each bin's length along the row, metres; the last may be shorter (the row's end).
    pub bin_m: f64,
    /// The row's length, metres.
    pub row_length_m: f64,
    /// The slip `u` (a fraction: 0.038 for 3.8 %) in each bin, from the start edge;
    /// `null` where no earlier pass measured it (the correction in force applies there).
    pub slip: Vec<Option<f64>>,
    /// The passes it was learned from, oldest first.
    pub passes: Vec<u32>,
}

impl JobConfig {
    /// The row length the pass check uses.
    pub fn row_length_m(&self) -> f64 {
        self.accuracy
            .row_length_m
            .unwrap_or_else(|| self.grid.row_length_m())
    }

    /// The correction of one sensor.
    pub fn correction(&self, id: SensorId) -> Correction {
        self.corrections
            .get(id.index())
            .copied()
            .unwrap_or_default()
    }
}

/// Something the operator should know about.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "code", rename_all = "snake_case")]
pub enum Warning {
    /// The implement left the field; nothing is applied.
    OutsideField {
        /// The pass.
        pass: u32,
        /// `m` by the formula.
        m: i64,
        /// `n` by the formula.
        n: i64,
    },
    /// Messages between `after` and `next` never arrived; counts are cumulative, so no
    /// distance is lost, but keys in the gap are.
    SeqGap {
        /// The last `seq` seen.
        after: u64,
        /// The `seq` that arrived.
        next: u64,
    },
    /// A sensor's count implied an impossible speed; that reading was rejected.
    ImplausibleCount {
        /// The sensor.
        sensor: String,
        /// The sample.
        seq: u64,
        /// The speed it implied, m/s (`null` for infinite, and for a meter).
        #[serde(serialize_with = "finite_or_null")]
        #[cfg_attr(feature = "schema", schemars(with = "Option<f64>"))]
        speed_m_s: f64,
        /// For a meter sensor: the pulses a second it implied (`null` for infinite).
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            serialize_with = "some_finite_or_null"
        )]
        #[cfg_attr(feature = "schema", schemars(with = "Option<f64>"))]
        pulses_per_s: Option<f64>,
    },
    /// A sensor's distance differs from the primary's by more than 2 % over 20 m.
    SensorDisagreement {
        /// The sensor that disagrees with the primary.
        sensor: String,
        /// Its relative difference, `other / primary - 1`.
        #[serde(serialize_with = "finite_or_null")]
        #[cfg_attr(feature = "schema", schemars(with = "Option<f64>"))]
        difference: f64,
    },
    /// A key that does not fit the job's phase was ignored.
    KeyIgnored {
        /// The key.
        key: Key,
        /// Why.
        reason: String,
    },
    /// The implement entered a cell whose prescribed rate is not finite or is above the
    /// job's ceiling; nothing is applied in it.
    RateRefused {
        /// The pass.
        pass: u32,
        /// The cell along the rows.
        m: u32,
        /// The cell across the rows.
        n: u32,
        /// The prescribed rate that was refused (`null` when it is not finite).
        #[serde(serialize_with = "finite_or_null")]
        #[cfg_attr(feature = "schema", schemars(with = "Option<f64>"))]
        rate: f64,
    },
    /// A `marker` press in a pass found no mark within the capture window; it was
    /// ignored.
    MarkNotFound {
        /// The pass.
        pass: u32,
        /// The nearest mark, metres from the start edge.
        mark_m: f64,
        /// How far the job placed the implement from it, metres.
        distance_m: f64,
        /// Where the job placed the implement, metres from the start edge.
        at_m: f64,
    },
    /// The along-row uncertainty passed half a cell length (once per pass).
    PositionUncertain {
        /// The pass.
        pass: u32,
        /// The uncertainty, metres.
        uncertainty_m: f64,
    },
    /// A pass's corrected length differs from the row's by more than `max(2 %, 2 m)`: a
    /// slipping wheel, a wrong coefficient or a late key.
    PassLength {
        /// The pass.
        pass: u32,
        /// Its corrected length.
        distance_m: f64,
        /// The row's length.
        row_length_m: f64,
    },
    /// The measured rate differed from the commanded one by more than the job's
    /// off-rate fraction over more than [`OFF_RATE_MIN_M`] (for `meter_stopped`, as soon
    /// as the meter has been still for [`METER_STOPPED_MS`]; standing while it is).
    OffRate(OffRate),
    /// The bridge reports it commanded something other than this copy of the job
    /// computes for the same message: a bug, never a normal event. The record follows
    /// the bridge.
    CommandDiverged {
        /// The message.
        seq: u64,
        /// What the bridge commanded.
        bridge: Box<Commanded>,
        /// What this copy computes.
        server: Box<Commanded>,
    },
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Writes a finite number as itself and any other as `null`: JSON has no NaN or infinity,
/// and a serializer that wrote them as text would answer something no client can read.
fn finite_or_null<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    if value.is_finite() {
        serializer.serialize_f64(*value)
    } else {
        serializer.serialize_none()
    }
}

/// [`finite_or_null`] of an optional number that is there.
fn some_finite_or_null<S: Serializer>(
    value: &Option<f64>,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    finite_or_null(&value.unwrap_or(f64::NAN), serializer)
}

/// The code of a [`Warning`], as the API and the device log name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum WarningCode {
    /// [`Warning::OutsideField`].
    OutsideField,
    /// [`Warning::SeqGap`].
    SeqGap,
    /// [`Warning::ImplausibleCount`].
    ImplausibleCount,
    /// [`Warning::SensorDisagreement`].
    SensorDisagreement,
    /// [`Warning::KeyIgnored`].
    KeyIgnored,
    /// [`Warning::RateRefused`].
    RateRefused,
    /// [`Warning::MarkNotFound`].
    MarkNotFound,
    /// [`Warning::PositionUncertain`].
    PositionUncertain,
    /// [`Warning::PassLength`].
    PassLength,
    /// [`Warning::CommandDiverged`].
    CommandDiverged,
    /// [`Warning::OffRate`].
    OffRate,
}

impl WarningCode {
    /// The name the API and the device log's `warnings.code` give it.
    pub fn as_str(self) -> &'static str {
        match self {
            WarningCode::OutsideField => "outside_field",
            WarningCode::SeqGap => "seq_gap",
            WarningCode::ImplausibleCount => "implausible_count",
            WarningCode::SensorDisagreement => "sensor_disagreement",
            WarningCode::KeyIgnored => "key_ignored",
            WarningCode::RateRefused => "rate_refused",
            WarningCode::MarkNotFound => "mark_not_found",
            WarningCode::PositionUncertain => "position_uncertain",
            WarningCode::PassLength => "pass_length",
            WarningCode::CommandDiverged => "command_diverged",
            WarningCode::OffRate => "off_rate",
        }
    }
}

/// A code is its API name: `code == "seq_gap"`.
impl PartialEq<&str> for WarningCode {
    fn eq(&self, name: &&str) -> bool {
        self.as_str() == *name
    }
}

impl std::fmt::Display for WarningCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Warning {
    /// The warning's code.
    pub fn code(&self) -> WarningCode {
        match self {
            Warning::OutsideField { .. } => WarningCode::OutsideField,
            Warning::SeqGap { .. } => WarningCode::SeqGap,
            Warning::ImplausibleCount { .. } => WarningCode::ImplausibleCount,
            Warning::SensorDisagreement { .. } => WarningCode::SensorDisagreement,
            Warning::KeyIgnored { .. } => WarningCode::KeyIgnored,
            Warning::RateRefused { .. } => WarningCode::RateRefused,
            Warning::MarkNotFound { .. } => WarningCode::MarkNotFound,
            Warning::PositionUncertain { .. } => WarningCode::PositionUncertain,
            Warning::PassLength { .. } => WarningCode::PassLength,
            Warning::CommandDiverged { .. } => WarningCode::CommandDiverged,
            Warning::OffRate(_) => WarningCode::OffRate,
        }
    }
}

/// A warning of one code as the job state shows it: how often it happened, the latest
/// instance, and whether its condition still holds. A broken sensor on a ten-hour job
/// gives one entry with a large count, not a third of a million.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct WarningSummary {
    /// The code of [`WarningSummary::latest`].
    pub code: WarningCode,
    /// How many times it was raised.
    pub count: u64,
    /// Whether the condition holds now (outside the field, sensors disagreeing, in a cell
    /// whose rate was refused).
    pub active: bool,
    /// The latest instance.
    pub latest: Warning,
}

/// One stay in one cell while applying: the as-applied record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Stay {
    /// The pass.
    pub pass: u32,
    /// The cell along the rows.
    pub m: u32,
    /// The cell across the rows.
    pub n: u32,
    /// Corrected distance into the pass where the stay began.
    pub from_m: f64,
    /// Corrected distance into the pass where it ended.
    pub to_m: f64,
    /// Area worked: `(to_m - from_m) d / 10000`.
    pub area_ha: f64,
    /// The cell's prescribed rate.
    pub rate: f64,
    /// Product applied: `rate * area_ha`.
    pub amount_kg: f64,
    /// The section (0-based, left to right in the driving direction) when the implement
    /// has sections: the stay is then that section's, with its width's area and amount.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub section: Option<u32>,
    /// Whether `rate` is what the job commanded for this place. False where the rate
    /// controller had another: the rate it last received while none reached it (a
    /// protocol-1 bridge's backlog), or one that stood while a late key was placed back.
    /// `rate` and `amount_kg` are then the controller's, what was put down.
    pub commanded: bool,
    /// What the meter measured in the stay: its pulses while the implement was in it
    /// times the product per pulse (docs/method.md section 12). Absent, never 0, without
    /// a meter and a catch test.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_kg: Option<f64>,
    /// `measured_kg / area_ha` (absent with `measured_kg`, or where the stay has no area).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_rate: Option<f64>,
    /// Where the stay began, placed after the fact: once the pass met its next anchor (a
    /// mark, or the row's end), the segment's slip spread along it by the profile
    /// (docs/method.md section 13). Absent until then, and in a segment no anchor closed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placed_from_m: Option<f64>,
    /// Where it ended, placed after the fact (with `placed_from_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placed_to_m: Option<f64>,
}

impl Stay {
    /// Its extent along the pass as truly as the anchors allow: the placed one, or where
    /// the job had it where no anchor placed it.
    pub fn placed_m(&self) -> (f64, f64) {
        (
            self.placed_from_m.unwrap_or(self.from_m),
            self.placed_to_m.unwrap_or(self.to_m),
        )
    }
}

/// One section's part of the live state, and of the rate command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct SectionState {
    /// The cell under the section's centre along the rows, when inside the field.
    pub m: Option<u32>,
    /// The cell under the section's centre across the rows, when inside the field.
    pub n: Option<u32>,
    /// The section's target rate (0 when not applying).
    pub rate: f64,
    /// Whether the section should meter product now.
    pub applying: bool,
}

/// What one input changed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A pass began.
    PassStarted {
        /// Its number.
        pass: u32,
        /// Its direction.
        direction: Direction,
    },
    /// A pass ended at the headland.
    PassEnded {
        /// Its number.
        pass: u32,
        /// Its corrected length.
        distance_m: f64,
    },
    /// Application paused.
    Paused,
    /// Application resumed.
    Resumed,
    /// The implement entered a cell while applying.
    CellEntered {
        /// The cell.
        cell: CellIndex,
        /// Its rate.
        rate: f64,
    },
    /// A stay ended; it is now part of the as-applied record.
    StayClosed(Stay),
    /// The target rate sent to the controller changed.
    RateChanged {
        /// The new target rate (0 when not applying).
        rate: f64,
    },
    /// A key reached the job after the implement had moved on, and was placed where the
    /// implement was when it was pressed.
    KeyPlaced(LateKey),
    /// The driver pressed `marker`: raw distance of every sensor since the job began.
    Marker {
        /// Raw metres per sensor, in [`Implement::sensors`] order.
        raw_m: Vec<f64>,
    },
    /// A `marker` press in a pass re-anchored the job at a mark, or a `pass_end` at the
    /// row's end (docs/method.md section 13).
    Anchored {
        /// The pass.
        pass: u32,
        /// The mark, metres from the start edge (the row's end: its length, or 0 for a
        /// pass driven back to the start edge).
        mark_m: f64,
        /// The corrected distance into the pass before (where the job had placed the
        /// implement) and now (the mark's).
        from_m: f64,
        /// The mark's distance into the pass.
        to_m: f64,
        /// The coefficient the segment measured, in force from now.
        coefficient: f64,
    },
    /// A warning was raised.
    Warned(Warning),
    /// A standing warning's condition ended.
    Cleared {
        /// The code of the warning that cleared.
        code: WarningCode,
    },
    /// The job finished.
    Finished,
}

/// The job's live state, as the API and the rate command show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct JobState {
    /// Where the job is in its work.
    pub phase: Phase,
    /// The current pass `L` (the next one while waiting or turning).
    pub pass: u32,
    /// The direction of that pass.
    pub direction: Direction,
    /// Whether product is being metered now: in a pass, not paused, inside the field.
    pub applying: bool,
    /// Raw distance of the primary sensor since the pass began, metres.
    pub raw_distance_m: f64,
    /// Corrected distance since the pass began (`S`), metres.
    pub distance_m: f64,
    /// The current cell along the rows, when inside the field.
    pub m: Option<u32>,
    /// The current cell across the rows, when inside the field.
    pub n: Option<u32>,
    /// The target rate (0 when not applying).
    pub rate: f64,
    /// The rate's unit.
    pub unit: String,
    /// Corrected ground speed over the last second, m/s.
    pub speed_m_s: f64,
    /// Product flow at that speed and rate, kg/min.
    pub flow_kg_min: f64,
    /// Area worked so far, hectares.
    pub area_ha: f64,
    /// Product applied so far.
    pub amount_kg: f64,
    /// Product the meter measured so far, in the stays (absent without a meter and a
    /// catch test).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_kg: Option<f64>,
    /// The measured rate over the last [`OFF_RATE_MIN_M`] of the pass, while applying
    /// (absent without a meter and a catch test, or before the pass has gone that far).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_rate: Option<f64>,
    /// The latest [`OFF_RATES_SHOWN`] stretches where the measured rate was off, oldest
    /// first (the `off_rate` warning counts them all).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub off_rates: Vec<OffRate>,
    /// The median of the metering system's response times (T50) this job measured,
    /// seconds (absent until it has measured one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_delay_s: Option<f64>,
    /// How many T50s that is the median of.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub measured_delay_changes: u64,
    /// Marks the current pass re-anchored at.
    pub anchors: u32,
    /// The primary sensor's coefficient in force now, at this place (`u`: `S = S_anchor +
    /// raw (1 - u)`; the slip profile's where it knows the place).
    pub coefficient: f64,
    /// The field's slip as the job has learned it (absent until a pass has measured a
    /// segment between two anchors).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slip_profile: Option<Arc<SlipProfile>>,
    /// The estimated along-row position error now, metres: the residual per metre times
    /// the distance since the last anchor.
    pub uncertainty_m: f64,
    /// Each section's cell and rate, left to right, when the implement has sections.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sections: Vec<SectionState>,
    /// What the rate controller has, when that is not what the job commands (a
    /// protocol-1 bridge hearing only its backlog, a bridge that disagrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<Commanded>,
    /// How many of a protocol-2 bridge's reports of what it commanded were compared
    /// with this job's own command for the same message.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub commands_checked: u64,
    /// How many of them differed (each a bug; warned as `command_diverged`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub commands_diverged: u64,
    /// The latest keys that reached the job late, each placed where it was pressed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub late_keys: Vec<LateKey>,
    /// Every warning raised, one entry per code (left out when there are none, so a
    /// view that gives its own warnings can take these and flatten the rest).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<WarningSummary>,
}

/// The product flow a rate implies: `rate (kg/ha) * d (m) * speed (m/s) * 60 / 10000`
/// kg/min (docs/method.md section 6).
pub fn flow_kg_min(rate: f64, working_width_m: f64, speed_m_s: f64) -> f64 {
    rate * working_width_m * speed_m_s * 60.0 / 10_000.0
}

/// A key that reached the job after the implement had moved on.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct LateKey {
    /// The key.
    pub key: Key,
    /// The pass it was placed in.
    pub pass: u32,
    /// Where in the pass it was placed: the corrected distance when it was pressed.
    pub distance_m: f64,
    /// How late it came, in the bridge's clock.
    pub late_ms: u64,
    /// How far the implement had gone on meanwhile.
    pub late_m: f64,
}
