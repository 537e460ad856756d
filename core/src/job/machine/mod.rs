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
//!
//! Its parts: [`channel`] (a metering channel and its flows of rates), [`position`] (the
//! distances and what a sample does), [`keys`] and [`anchor`] (what the driver's keys do,
//! re-anchoring at marks among them), [`cells`] (cells entered and stays closed),
//! [`warnings`] and [`figures`] (what the job says of itself).

mod anchor;
mod cells;
mod channel;
mod figures;
mod keys;
mod meter;
mod position;
mod profile;
mod warnings;

use super::control::{Commanded, Control};
use super::{Event, Input, JobConfig, OffRate, Phase, SlipProfile, Stay, Warning, WarningSummary};
use crate::correction::Correction;
use crate::odometry::Odometer;
use crate::units::{Direction, Key, RateUnit};
use channel::Channel;
use profile::{Learned, Reckoning};
use std::collections::VecDeque;
use std::sync::Arc;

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
    /// What the last measured segment found, which the next pass starts with where the
    /// profile knows nothing.
    carried: Option<Correction>,
    /// The slip the passes measured between their anchors (docs/method.md section 13).
    learned: Learned,
    /// How this pass's raw metres become metres into it, from its last anchor.
    reckoning: Reckoning,
    /// The profile as the state shows it, for the current pass (the next while turning).
    profile: Option<Arc<SlipProfile>>,
    /// Anchors taken in this pass.
    anchors: u32,
    /// Whether this pass has warned `position_uncertain`.
    uncertain_warned: bool,
    /// The metering delay, ms (0: the rate on the ground is the commanded one at once).
    delay_ms: u64,
    /// What the prescription's unit is in kilograms (or litres) per hectare.
    unit: RateUnit,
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
    /// The stretches where the measured rate was off, oldest first.
    pub(super) off_rates: Vec<OffRate>,
    /// In a checkpoint's copy: how many of `off_rates` it stands for (it holds none).
    kept_off_rates: usize,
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
            learned: Learned::new(config.row_length_m()),
            reckoning: Reckoning::default(),
            profile: None,
            anchors: 0,
            uncertain_warned: false,
            delay_ms: (config.implement.metering_delay_s() * 1000.0).round() as u64,
            unit: config.prescription.rate_unit(),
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
            off_rates: Vec::new(),
            kept_off_rates: 0,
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
    /// which nothing changes any more, and the off-rate stretches and T50s, which only
    /// grow (`Machine::restore` takes them back from the machine it restores beside).
    pub(super) fn checkpoint(&mut self) -> (Machine, usize) {
        let pass = self.pass;
        let base = self
            .stays
            .iter()
            .rposition(|s| s.pass != pass)
            .map_or(0, |i| i + 1);
        let stays = std::mem::take(&mut self.stays);
        let off_rates = std::mem::take(&mut self.off_rates);
        let delays = self.meters_take_delays();
        let mut copy = self.clone();
        copy.stays = stays[base..].to_vec();
        copy.kept_off_rates = off_rates.len();
        self.stays = stays;
        self.off_rates = off_rates;
        self.meters_give_delays(delays);
        (copy, base)
    }

    /// A checkpoint's copy made whole again with the first `base` stays of `now`, and
    /// its off-rate stretches and T50s as they were when the copy was made.
    pub(super) fn restore(mut copy: Machine, base: usize, now: &Machine) -> Machine {
        let tail = std::mem::take(&mut copy.stays);
        copy.stays = now.stays[..base.min(now.stays.len())].to_vec();
        copy.stays.extend(tail);
        copy.off_rates = now.off_rates[..copy.kept_off_rates.min(now.off_rates.len())].to_vec();
        copy.meters_restore_delays(now);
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
                self.meters_boot();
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
        self.meters_commanded();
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
}
