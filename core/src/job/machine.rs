//! The job's state machine proper: it is fed one input at a time and keeps no memory of
//! the inputs before. [`super::Job`] wraps it with the short history that lets a key
//! that arrives late be placed where it was pressed.
//!
//! Each metering channel keeps two flows of rates: the job's own commands (`ideal`) and
//! what the rate controller was really given (`real`). They are the same unless the
//! controller did not get the job's command (a protocol-1 bridge's backlog, a command
//! that stood while a late key was placed) or was given another (a bridge whose own copy
//! of the job disagrees). The record follows the real one, and says where it was not
//! the job's own: a stay's `commanded` is false there.

use super::control::{Commanded, Control};
use super::{
    CAPTURE_FRACTION, CAPTURE_MIN_M, CHECKPOINT_SPACING_M, DISAGREEMENT_CLEAR, DISAGREEMENT_RAISE,
    DISAGREEMENT_WINDOW_M, Event, Input, JobConfig, JobState, MIN_SEGMENT_M, PASS_LENGTH_FRACTION,
    PASS_LENGTH_MIN_M, Phase, SEGMENT_COEFFICIENT_LIMIT, SPEED_WINDOW_MS, Sample, SectionState,
    Stay, Warning, WarningSummary, flow_kg_min,
};
use crate::correction::Correction;
use crate::limits::above_ceiling;
use crate::numeric::floor_tolerant;
use crate::odometry::{Implement, Odometer, SensorId};
use crate::units::{CellIndex, Direction, Key};
use std::collections::VecDeque;
use std::sync::Arc;

/// An open stay: where it began.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OpenStay {
    cell: CellIndex,
    from_m: f64,
    rate: f64,
    /// Whether the cell's rate was refused: the stay is kept only to find the cell's far
    /// boundary, applies nothing and is not recorded.
    refused: bool,
    /// The input that opened it (`Machine::inputs`).
    opened: u64,
}

/// A stretch of a stay and what reached the ground there.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    from_m: f64,
    to_m: f64,
    rate: f64,
    /// Whether the rate was the job's own command for this place.
    commanded: bool,
}

/// Rates on their way to the ground through a metering delay: one channel's commands,
/// either the job's own or the controller's.
#[derive(Debug, Clone, Default)]
struct Flow {
    /// The rate commanded now.
    target: f64,
    /// Commanded rates on their way to the ground: when each lands, and the rate.
    pending: VecDeque<(u64, f64)>,
    /// The rate landing on the ground now.
    ground: f64,
    /// The rate on the ground where the open stay began.
    stay_ground: f64,
    /// Where in the open stay the rate on the ground changed, and to what.
    changes: Vec<(f64, f64)>,
}

impl Flow {
    /// Sets the target rate, and when it lands if the implement meters with a delay;
    /// answers whether it changed.
    fn set(&mut self, rate: f64, lands_ms: Option<u64>) -> bool {
        if rate == self.target {
            return false;
        }
        self.target = rate;
        if let Some(lands_ms) = lands_ms {
            self.pending.push_back((lands_ms, rate));
        }
        true
    }

    /// Lands the commanded rates whose delay has passed by `t_ms`, each where the
    /// implement was then: between `last_sample` and `s_now`.
    fn reach_ground(
        &mut self,
        open: Option<&OpenStay>,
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
            if rate == self.ground {
                continue;
            }
            self.ground = rate;
            if !applying {
                continue;
            }
            let at = match last_sample {
                Some((t0, s0)) if t_ms > t0 && lands_ms >= t0 => {
                    s0 + (s_now - s0) * ((lands_ms - t0) as f64 / (t_ms - t0) as f64)
                }
                _ => s_now,
            };
            match open {
                Some(open) => self.changes.push((at.max(open.from_m), rate)),
                None => self.stay_ground = rate,
            }
        }
    }

    /// A pass begins: the open stay's changes are forgotten.
    fn begin_pass(&mut self) {
        self.changes.clear();
        self.stay_ground = self.ground;
    }

    /// The open stay ends at `to_m`: what landed past it belongs to the next one.
    fn close_at(&mut self, to_m: f64) {
        if let Some(&(_, rate)) = self.changes.iter().rfind(|&&(at, _)| at < to_m) {
            self.stay_ground = rate;
        }
        self.changes.retain(|&(at, _)| at >= to_m);
    }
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
    /// The job's own commands.
    ideal: Flow,
    /// The controller's, with a metering delay (without one, `held` says where they
    /// differ).
    real: Flow,
    /// Without a metering delay: the controller's rate when it is not the job's own
    /// command (0 when it is not metering).
    held: Option<f64>,
    /// `held` where the open stay began.
    stay_held: Option<f64>,
    /// Where in the open stay `held` changed, and to what.
    held_changes: Vec<(f64, Option<f64>)>,
    /// The rate look-ahead found for the cell it last looked at (`Machine::looked_ahead`).
    ahead_rate: f64,
}

impl Channel {
    fn new(section: Option<u32>, left_m: f64, width_m: f64) -> Channel {
        Channel {
            section,
            centre_m: left_m + width_m / 2.0,
            width_m,
            open: None,
            ideal: Flow::default(),
            real: Flow::default(),
            held: None,
            stay_held: None,
            held_changes: Vec::new(),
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

    /// The stretches of an open stay up to `to_m` that put product down, and the rate in
    /// each. Without a metering delay that is the cell's rate from the boundary (the
    /// controller changes at the sample that notices the crossing, a sample's travel
    /// later, which the record does not split off), or the controller's own rate where
    /// it was not given the job's. With a delay, the rate that landed, split where it
    /// changed.
    fn pieces(&self, open: &OpenStay, to_m: f64, delayed: bool, mut f: impl FnMut(Piece)) {
        if delayed {
            return self.delayed_pieces(open, to_m, f);
        }
        if self.held_changes.is_empty() && self.stay_held.is_none() {
            return f(Piece {
                from_m: open.from_m,
                to_m,
                rate: open.rate,
                commanded: true,
            });
        }
        let mut put = |from_m: f64, to_m: f64, held: Option<f64>| {
            let (rate, commanded) = match held {
                None => (open.rate, true),
                Some(rate) => (rate, false),
            };
            // A controller that was not metering put nothing down.
            if to_m > from_m && (commanded || rate != 0.0) {
                f(Piece {
                    from_m,
                    to_m,
                    rate,
                    commanded,
                });
            }
        };
        let (mut from, mut held) = (open.from_m, self.stay_held);
        for &(at, next) in self.held_changes.iter().filter(|&&(at, _)| at < to_m) {
            let at = at.max(from);
            put(from, at, held);
            (from, held) = (at, next);
        }
        put(from, to_m, held);
    }

    /// [`Channel::pieces`] with a metering delay: where the controller's rate and the
    /// job's own landed, each stretch at the controller's.
    fn delayed_pieces(&self, open: &OpenStay, to_m: f64, mut f: impl FnMut(Piece)) {
        let (mut ideal, mut real) = (self.ideal.stay_ground, self.real.stay_ground);
        let mut from = open.from_m;
        let (mut i, mut r) = (0, 0);
        let (ideals, reals) = (&self.ideal.changes, &self.real.changes);
        loop {
            let next_i = ideals.get(i).map(|c| c.0).filter(|&at| at < to_m);
            let next_r = reals.get(r).map(|c| c.0).filter(|&at| at < to_m);
            let at = match (next_i, next_r) {
                (None, None) => to_m,
                (Some(a), None) | (None, Some(a)) => a,
                (Some(a), Some(b)) => a.min(b),
            };
            if at > from && real != 0.0 {
                f(Piece {
                    from_m: from,
                    to_m: at,
                    rate: real,
                    commanded: real == ideal,
                });
            }
            if at >= to_m && next_i.is_none() && next_r.is_none() {
                break;
            }
            from = from.max(at);
            while let Some(&(_, rate)) = ideals.get(i).filter(|c| c.0 <= at && c.0 < to_m) {
                ideal = rate;
                i += 1;
            }
            while let Some(&(_, rate)) = reals.get(r).filter(|c| c.0 <= at && c.0 < to_m) {
                real = rate;
                r += 1;
            }
        }
    }

    /// The area and amount of the open stay up to `to_m`.
    fn open_totals(&self, to_m: f64, delayed: bool) -> (f64, f64) {
        let Some(open) = self.open.filter(|o| !o.refused) else {
            return (0.0, 0.0);
        };
        let (mut area, mut amount) = (0.0, 0.0);
        self.pieces(&open, to_m, delayed, |p| {
            let a = (p.to_m - p.from_m).max(0.0) * self.width_m / 10_000.0;
            area += a;
            amount += p.rate * a;
        });
        (area, amount)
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
pub(super) struct Machine {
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
    pub(super) stays: Vec<Stay>,
    area_ha: f64,
    amount_kg: f64,
    warnings: Vec<WarningSummary>,
    /// How many inputs were taken: the number of the one being taken.
    inputs: u64,
    /// What the rate controller has now.
    controller: Arc<Commanded>,

    /// How many boot epochs began, to tell the clocks of two boots apart.
    epochs: u64,
}

impl Machine {
    /// A job waiting at the headland for its first `pass_start`.
    pub(super) fn new(config: JobConfig) -> Machine {
        let sensors = config.implement.sensors().len();
        let channels = Channel::of(&config.implement);
        let controller = Arc::new(Commanded::stopped(channels.len() - 1));
        Machine {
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
            channels,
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
            inputs: 0,
            controller,
            epochs: 0,
            config,
        }
    }

    /// The fixed inputs.
    pub(super) fn config(&self) -> &JobConfig {
        &self.config
    }

    /// The phase.
    pub(super) fn phase(&self) -> Phase {
        self.phase
    }

    /// The bridge's clock at the newest input of the current boot.
    pub(super) fn last_t_ms(&self) -> u64 {
        self.last_t_ms
    }

    /// The last seq taken, if any.
    pub(super) fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }

    /// The pass, the corrected distance into it, and the primary's corrected distance
    /// since the job began.
    pub(super) fn position(&self) -> (u32, f64, f64) {
        (
            self.pass,
            self.pass_distance_m(),
            self.corrected_total_m(self.config.implement.primary()),
        )
    }

    /// What the rate controller has now.
    pub(super) fn controller(&self) -> &Arc<Commanded> {
        &self.controller
    }

    /// A copy for a checkpoint: everything but the stays of passes before this one,
    /// which nothing changes any more (`Machine::restore` takes them back).
    pub(super) fn checkpoint(&mut self) -> (Machine, usize) {
        let pass = self.pass;
        let base = self
            .stays
            .iter()
            .rposition(|s| s.pass != pass)
            .map_or(0, |i| i + 1);
        let stays = std::mem::take(&mut self.stays);
        let mut copy = self.clone();
        copy.stays = stays[base..].to_vec();
        self.stays = stays;
        (copy, base)
    }

    /// A checkpoint's copy made whole again with the first `base` stays of `now`.
    pub(super) fn restore(mut copy: Machine, base: usize, now: &[Stay]) -> Machine {
        let tail = std::mem::take(&mut copy.stays);
        copy.stays = now[..base.min(now.len())].to_vec();
        copy.stays.extend(tail);
        copy
    }

    /// Feeds one input; answers whether it was taken (a repeated seq is not).
    pub(super) fn feed(&mut self, input: Input, events: &mut Vec<Event>) -> bool {
        if self.phase == Phase::Finished {
            return false;
        }
        match input {
            Input::Boot => {
                self.inputs += 1;
                self.epochs += 1;
                self.odometer.new_epoch();
                self.last_seq = Some(0);
                self.last_t_ms = 0;
                self.speed_window.clear();
            }
            Input::Sample(sample) => {
                if !self.accept_seq(Some(sample.seq), events) {
                    return false;
                }
                self.inputs += 1;
                self.sample(&sample, events);
            }
            Input::Key(press) => {
                if !self.accept_seq(press.seq, events) {
                    return false;
                }
                self.inputs += 1;
                self.key(press.key, events);
            }
        }
        true
    }

    /// Feeds an input without looking at its seq: a sample made up where a late key
    /// was pressed, or the late key itself, both placed before inputs with lower seqs.
    pub(super) fn feed_placed(&mut self, input: Input, events: &mut Vec<Event>) {
        if self.phase == Phase::Finished {
            return;
        }
        self.inputs += 1;
        match input {
            Input::Boot => {}
            Input::Sample(sample) => self.sample(&sample, events),
            Input::Key(press) => self.key(press.key, events),
        }
    }

    /// Warns that a key was not taken, and why.
    pub(super) fn ignore_key(&mut self, key: Key, reason: String, events: &mut Vec<Event>) {
        self.warn(Warning::KeyIgnored { key, reason }, false, events);
    }

    /// Takes a late key's seq where it arrived, after it was placed where it was pressed.
    pub(super) fn take_seq(&mut self, seq: Option<u64>, events: &mut Vec<Event>) {
        self.accept_seq(seq, events);
    }

    /// What the controller was given as a result of the input just taken: the job's own
    /// command, nothing new, or what a bridge reports it commanded. Each channel whose
    /// controller now has another rate than the job commands is held at it from here
    /// (from the start of a stay this input opened). Answers the check of a report, when
    /// it asks for one: whether the report differs from the job's own command, and that.
    pub(super) fn apply_control(&mut self, control: &Control) -> Option<(bool, Commanded)> {
        let ideal = self.commanded();
        let mut checked = None;
        let real = match control {
            Control::Followed => {
                if *self.controller == ideal {
                    self.controller.clone()
                } else {
                    Arc::new(ideal.clone())
                }
            }
            Control::Held => self.controller.clone(),
            Control::Reported { commanded, check } => {
                if *check {
                    checked = Some((**commanded != ideal, ideal.clone()));
                }
                commanded.clone()
            }
        };
        let delayed = self.delayed();
        let lands_ms = self.last_t_ms + self.delay_ms;
        let s_now = self.pass_distance_m();
        let input = self.inputs;
        for (ch, channel) in self.channels.iter_mut().enumerate() {
            let want = ideal.channel_value(ch);
            let got = real.channel_value(ch);
            let held = (got != want).then_some(got);
            if delayed {
                let target = held.unwrap_or(channel.ideal.target);
                channel.real.set(target, Some(lands_ms));
                continue;
            }
            let opened = channel.open.is_some_and(|o| o.opened == input);
            if opened {
                channel.stay_held = held;
            } else if held != channel.held && channel.open.is_some() {
                channel.held_changes.push((s_now, held));
            }
            channel.held = held;
        }
        self.controller = real;
        checked
    }

    /// How many boot epochs began, and the bridge's clock now: a moment of the stream.
    pub(super) fn clock(&self) -> (u64, u64) {
        (self.epochs, self.last_t_ms)
    }

    /// Ends the job: the open stay is closed and later inputs are not read.
    pub(super) fn finish(&mut self, events: &mut Vec<Event>) {
        if self.phase != Phase::Finished {
            self.close_stay(events);
            self.stop(events);
            self.phase = Phase::Finished;
            events.push(Event::Finished);
        }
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
            let open = channel.open.as_ref();
            channel
                .ideal
                .reach_ground(open, t_ms, s_now, self.last_sample, applying);
            channel
                .real
                .reach_ground(open, t_ms, s_now, self.last_sample, applying);
        }
    }

    /// With a metering delay, commands the rate of the place the implement will be at
    /// when it lands: `speed x delay` ahead (docs/method.md section 8). Ahead of the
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
                    channel.ideal.begin_pass();
                    channel.real.begin_pass();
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

    /// A `marker` press in a pass over a field with marks (docs/method.md section 7):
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
            for (at, _) in channel
                .ideal
                .changes
                .iter_mut()
                .chain(channel.real.changes.iter_mut())
            {
                *at = moved(*at);
            }
            for (at, _) in &mut channel.held_changes {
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
    /// in the column under its outer edge (docs/method.md section 2), a section in the column
    /// under its centre (docs/method.md section 9; left to right in the driving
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
    /// stay, marked refused, so that [`Machine::advance`] finds its far boundary; it raises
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
            let opened = self.inputs;
            let channel = &mut self.channels[ch];
            channel.open = Some(OpenStay {
                cell,
                from_m,
                rate,
                refused,
                opened,
            });
            channel.stay_held = channel.held;
            channel.held_changes.clear();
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
            let mut pieces = Vec::new();
            channel.pieces(&open, to_m, delayed, |p| pieces.push(p));
            if delayed {
                // What landed past this stay's end belongs to the next one.
                channel.ideal.close_at(to_m);
                channel.real.close_at(to_m);
            }
            channel.held_changes.clear();
            channel.stay_held = channel.held;
            if open.refused || !records {
                // Nothing was applied in a refused cell, so nothing of it is recorded.
                continue;
            }
            let (width, section) = (channel.width_m, channel.section);
            for Piece {
                from_m,
                to_m,
                rate,
                commanded,
            } in pieces
            {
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
                    commanded,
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
        if self.channels[ch].ideal.set(rate, lands_ms) && ch == 0 {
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

    /// The figures the live state and the command are made of, as computed: any may be
    /// non-finite here ([`Machine::state`] and [`Machine::commanded`] say 0 for those).
    fn figures(&self) -> Figures {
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
        let target = self.channels[0].ideal.target;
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
        Figures {
            raw_distance_m,
            distance_m,
            speed_m_s,
            target,
            flow,
            area_ha,
            amount_kg,
            in_pass: self.phase == Phase::Applying && all_finite,
        }
    }

    /// What the job commands now: the part of a command that says where and what to
    /// meter, for the whole implement and each section.
    pub(super) fn commanded(&self) -> Commanded {
        self.commanded_of(&self.figures())
    }

    fn commanded_of(&self, f: &Figures) -> Commanded {
        // A refused stay is the current cell but applies nothing.
        let whole = &self.channels[0];
        let cell = whole.open.map(|o| o.cell);
        let applying = f.in_pass && whole.open.is_some_and(|o| !o.refused);
        let sections = self.channels[1..]
            .iter()
            .map(|channel| {
                let applying = f.in_pass && channel.open.is_some_and(|o| !o.refused);
                let rate = channel.ideal.target;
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
        Commanded {
            applying,
            m: cell.map(|c| c.m),
            n: cell.map(|c| c.n),
            rate: if applying { f.target } else { 0.0 },
            sections,
        }
    }

    /// The live state.
    ///
    /// Every number in it is finite: one that would not be is stated as 0, and the job as
    /// not applying (see the module documentation).
    pub(super) fn state(&self) -> JobState {
        let f = self.figures();
        let commanded = self.commanded_of(&f);
        let controller = (*self.controller != commanded).then(|| (*self.controller).clone());
        let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
        JobState {
            phase: self.phase,
            pass: self.pass,
            direction: self.direction,
            applying: commanded.applying,
            raw_distance_m: finite(f.raw_distance_m),
            distance_m: finite(f.distance_m),
            m: commanded.m,
            n: commanded.n,
            rate: commanded.rate,
            unit: self.config.prescription.unit().to_string(),
            speed_m_s: finite(f.speed_m_s),
            flow_kg_min: if commanded.applying { f.flow } else { 0.0 },
            area_ha: finite(f.area_ha),
            amount_kg: finite(f.amount_kg),
            anchors: self.anchors,
            coefficient: finite(self.correction.coefficient()),
            uncertainty_m: finite(self.uncertainty_m()),
            sections: commanded.sections,
            controller,
            commands_checked: 0,
            commands_diverged: 0,
            late_keys: Vec::new(),
            warnings: self.warnings.clone(),
        }
    }
}

/// See [`Machine::figures`].
struct Figures {
    raw_distance_m: f64,
    distance_m: f64,
    speed_m_s: f64,
    target: f64,
    flow: f64,
    area_ha: f64,
    amount_kg: f64,
    /// In a pass, applying, with every figure finite.
    in_pass: bool,
}
