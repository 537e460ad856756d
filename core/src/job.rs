//! A job: the state machine that turns a bridge's samples and the driver's keys into the
//! current cell, the target rate and the as-applied record.
//!
//! A [`Job`] is fed [`Input`]s in log order and answers the [`Event`]s each one caused.
//! It owns no clock and does no I/O, so the same inputs always give the same state and the
//! same record: the server keeps only the log and recomputes a job from it after a
//! restart, or with another correction when the operator asks.
//!
//! The phases follow method.md section 3. A job starts [`Phase::Waiting`] at the
//! headland, not applying. `pass_start` begins a pass (distance from 0, applying);
//! `pause` and `resume` stop and restart application within it while distance keeps
//! counting; `pass_end` closes the pass, flips the direction and starts the turn, whose
//! distance counts towards no pass. A key that makes no sense in the current phase is
//! ignored with a warning rather than guessed at: a forgotten `pass_end` must not silently
//! renumber the passes.
//!
//! A job fails closed on a rate it must not meter (api.md: no command ever carries a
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

use crate::correction::Correction;
use crate::grid::FieldGrid;
use crate::limits::above_ceiling;
use crate::numeric::floor_tolerant;
use crate::odometry::{Implement, Odometer, SensorCounts, SensorId};
use crate::prescription::Prescription;
use crate::units::{CellIndex, Direction, Key};
use serde::{Serialize, Serializer};
use std::collections::VecDeque;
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
    /// Reference marks and the pass check (field-accuracy.md sections 1 and 2).
    pub accuracy: Accuracy,
}

/// What a job knows of the field beyond its grid, to keep a long row in tolerance
/// (field-accuracy.md sections 1 and 2). The default has no marks and no known residual:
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
/// A segment's coefficient is clamped to this size (api.md's limit on coefficients).
pub const SEGMENT_COEFFICIENT_LIMIT: f64 = 0.5;
/// The pass check warns when a pass differs from the row by more than this fraction ...
pub const PASS_LENGTH_FRACTION: f64 = 0.02;
/// ... and by more than this many metres.
pub const PASS_LENGTH_MIN_M: f64 = 2.0;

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
        /// The speed it implied, m/s (`null` for infinite).
        #[serde(serialize_with = "finite_or_null")]
        #[cfg_attr(feature = "schema", schemars(with = "Option<f64>"))]
        speed_m_s: f64,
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

impl Warning {
    /// The warning's code, as in the API.
    pub fn code(&self) -> &'static str {
        match self {
            Warning::OutsideField { .. } => "outside_field",
            Warning::SeqGap { .. } => "seq_gap",
            Warning::ImplausibleCount { .. } => "implausible_count",
            Warning::SensorDisagreement { .. } => "sensor_disagreement",
            Warning::KeyIgnored { .. } => "key_ignored",
            Warning::RateRefused { .. } => "rate_refused",
            Warning::MarkNotFound { .. } => "mark_not_found",
            Warning::PositionUncertain { .. } => "position_uncertain",
            Warning::PassLength { .. } => "pass_length",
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
    pub code: &'static str,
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
    /// The driver pressed `marker`: raw distance of every sensor since the job began.
    Marker {
        /// Raw metres per sensor, in [`Implement::sensors`] order.
        raw_m: Vec<f64>,
    },
    /// A `marker` press in a pass re-anchored the job at a mark.
    Anchored {
        /// The pass.
        pass: u32,
        /// The mark, metres from the start edge.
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
        code: &'static str,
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
    /// Marks the current pass re-anchored at.
    pub anchors: u32,
    /// The primary sensor's coefficient in force now (`u`: `S = S_anchor + raw (1 - u)`).
    pub coefficient: f64,
    /// The estimated along-row position error now, metres: the residual per metre times
    /// the distance since the last anchor.
    pub uncertainty_m: f64,
    /// Each section's cell and rate, left to right, when the implement has sections.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sections: Vec<SectionState>,
    /// Every warning raised, one entry per code (left out when there are none, so a
    /// view that gives its own warnings can take these and flatten the rest).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<WarningSummary>,
}

/// An open stay: where it began.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OpenStay {
    cell: CellIndex,
    from_m: f64,
    rate: f64,
    /// Whether the cell's rate was refused: the stay is kept only to find the cell's far
    /// boundary, applies nothing and is not recorded.
    refused: bool,
}

/// One metering channel: the whole implement (channel 0, which the one-channel fields of
/// a command and the record of an implement without sections follow) or one section.
#[derive(Debug, Clone)]
struct Channel {
    /// The section's index, `None` for the whole implement.
    section: Option<u32>,
    /// The centre's distance from the implement's left edge, metres.
    centre_m: f64,
    width_m: f64,
    open: Option<OpenStay>,
    target_rate: f64,
    /// Commanded rates on their way to the ground: when each lands, and the rate.
    pending: VecDeque<(u64, f64)>,
    /// The rate landing on the ground now.
    ground_rate: f64,
    /// The rate on the ground where the open stay began.
    stay_ground_rate: f64,
    /// Where in the open stay the rate on the ground changed, and to what.
    ground_changes: Vec<(f64, f64)>,
    /// The rate look-ahead found for the cell it last looked at (`Job::looked_ahead`).
    ahead_rate: f64,
}

impl Channel {
    fn new(section: Option<u32>, left_m: f64, width_m: f64) -> Channel {
        Channel {
            section,
            centre_m: left_m + width_m / 2.0,
            width_m,
            open: None,
            target_rate: 0.0,
            pending: VecDeque::new(),
            ground_rate: 0.0,
            stay_ground_rate: 0.0,
            ground_changes: Vec::new(),
            ahead_rate: 0.0,
        }
    }

    /// The whole implement, then a channel for each section.
    fn of(implement: &Implement) -> Vec<Channel> {
        let mut channels = vec![Channel::new(None, 0.0, implement.working_width_m())];
        let mut left_m = 0.0;
        for (i, &width_m) in implement.sections().iter().enumerate() {
            channels.push(Channel::new(Some(i as u32), left_m, width_m));
            left_m += width_m;
        }
        channels
    }

    /// Sets the target rate, and when it lands if the implement meters with a delay;
    /// answers whether it changed.
    fn set_target(&mut self, rate: f64, lands_ms: Option<u64>) -> bool {
        if rate == self.target_rate {
            return false;
        }
        self.target_rate = rate;
        if let Some(lands_ms) = lands_ms {
            self.pending.push_back((lands_ms, rate));
        }
        true
    }

    /// Lands the commanded rates whose delay has passed by `t_ms`, each where the
    /// implement was then: between `last_sample` and `s_now`.
    fn reach_ground(
        &mut self,
        t_ms: u64,
        s_now: f64,
        last_sample: Option<(u64, f64)>,
        applying: bool,
    ) {
        while let Some(&(lands_ms, rate)) = self.pending.front() {
            if lands_ms > t_ms {
                break;
            }
            self.pending.pop_front();
            if rate == self.ground_rate {
                continue;
            }
            self.ground_rate = rate;
            if !applying {
                continue;
            }
            let at = match last_sample {
                Some((t0, s0)) if t_ms > t0 && lands_ms >= t0 => {
                    s0 + (s_now - s0) * ((lands_ms - t0) as f64 / (t_ms - t0) as f64)
                }
                _ => s_now,
            };
            match &self.open {
                Some(open) => {
                    let at = at.max(open.from_m);
                    self.ground_changes.push((at, rate));
                }
                None => self.stay_ground_rate = rate,
            }
        }
    }

    /// The stretches of an open stay up to `to_m` and the rate on the ground in each:
    /// without a metering delay one, at the cell's rate; with one, split where the rate
    /// that landed changed.
    fn pieces(&self, open: &OpenStay, to_m: f64, delayed: bool) -> Vec<(f64, f64, f64)> {
        if !delayed {
            return vec![(open.from_m, to_m, open.rate)];
        }
        let mut pieces = Vec::new();
        let (mut from, mut rate) = (open.from_m, self.stay_ground_rate);
        for &(at, next) in self.ground_changes.iter().filter(|&&(at, _)| at < to_m) {
            pieces.push((from, at, rate));
            (from, rate) = (at, next);
        }
        pieces.push((from, to_m, rate));
        pieces
    }

    /// The area and amount of the open stay up to `to_m`.
    fn open_totals(&self, to_m: f64, delayed: bool) -> (f64, f64) {
        let Some(open) = self.open.filter(|o| !o.refused) else {
            return (0.0, 0.0);
        };
        self.pieces(&open, to_m, delayed)
            .iter()
            .filter(|&&(_, _, rate)| !delayed || rate != 0.0)
            .fold((0.0, 0.0), |(area, amount), &(from, to, rate)| {
                let a = (to - from).max(0.0) * self.width_m / 10_000.0;
                (area + a, amount + rate * a)
            })
    }
}

/// The cross-check of one secondary sensor against the primary.
#[derive(Debug, Clone, Default)]
struct CrossCheck {
    /// `(primary, secondary)` corrected distances since the job began.
    checkpoints: VecDeque<(f64, f64)>,
    disagreeing: bool,
}

/// The job state machine. See the module documentation.
#[derive(Debug, Clone)]
pub struct Job {
    config: JobConfig,
    phase: Phase,
    pass: u32,
    direction: Direction,
    /// Every sensor's counter and pulses since the job began.
    odometer: Odometer,
    /// The primary's raw distance since the job began when the current pass began.
    pass_start_raw_m: f64,
    /// The corrected distance into the pass of the last anchor (0 at the pass start).
    anchor_s: f64,
    /// The primary's raw distance into the pass at the last anchor.
    anchor_raw_m: f64,
    /// How raw metres past the anchor are corrected: the calibration's until a segment
    /// is measured.
    correction: Correction,
    /// What the last measured segment found, which the next pass starts with.
    carried: Option<Correction>,
    /// Anchors taken in this pass.
    anchors: u32,
    /// Whether this pass has warned `position_uncertain`.
    uncertain_warned: bool,
    /// The metering delay, ms (0: the rate on the ground is the commanded one at once).
    delay_ms: u64,
    /// The whole implement, then its sections.
    channels: Vec<Channel>,
    /// `ceil(S / l1)` of the cells the open stays are in, while any channel is inside.
    k: Option<i64>,
    /// The last sample of this pass: its clock and the corrected distance then.
    last_sample: Option<(u64, f64)>,
    /// The farthest cell of the pass commanded ahead so far: look-ahead never steps back
    /// to a cell it has left behind when the speed wavers.
    ahead_k: i64,
    /// The pass and cell look-ahead last found the channels' rates for (`None` for
    /// none: outside), so the next samples in the same cell look nothing up again.
    looked_ahead: Option<(u32, Option<i64>)>,
    last_seq: Option<u64>,
    last_t_ms: u64,
    outside: bool,
    /// Whether the rate-refused warning stands.
    refused: bool,
    /// `(t_ms, corrected primary distance since the job began)`.
    speed_window: VecDeque<(u64, f64)>,
    cross_checks: Vec<CrossCheck>,
    stays: Vec<Stay>,
    area_ha: f64,
    amount_kg: f64,
    warnings: Vec<WarningSummary>,
}

impl Job {
    /// A job waiting at the headland for its first `pass_start`.
    pub fn new(config: JobConfig) -> Job {
        let sensors = config.implement.sensors().len();
        Job {
            phase: Phase::Waiting,
            pass: 0,
            direction: config.start_direction,
            odometer: Odometer::new(),
            pass_start_raw_m: 0.0,
            anchor_s: 0.0,
            anchor_raw_m: 0.0,
            correction: config.correction(config.implement.primary()),
            carried: None,
            anchors: 0,
            uncertain_warned: false,
            delay_ms: (config.implement.metering_delay_s() * 1000.0).round() as u64,
            channels: Channel::of(&config.implement),
            k: None,
            last_sample: None,
            ahead_k: 0,
            looked_ahead: None,
            last_seq: None,
            last_t_ms: 0,
            outside: false,
            refused: false,
            speed_window: VecDeque::with_capacity(32),
            cross_checks: vec![CrossCheck::default(); sensors],
            stays: Vec::new(),
            area_ha: 0.0,
            amount_kg: 0.0,
            warnings: Vec::new(),
            config,
        }
    }

    /// Feeds every input in order and answers the job they lead to.
    pub fn replay(config: JobConfig, inputs: impl IntoIterator<Item = Input>) -> Job {
        let mut job = Job::new(config);
        for input in inputs {
            job.feed(input);
        }
        job
    }

    /// The fixed inputs.
    pub fn config(&self) -> &JobConfig {
        &self.config
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The as-applied record so far: every closed stay, in order.
    pub fn stays(&self) -> &[Stay] {
        &self.stays
    }

    /// Feeds one input and answers what it changed.
    pub fn feed(&mut self, input: Input) -> Vec<Event> {
        let mut events = Vec::new();
        if self.phase == Phase::Finished {
            return events;
        }
        match input {
            Input::Boot => {
                self.odometer.new_epoch();
                self.last_seq = Some(0);
                self.last_t_ms = 0;
                self.speed_window.clear();
            }
            Input::Sample(sample) => {
                if self.accept_seq(Some(sample.seq), &mut events) {
                    self.sample(&sample, &mut events);
                }
            }
            Input::Key(press) => {
                if self.accept_seq(press.seq, &mut events) {
                    self.key(press.key, &mut events);
                }
            }
        }
        events
    }

    /// Ends the job: the open stay is closed and later inputs are not read.
    pub fn finish(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        if self.phase != Phase::Finished {
            self.close_stay(&mut events);
            self.stop(&mut events);
            self.phase = Phase::Finished;
            events.push(Event::Finished);
        }
        events
    }

    /// Whether an input with `seq` is new: a repeat is ignored (the log may be replayed
    /// over a job that has seen part of it), a gap is warned of.
    fn accept_seq(&mut self, seq: Option<u64>, events: &mut Vec<Event>) -> bool {
        let Some(seq) = seq else { return true };
        match self.last_seq {
            Some(last) if seq <= last => return false,
            Some(last) if seq > last + 1 => {
                self.warn(
                    Warning::SeqGap {
                        after: last,
                        next: seq,
                    },
                    false,
                    events,
                );
            }
            _ => {}
        }
        self.last_seq = Some(seq);
        true
    }

    fn primary_raw_total_m(&self) -> f64 {
        self.odometer
            .raw_m(&self.config.implement, self.config.implement.primary())
    }

    fn corrected_total_m(&self, id: SensorId) -> f64 {
        self.config
            .correction(id)
            .apply(self.odometer.raw_m(&self.config.implement, id))
    }

    /// The primary's raw distance since the pass began; 0 outside a pass.
    fn pass_raw_m(&self) -> f64 {
        match self.phase {
            Phase::Applying | Phase::Paused => self.primary_raw_total_m() - self.pass_start_raw_m,
            _ => 0.0,
        }
    }

    /// `S`: the corrected distance since the pass began — the last anchor's, plus the raw
    /// metres since corrected by the factor in force (without marks: the calibration's,
    /// from the pass start, as the study has it).
    fn pass_distance_m(&self) -> f64 {
        match self.phase {
            Phase::Applying | Phase::Paused => {
                self.anchor_s + self.correction.apply(self.pass_raw_m() - self.anchor_raw_m)
            }
            _ => 0.0,
        }
    }

    /// `uncertainty_m`: the residual per metre times the distance since the last anchor.
    fn uncertainty_m(&self) -> f64 {
        let since = (self.pass_distance_m() - self.anchor_s).max(0.0);
        self.config.accuracy.residual_per_m.abs() * since
    }

    /// The corrected distance into the current pass of a position along the row.
    fn pass_distance_of(&self, position_m: f64) -> f64 {
        match self.direction {
            Direction::Forward => position_m,
            Direction::Reverse => self.config.row_length_m() - position_m,
        }
    }

    fn sample(&mut self, sample: &Sample, events: &mut Vec<Event>) {
        self.last_t_ms = self.last_t_ms.max(sample.t_ms);
        let implausible = self
            .odometer
            .read(&self.config.implement, &sample.counts, sample.t_ms);
        for id in self.config.implement.sensor_ids() {
            if let Some(speed_m_s) = implausible[id.index()] {
                let sensor = self.config.implement.sensor(id).name.clone();
                self.warn(
                    Warning::ImplausibleCount {
                        sensor,
                        seq: sample.seq,
                        speed_m_s,
                    },
                    false,
                    events,
                );
            }
        }
        self.measure_speed(sample.t_ms);
        self.cross_check(events);
        if self.delayed() {
            self.reach_ground(sample.t_ms);
        }
        if self.phase == Phase::Applying {
            self.advance(events);
            self.check_uncertainty(events);
            if self.delayed() {
                self.command_ahead(events);
                self.last_sample = Some((sample.t_ms, self.pass_distance_m()));
            }
        }
    }

    /// Whether the implement meters with a delay, so the ground lags the commands.
    fn delayed(&self) -> bool {
        self.delay_ms > 0
    }

    /// Lands the commanded rates whose delay has passed by `t_ms`, each where the
    /// implement was then (between the last sample and this one).
    fn reach_ground(&mut self, t_ms: u64) {
        let s_now = self.pass_distance_m();
        let applying = self.phase == Phase::Applying;
        for channel in &mut self.channels {
            channel.reach_ground(t_ms, s_now, self.last_sample, applying);
        }
    }

    /// With a metering delay, commands the rate of the place the implement will be at
    /// when it lands: `speed x delay` ahead (field-accuracy.md section 3). Ahead of the
    /// field's end, or of a refused cell, that is 0, so the product stops at the edge.
    fn command_ahead(&mut self, events: &mut Vec<Event>) {
        if self.config.accuracy.without_look_ahead {
            for ch in 0..self.channels.len() {
                let open = self.channels[ch].open.filter(|o| !o.refused);
                let rate = if self.outside {
                    0.0
                } else {
                    open.map_or(0.0, |o| o.rate)
                };
                self.set_target(ch, rate, events);
            }
            return;
        }
        // Commands go out only with samples: half a sample period more lead makes the
        // rate land on the boundary give or take half a sample's travel, not up to a
        // whole one late.
        let period_ms = self
            .last_sample
            .map_or(0, |(t, _)| self.last_t_ms.saturating_sub(t));
        let lead_s = (self.delay_ms as f64 + period_ms as f64 / 2.0) / 1000.0;
        let lead_m = self.speed_m_s().max(0.0) * lead_s;
        let ahead = self.pass_distance_m() + lead_m;
        let k = if self.outside || !ahead.is_finite() {
            None
        } else {
            let k = self.config.grid.cells_into_pass(ahead).max(self.ahead_k);
            self.ahead_k = k;
            Some(k)
        };
        if self.looked_ahead != Some((self.pass, k)) {
            self.looked_ahead = Some((self.pass, k));
            for ch in 0..self.channels.len() {
                let cell = k.and_then(|k| self.location(ch, k).cell);
                self.channels[ch].ahead_rate = match cell.map(|cell| self.rate_of(cell)) {
                    Some((rate, false)) => rate,
                    _ => 0.0,
                };
            }
        }
        for ch in 0..self.channels.len() {
            let rate = self.channels[ch].ahead_rate;
            self.set_target(ch, rate, events);
        }
    }

    /// Warns `position_uncertain`, once a pass, when the uncertainty passes half a cell.
    fn check_uncertainty(&mut self, events: &mut Vec<Event>) {
        if self.uncertain_warned || self.config.accuracy.residual_per_m == 0.0 {
            return;
        }
        let uncertainty_m = self.uncertainty_m();
        if !self.uncertain_warned && uncertainty_m > self.config.grid.cell_length_m() / 2.0 {
            self.uncertain_warned = true;
            let pass = self.pass;
            self.warn(
                Warning::PositionUncertain {
                    pass,
                    uncertainty_m,
                },
                false,
                events,
            );
        }
    }

    fn measure_speed(&mut self, t_ms: u64) {
        let distance = self.corrected_total_m(self.config.implement.primary());
        let window = &mut self.speed_window;
        if window.back().is_some_and(|&(t, _)| t > t_ms) {
            // A sample from before the newest one (an out-of-order backlog) says nothing
            // about the speed now.
            return;
        }
        window.push_back((t_ms, distance));
        while window.len() > 2
            && window
                .get(1)
                .is_some_and(|&(t, _)| t_ms - t >= SPEED_WINDOW_MS)
        {
            window.pop_front();
        }
    }

    fn speed_m_s(&self) -> f64 {
        match (self.speed_window.front(), self.speed_window.back()) {
            (Some(&(t0, d0)), Some(&(t1, d1))) if t1 > t0 => {
                (d1 - d0) / ((t1 - t0) as f64 / 1000.0)
            }
            _ => 0.0,
        }
    }

    fn cross_check(&mut self, events: &mut Vec<Event>) {
        let primary = self.config.implement.primary();
        let p_now = self.corrected_total_m(primary);
        for id in self.config.implement.sensor_ids() {
            if id == primary {
                continue;
            }
            let o_now = self.corrected_total_m(id);
            let check = &mut self.cross_checks[id.index()];
            if check
                .checkpoints
                .back()
                .is_none_or(|&(p, _)| p_now - p >= CHECKPOINT_SPACING_M)
            {
                check.checkpoints.push_back((p_now, o_now));
            }
            while check
                .checkpoints
                .get(1)
                .is_some_and(|&(p, _)| p_now - p >= DISAGREEMENT_WINDOW_M)
            {
                check.checkpoints.pop_front();
            }
            let Some(&(p0, o0)) = check.checkpoints.front() else {
                continue;
            };
            if p_now - p0 < DISAGREEMENT_WINDOW_M {
                continue;
            }
            let difference = (o_now - o0) / (p_now - p0) - 1.0;
            if !check.disagreeing && difference.abs() > DISAGREEMENT_RAISE {
                check.disagreeing = true;
                let sensor = self.config.implement.sensor(id).name.clone();
                self.warn(
                    Warning::SensorDisagreement { sensor, difference },
                    true,
                    events,
                );
            } else if check.disagreeing && difference.abs() <= DISAGREEMENT_CLEAR {
                check.disagreeing = false;
                if !self.cross_checks.iter().any(|c| c.disagreeing) {
                    self.clear("sensor_disagreement", events);
                }
            }
        }
    }

    fn key(&mut self, key: Key, events: &mut Vec<Event>) {
        let ignored = |reason: String| Warning::KeyIgnored { key, reason };
        match (key, self.phase) {
            (Key::PassStart, Phase::Waiting | Phase::Turning) => {
                self.phase = Phase::Applying;
                self.pass_start_raw_m = self.primary_raw_total_m();
                self.anchor_s = 0.0;
                self.anchor_raw_m = 0.0;
                self.anchors = 0;
                self.uncertain_warned = false;
                let primary = self.config.implement.primary();
                self.correction = self
                    .carried
                    .unwrap_or_else(|| self.config.correction(primary));
                self.last_sample = Some((self.last_t_ms, 0.0));
                self.ahead_k = 0;
                for channel in &mut self.channels {
                    channel.ground_changes.clear();
                    channel.stay_ground_rate = channel.ground_rate;
                }
                events.push(Event::PassStarted {
                    pass: self.pass,
                    direction: self.direction,
                });
                self.advance(events);
                if self.delayed() {
                    self.command_ahead(events);
                }
            }
            (Key::PassStart, _) => {
                let reason = format!(
                    "already in pass {}: press pass_end at the headland first",
                    self.pass
                );
                self.warn(ignored(reason), false, events);
            }
            (Key::PassEnd, Phase::Applying | Phase::Paused) => {
                let distance_m = self.pass_distance_m();
                self.close_stay(events);
                self.stop(events);
                self.set_outside(None, events);
                self.set_refused(None, events);
                events.push(Event::PassEnded {
                    pass: self.pass,
                    distance_m,
                });
                self.check_pass_length(distance_m, events);
                self.pass += 1;
                self.direction = self.direction.flipped();
                self.phase = Phase::Turning;
            }
            (Key::PassEnd, _) => {
                self.warn(
                    ignored("not in a pass: press pass_start first".into()),
                    false,
                    events,
                );
            }
            (Key::Pause, Phase::Applying) => {
                self.close_stay(events);
                self.stop(events);
                self.phase = Phase::Paused;
                events.push(Event::Paused);
            }
            (Key::Pause, _) => {
                self.warn(ignored("not applying".into()), false, events);
            }
            (Key::Resume, Phase::Paused) => {
                self.phase = Phase::Applying;
                events.push(Event::Resumed);
                self.advance(events);
                if self.delayed() {
                    self.last_sample = Some((self.last_t_ms, self.pass_distance_m()));
                    self.command_ahead(events);
                }
            }
            (Key::Resume, _) => {
                self.warn(ignored("not paused".into()), false, events);
            }
            (Key::Marker, phase) => {
                if phase == Phase::Applying && !self.config.accuracy.marks_m.is_empty() {
                    self.anchor(events);
                }
                let raw_m = self
                    .config
                    .implement
                    .sensor_ids()
                    .map(|id| {
                        self.config
                            .implement
                            .raw_distance_m(id, self.odometer.pulses(id))
                    })
                    .collect();
                events.push(Event::Marker { raw_m });
            }
        }
    }

    /// The pass check at `pass_end`: warns `pass_length` when the pass's corrected length
    /// differs from the row's by more than `max(2 %, 2 m)`.
    fn check_pass_length(&mut self, distance_m: f64, events: &mut Vec<Event>) {
        let row_length_m = self.config.row_length_m();
        let allowed = (PASS_LENGTH_FRACTION * row_length_m).max(PASS_LENGTH_MIN_M);
        if distance_m.is_finite() && (distance_m - row_length_m).abs() > allowed {
            let pass = self.pass;
            self.warn(
                Warning::PassLength {
                    pass,
                    distance_m,
                    row_length_m,
                },
                false,
                events,
            );
        }
    }

    /// A `marker` press in a pass over a field with marks (field-accuracy.md section 1):
    /// re-anchors at the nearest mark ahead of the last anchor when it is within the
    /// capture window, or warns `mark_not_found`.
    fn anchor(&mut self, events: &mut Vec<Event>) {
        let s_now = self.pass_distance_m();
        if !s_now.is_finite() {
            return;
        }
        let since = s_now - self.anchor_s;
        let window = (CAPTURE_FRACTION * since).max(CAPTURE_MIN_M);
        let off = |s: f64| (s - s_now).abs();
        let marks: Vec<(f64, f64)> = self
            .config
            .accuracy
            .marks_m
            .iter()
            .map(|&p| (p, self.pass_distance_of(p)))
            .collect();
        let nearest = |ahead: bool| {
            marks
                .iter()
                .copied()
                .filter(|&(_, s)| !ahead || s > self.anchor_s + 1e-9)
                .min_by(|a, b| off(a.1).total_cmp(&off(b.1)))
        };
        let Some((mark_m, s_mark)) = nearest(true).filter(|&(_, s)| off(s) <= window) else {
            // The mark ahead the driver was likely making for; else the nearest behind.
            if let Some((mark_m, s)) = nearest(true).or_else(|| nearest(false)) {
                let pass = self.pass;
                let distance_m = off(s);
                self.warn(
                    Warning::MarkNotFound {
                        pass,
                        mark_m,
                        distance_m,
                    },
                    false,
                    events,
                );
            }
            return;
        };
        let true_seg = s_mark - self.anchor_s;
        let raw_seg = self.pass_raw_m() - self.anchor_raw_m;
        let u_seg = ((raw_seg - true_seg) / true_seg)
            .clamp(-SEGMENT_COEFFICIENT_LIMIT, SEGMENT_COEFFICIENT_LIMIT);
        if since > 0.0 {
            self.rescale_segment(true_seg / since);
        }
        self.anchor_s = s_mark;
        self.anchor_raw_m = self.pass_raw_m();
        if let Some((t, _)) = self.last_sample {
            self.last_sample = Some((t, s_mark));
        }
        // The mark may put the implement behind where look-ahead had got to.
        self.ahead_k = 0;
        // A short segment re-anchors but measures nothing: the driver's timing at the two
        // marks (half a metre either way) would swamp its coefficient.
        if u_seg.is_finite() && true_seg >= MIN_SEGMENT_M {
            // The exact inverse of what the segment measured (`raw = true (1 + u)`).
            self.correction = Correction::Scale(1.0 + u_seg);
            self.carried = Some(self.correction);
        }
        self.anchors += 1;
        events.push(Event::Anchored {
            pass: self.pass,
            mark_m,
            from_m: s_now,
            to_m: s_mark,
            coefficient: self.correction.coefficient(),
        });
        // The implement is where the mark is: if that is another cell than the one the
        // job had it in, the stay there ends here and the mark's cell begins. A mark on a
        // boundary is the start of the cell ahead, which the implement is entering.
        let k = (floor_tolerant(s_mark / self.config.grid.cell_length_m()) + 1).max(1);
        match self.k {
            Some(open_k) if open_k != k => {
                self.close_stay_at(s_mark, events);
                self.enter(k, s_mark, events);
            }
            Some(_) => {}
            None => self.advance(events),
        }
    }

    /// Rescales the record of the segment since the last anchor by `ratio` about the
    /// anchor, so that it ends where the mark is: the rates stay what was commanded, the
    /// record says where they went.
    fn rescale_segment(&mut self, ratio: f64) {
        let anchor = self.anchor_s;
        let moved = |x: f64| {
            if x > anchor {
                anchor + (x - anchor) * ratio
            } else {
                x
            }
        };
        // Sections' stays of one boundary interleave, so the walk goes back over the
        // whole pass rather than stopping at the first stay that ended before the anchor.
        for stay in self.stays.iter_mut().rev() {
            if stay.pass != self.pass {
                break;
            }
            if stay.to_m <= anchor {
                continue;
            }
            let width = match stay.section {
                Some(i) => self.channels[i as usize + 1].width_m,
                None => self.channels[0].width_m,
            };
            self.area_ha -= stay.area_ha;
            self.amount_kg -= stay.amount_kg;
            stay.from_m = moved(stay.from_m);
            stay.to_m = moved(stay.to_m);
            stay.area_ha = (stay.to_m - stay.from_m).max(0.0) * width / 10_000.0;
            stay.amount_kg = stay.rate * stay.area_ha;
            self.area_ha += stay.area_ha;
            self.amount_kg += stay.amount_kg;
        }
        for channel in &mut self.channels {
            if let Some(open) = &mut channel.open {
                open.from_m = moved(open.from_m);
            }
            for (at, _) in &mut channel.ground_changes {
                *at = moved(*at);
            }
        }
    }

    /// Brings the stays up to the current distance while applying: every cell boundary
    /// crossed since the last sample closes a stay exactly at the boundary and opens the
    /// next, so a sample that jumps several cells still enters each of them once. Once a
    /// pass is outside the field it stays outside: distance only grows along a pass.
    fn advance(&mut self, events: &mut Vec<Event>) {
        if self.outside {
            return;
        }
        let s = self.pass_distance_m();
        if !s.is_finite() {
            // A distance that is not a number says no cell; see the module documentation.
            return;
        }
        let k_now = self.config.grid.cells_into_pass(s);
        let Some(mut k) = self.k else {
            self.enter(k_now, s, events);
            return;
        };
        while k < k_now {
            let boundary = k as f64 * self.config.grid.cell_length_m();
            self.close_stay_at(boundary, events);
            k += 1;
            if !self.enter(k, boundary, events) {
                break;
            }
        }
    }

    /// Where channel `ch` is in the `k`-th cell of the current pass: the whole implement
    /// in the column under its outer edge (method.md section 2), a section in the column
    /// under its centre (field-accuracy.md section 4; left to right in the driving
    /// direction, so from the pass's low `x` forward and from its high `x` in reverse).
    /// All share the pass's `m`: the study's formula measures `S` from the start edge
    /// across the implement's whole width.
    fn location(&self, ch: usize, k: i64) -> crate::grid::Location {
        let grid = &self.config.grid;
        let width = self.config.implement.working_width_m();
        let channel = &self.channels[ch];
        if channel.section.is_none() {
            return grid.cell_of_count(self.pass, self.direction, k, width);
        }
        let left = width * f64::from(self.pass);
        let x = match self.direction {
            Direction::Forward => left + channel.centre_m,
            Direction::Reverse => left + width - channel.centre_m,
        };
        grid.cell_in_column(self.direction, k, grid.column_at(x))
    }

    /// A cell's prescribed rate, and whether the job refuses to meter it (see the module
    /// documentation).
    fn rate_of(&self, cell: CellIndex) -> (f64, bool) {
        let rate = self.config.prescription.rate(cell).unwrap_or(0.0);
        (
            rate,
            !rate.is_finite() || above_ceiling(rate, self.config.max_rate),
        )
    }

    /// Whether channel `ch`'s stays make the as-applied record: the whole implement's
    /// when it has no sections, else the sections'.
    fn records(&self, ch: usize) -> bool {
        (ch == 0) == (self.channels.len() == 1)
    }

    /// Opens a stay in the `k`-th cell of the pass from `from_m` for every channel inside
    /// the field, or warns that the implement is outside it. Answers whether any channel
    /// was inside.
    ///
    /// A cell whose rate is refused (see the module documentation) still gets an open
    /// stay, marked refused, so that [`Job::advance`] finds its far boundary; it raises
    /// the warning instead of entering the cell's rate.
    fn enter(&mut self, k: i64, from_m: f64, events: &mut Vec<Event>) -> bool {
        // With a metering delay the command looks ahead instead (`command_ahead`):
        // entering a cell is when its rate lands, not when it is commanded.
        let now = !self.delayed();
        let mut refused_cells: Vec<(CellIndex, f64)> = Vec::new();
        // Targets change after the warnings and the entering (the order a single
        // channel's events always had).
        let mut targets = Vec::new();
        let mut inside = false;
        for ch in 0..self.channels.len() {
            let Some(cell) = self.location(ch, k).cell else {
                self.channels[ch].open = None;
                targets.push((ch, 0.0));
                continue;
            };
            inside = true;
            let (rate, refused) = self.rate_of(cell);
            self.channels[ch].open = Some(OpenStay {
                cell,
                from_m,
                rate,
                refused,
            });
            if refused && !refused_cells.iter().any(|&(c, _)| c == cell) {
                refused_cells.push((cell, rate));
            }
            if now {
                targets.push((ch, if refused { 0.0 } else { rate }));
            }
        }
        if !inside {
            self.k = None;
            let here = self.location(0, k);
            self.set_refused(None, events);
            self.set_outside(Some((here.m, here.n)), events);
            for (ch, rate) in targets {
                self.set_target(ch, rate, events);
            }
            return false;
        }
        self.k = Some(k);
        if refused_cells.is_empty() {
            self.set_refused(None, events);
        }
        for (cell, rate) in refused_cells {
            self.set_refused(Some((cell, rate)), events);
        }
        if let Some(open) = self.channels[0].open.filter(|o| !o.refused) {
            events.push(Event::CellEntered {
                cell: open.cell,
                rate: open.rate,
            });
        }
        for (ch, rate) in targets {
            self.set_target(ch, rate, events);
        }
        true
    }

    fn close_stay(&mut self, events: &mut Vec<Event>) {
        let s = self.pass_distance_m();
        self.close_stay_at(s, events);
    }

    fn close_stay_at(&mut self, to_m: f64, events: &mut Vec<Event>) {
        if self.k.take().is_none() {
            return;
        }
        let delayed = self.delayed();
        for ch in 0..self.channels.len() {
            let records = self.records(ch);
            let channel = &mut self.channels[ch];
            let Some(open) = channel.open.take() else {
                continue;
            };
            let pieces = channel.pieces(&open, to_m, delayed);
            if delayed {
                // What landed past this stay's end belongs to the next one.
                channel.ground_changes.retain(|&(at, _)| at >= to_m);
                if let Some(&(_, _, rate)) = pieces.last() {
                    channel.stay_ground_rate = rate;
                }
            }
            if open.refused || !records {
                // Nothing was applied in a refused cell, so nothing of it is recorded.
                continue;
            }
            let (width, section) = (channel.width_m, channel.section);
            for (from_m, to_m, rate) in pieces {
                if delayed && (rate == 0.0 || to_m <= from_m) {
                    // Nothing reached the ground there yet (or any more).
                    continue;
                }
                let area_ha = (to_m - from_m).max(0.0) * width / 10_000.0;
                let stay = Stay {
                    pass: self.pass,
                    m: open.cell.m,
                    n: open.cell.n,
                    from_m,
                    to_m,
                    area_ha,
                    rate,
                    amount_kg: rate * area_ha,
                    section,
                };
                let figures = [
                    stay.from_m,
                    stay.to_m,
                    stay.area_ha,
                    stay.rate,
                    stay.amount_kg,
                ];
                if figures.iter().any(|x| !x.is_finite()) {
                    // The record is answered as JSON, which has no such numbers; see the
                    // module documentation.
                    continue;
                }
                self.area_ha += stay.area_ha;
                self.amount_kg += stay.amount_kg;
                self.stays.push(stay);
                events.push(Event::StayClosed(stay));
            }
        }
    }

    /// Sets channel `ch`'s target rate; the whole implement's change is an event.
    fn set_target(&mut self, ch: usize, rate: f64, events: &mut Vec<Event>) {
        let lands_ms = self.delayed().then_some(self.last_t_ms + self.delay_ms);
        if self.channels[ch].set_target(rate, lands_ms) && ch == 0 {
            events.push(Event::RateChanged { rate });
        }
    }

    /// Stops every channel.
    fn stop(&mut self, events: &mut Vec<Event>) {
        for ch in 0..self.channels.len() {
            self.set_target(ch, 0.0, events);
        }
    }

    /// Raises the outside-field warning on leaving the field (`Some(m, n)`) and clears it
    /// on coming back or ending the pass (`None`).
    fn set_outside(&mut self, at: Option<(i64, i64)>, events: &mut Vec<Event>) {
        match at {
            Some((m, n)) if !self.outside => {
                self.outside = true;
                self.warn(
                    Warning::OutsideField {
                        pass: self.pass,
                        m,
                        n,
                    },
                    true,
                    events,
                );
            }
            None if self.outside => {
                self.outside = false;
                self.clear("outside_field", events);
            }
            _ => {}
        }
    }

    /// Raises the rate-refused warning on entering a cell whose rate is refused
    /// (`Some(cell, rate)`, every entering) and clears it on entering a good cell, leaving
    /// the field or ending the pass (`None`).
    fn set_refused(&mut self, at: Option<(CellIndex, f64)>, events: &mut Vec<Event>) {
        match at {
            Some((cell, rate)) => {
                self.refused = true;
                self.warn(
                    Warning::RateRefused {
                        pass: self.pass,
                        m: cell.m,
                        n: cell.n,
                        rate,
                    },
                    true,
                    events,
                );
            }
            None if self.refused => {
                self.refused = false;
                self.clear("rate_refused", events);
            }
            None => {}
        }
    }

    fn warn(&mut self, warning: Warning, standing: bool, events: &mut Vec<Event>) {
        let code = warning.code();
        match self.warnings.iter_mut().find(|w| w.code == code) {
            Some(summary) => {
                summary.count += 1;
                summary.active = standing;
                summary.latest = warning.clone();
            }
            None => self.warnings.push(WarningSummary {
                code,
                count: 1,
                active: standing,
                latest: warning.clone(),
            }),
        }
        events.push(Event::Warned(warning));
    }

    fn clear(&mut self, code: &'static str, events: &mut Vec<Event>) {
        if let Some(summary) = self.warnings.iter_mut().find(|w| w.code == code) {
            summary.active = false;
        }
        events.push(Event::Cleared { code });
    }

    /// The live state.
    ///
    /// Every number in it is finite: one that would not be is stated as 0, and the job as
    /// not applying (see the module documentation).
    pub fn state(&self) -> JobState {
        // A refused stay is the current cell but applies nothing.
        let whole = &self.channels[0];
        let applied = whole.open.filter(|o| !o.refused);
        let cell = whole.open.map(|o| o.cell);
        let width = self.config.implement.working_width_m();
        let raw_distance_m = self.pass_raw_m();
        let distance_m = self.pass_distance_m();
        let speed_m_s = self.speed_m_s();
        let (open_area, open_amount) = (0..self.channels.len())
            .filter(|&ch| self.records(ch))
            .map(|ch| self.channels[ch].open_totals(distance_m, self.delayed()))
            .fold((0.0, 0.0), |(area, amount), (a, b)| (area + a, amount + b));
        let area_ha = self.area_ha + open_area;
        let amount_kg = self.amount_kg + open_amount;
        let target = whole.target_rate;
        let flow = flow_kg_min(target, width, speed_m_s);
        let all_finite = [
            raw_distance_m,
            distance_m,
            speed_m_s,
            target,
            flow,
            area_ha,
            amount_kg,
        ]
        .iter()
        .all(|x| x.is_finite());
        let in_pass = self.phase == Phase::Applying && all_finite;
        let applying = in_pass && applied.is_some();
        let sections = self.channels[1..]
            .iter()
            .map(|channel| {
                let applying = in_pass && channel.open.is_some_and(|o| !o.refused);
                let rate = channel.target_rate;
                SectionState {
                    m: channel.open.map(|o| o.cell.m),
                    n: channel.open.map(|o| o.cell.n),
                    rate: if applying && rate.is_finite() {
                        rate
                    } else {
                        0.0
                    },
                    applying,
                }
            })
            .collect();
        let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
        JobState {
            phase: self.phase,
            pass: self.pass,
            direction: self.direction,
            applying,
            raw_distance_m: finite(raw_distance_m),
            distance_m: finite(distance_m),
            m: cell.map(|c| c.m),
            n: cell.map(|c| c.n),
            rate: if applying { target } else { 0.0 },
            unit: self.config.prescription.unit().to_string(),
            speed_m_s: finite(speed_m_s),
            flow_kg_min: if applying { flow } else { 0.0 },
            area_ha: finite(area_ha),
            amount_kg: finite(amount_kg),
            anchors: self.anchors,
            coefficient: finite(self.correction.coefficient()),
            uncertainty_m: finite(self.uncertainty_m()),
            sections,
            warnings: self.warnings.clone(),
        }
    }
}

/// The product flow a rate implies: `rate (kg/ha) * d (m) * speed (m/s) * 60 / 10000`
/// kg/min (method.md section 6).
pub fn flow_kg_min(rate: f64, working_width_m: f64, speed_m_s: f64) -> f64 {
    rate * working_width_m * speed_m_s * 60.0 / 10_000.0
}
