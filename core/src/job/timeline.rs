//! [`Job`]: the state machine with its recent past, so that a key that reaches the job
//! after the implement has moved on is placed where it was pressed.
//!
//! A key carries the bridge's clock of the moment it was pressed (`t_ms`). One from the
//! bridge's own keypad is there at once; one pressed on the cab page while the phone's
//! link was down reaches the job later, behind samples taken after it. Such a key is
//! *late*: the job goes back to the last checkpoint before it, takes again the inputs up
//! to the moment of the press, a sample made up there (each count interpolated between
//! the samples either side), then the key, then the inputs after it. The commands already
//! given stand: those inputs are taken again with what the controller really had, so the
//! record says what was put down where, as the key now places it, and marks as not
//! commanded what the job would not have commanded had the key come in time.
//!
//! Checkpoints are taken every [`CHECKPOINT_EVERY_MS`] of the bridge's clock and kept for
//! [`HISTORY_MS`]; a key later than that is not placed (`key_ignored`). Nothing crosses
//! a boot epoch: the clocks of two boots cannot be compared. Everything here is a
//! function of the inputs and their order, so every copy of a job fed the same inputs
//! does the same.
//!
//! The check of a bridge's reports lives here too, outside the machine: a report is
//! checked once, where its message arrives, and going back for a late key must not
//! forget that one differed.

use super::control::{Commanded, Control, command_of};
use super::machine::Machine;
use super::{
    DIVERGED_EVERY_MS, Event, Input, JobConfig, JobState, KeyPress, LateKey, Phase, Sample, Stay,
    Warning, WarningSummary,
};
use crate::odometry::SensorCounts;
use crate::units::PulseCount;
use crate::wire::Command;
use std::collections::VecDeque;
use std::sync::Arc;

/// How far back in the bridge's clock a late key can be placed.
pub const HISTORY_MS: u64 = 180_000;
/// How often a checkpoint is taken, in the bridge's clock.
pub const CHECKPOINT_EVERY_MS: u64 = 20_000;
/// The most late keys the state lists.
const LATE_KEYS_KEPT: usize = 8;

/// One input as the job took it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fed {
    /// Taken with its seq.
    Taken(Input),
    /// Taken without its seq, placed before inputs with lower ones: a sample made up
    /// where a late key was pressed, or that key.
    Placed(Input),
    /// A late key's seq, taken where the key arrived.
    Arrived(Option<u64>),
}

/// A step of the history: what was taken, and what the controller had after it.
#[derive(Debug, Clone)]
struct Step {
    fed: Fed,
    controller: Arc<Commanded>,
}

impl Step {
    /// The bridge's clock of the step's input; an arrival has none of its own.
    fn t_ms(&self) -> Option<u64> {
        match self.fed {
            Fed::Taken(input) | Fed::Placed(input) => match input {
                Input::Sample(s) => Some(s.t_ms),
                Input::Key(k) => Some(k.t_ms),
                Input::Boot => None,
            },
            Fed::Arrived(_) => None,
        }
    }

    fn sample(&self) -> Option<Sample> {
        match self.fed {
            Fed::Taken(Input::Sample(s)) | Fed::Placed(Input::Sample(s)) => Some(s),
            _ => None,
        }
    }
}

/// The machine as it was before step `index`.
#[derive(Debug, Clone)]
struct Checkpoint {
    index: u64,
    t_ms: u64,
    machine: Machine,
    /// How many of the record's stays (those of earlier passes) the copy left out.
    stays_base: usize,
}

/// The checkpoints and the steps since the oldest.
#[derive(Debug, Clone, Default)]
struct History {
    checkpoints: VecDeque<Checkpoint>,
    steps: VecDeque<Step>,
    /// The index of `steps[0]`.
    base: u64,
}

impl History {
    fn next_index(&self) -> u64 {
        self.base + self.steps.len() as u64
    }

    /// Starts again from `machine` (a new job, or a new boot epoch).
    fn reset(&mut self, machine: &mut Machine) {
        self.base = self.next_index();
        self.steps.clear();
        self.checkpoints.clear();
        self.checkpoint(machine, 0);
    }

    fn checkpoint(&mut self, machine: &mut Machine, t_ms: u64) {
        let (machine, stays_base) = machine.checkpoint();
        self.checkpoints.push_back(Checkpoint {
            index: self.next_index(),
            t_ms,
            machine,
            stays_base,
        });
    }

    /// Whether a sample at `t_ms` is due a checkpoint before it.
    fn due(&self, t_ms: u64) -> bool {
        self.checkpoints
            .back()
            .is_none_or(|c| t_ms >= c.t_ms + CHECKPOINT_EVERY_MS)
    }

    /// Drops what no key can reach back to any more: keeps the newest checkpoint at or
    /// before `newest - HISTORY_MS`.
    fn trim(&mut self, newest_ms: u64) {
        while self
            .checkpoints
            .get(1)
            .is_some_and(|c| c.t_ms + HISTORY_MS <= newest_ms)
        {
            self.checkpoints.pop_front();
            let keep_from = self.checkpoints[0].index;
            while self.base < keep_from {
                self.steps.pop_front();
                self.base += 1;
            }
        }
    }
}

/// A job: the state machine that turns a bridge's samples and the driver's keys into the
/// current cell, the command and the as-applied record. See the module documentation of
/// [`crate::job`] for the machine and of this module for late keys.
#[derive(Debug, Clone)]
pub struct Job {
    machine: Machine,
    history: History,
    late: VecDeque<LateKey>,
    reports: Reports,
}

/// What the check of a bridge's reports found.
#[derive(Debug, Clone, Default)]
struct Reports {
    checked: u64,
    diverged: u64,
    /// The `command_diverged` warning, once one was raised.
    warning: Option<WarningSummary>,
    /// When it was last raised: a moment of the stream ([`Machine::clock`]).
    raised_at: Option<(u64, u64)>,
}

impl Job {
    /// A job waiting at the headland for its first `pass_start`.
    pub fn new(config: JobConfig) -> Job {
        let mut machine = Machine::new(config);
        let mut history = History::default();
        history.reset(&mut machine);
        Job {
            machine,
            history,
            late: VecDeque::new(),
            reports: Reports::default(),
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
        self.machine.config()
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.machine.phase()
    }

    /// The stretches where the measured rate was off the commanded one, oldest first
    /// (at most [`super::MAX_OFF_RATES`]; the `off_rate` warning counts them all).
    pub fn off_rates(&self) -> &[super::OffRate] {
        &self.machine.off_rates
    }

    /// The metering system's response times this job measured, seconds: at each
    /// commanded change, the time until the measured rate covered half of it (T50).
    pub fn measured_delays_s(&self) -> Vec<f64> {
        self.machine.measured_delays_s()
    }

    /// The as-applied record so far: every closed stay, in order.
    pub fn stays(&self) -> &[Stay] {
        &self.machine.stays
    }

    /// What the job commands now.
    pub fn commanded(&self) -> Commanded {
        self.machine.commanded()
    }

    /// What the rate controller has now, as far as the job was told.
    pub fn controller(&self) -> &Commanded {
        self.machine.controller()
    }

    /// The full command for the rate controller now, answering message `seq`.
    pub fn command(&self, job_id: i64, seq: u64) -> Command {
        command_of(job_id, seq, &self.state())
    }

    /// The live state.
    pub fn state(&self) -> JobState {
        let mut state = self.machine.state();
        state.late_keys = self.late.iter().cloned().collect();
        state.commands_checked = self.reports.checked;
        state.commands_diverged = self.reports.diverged;
        state.warnings.extend(self.reports.warning.clone());
        state
    }

    /// Feeds one input whose command went to the controller (the job runs where the
    /// controller is) and answers what it changed.
    pub fn feed(&mut self, input: Input) -> Vec<Event> {
        self.feed_with(input, &Control::Followed)
    }

    /// Feeds one input, with what the controller got as a result of it, and answers what
    /// it changed. A late key answers [`Event::KeyPlaced`] and the events of the key
    /// itself; the events of the inputs taken again are not repeated (read the record
    /// again with [`Job::stays`]).
    pub fn feed_with(&mut self, input: Input, control: &Control) -> Vec<Event> {
        let mut events = Vec::new();
        if self.machine.phase() == Phase::Finished {
            return events;
        }
        match input {
            Input::Boot => {
                if self.machine.feed(Input::Boot, &mut events) {
                    self.machine.apply_control(&Control::Held);
                }
                self.history.reset(&mut self.machine);
            }
            Input::Key(press) if press.t_ms < self.machine.last_t_ms() => {
                if let (Some(seq), Some(last)) = (press.seq, self.machine.last_seq())
                    && seq <= last
                {
                    return events;
                }
                self.late_key(press, control, &mut events);
            }
            input => self.take(Fed::Taken(input), control, &mut events),
        }
        events
    }

    /// Ends the job: the open stay is closed and later inputs are not read.
    pub fn finish(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        self.machine.finish(&mut events);
        events
    }

    /// Takes one step, with a checkpoint before it when one is due.
    fn take(&mut self, fed: Fed, control: &Control, events: &mut Vec<Event>) {
        if let Fed::Taken(Input::Sample(s)) | Fed::Placed(Input::Sample(s)) = fed
            && self.history.due(s.t_ms)
        {
            self.history.checkpoint(&mut self.machine, s.t_ms);
        }
        let taken = match fed {
            Fed::Taken(input) => self.machine.feed(input, events),
            Fed::Placed(input) => {
                self.machine.feed_placed(input, events);
                true
            }
            Fed::Arrived(seq) => {
                self.machine.take_seq(seq, events);
                true
            }
        };
        if !taken {
            return;
        }
        if let Some((diverged, own)) = self.machine.apply_control(control) {
            self.check(diverged, own, events);
        }
        self.history.steps.push_back(Step {
            fed,
            controller: self.machine.controller().clone(),
        });
        self.history.trim(self.machine.last_t_ms());
    }

    /// Places a key pressed at `press.t_ms`, behind the newest sample (see the module
    /// documentation).
    fn late_key(&mut self, press: KeyPress, control: &Control, events: &mut Vec<Event>) {
        let arrived_ms = self.machine.last_t_ms();
        let (_, _, total_then) = self.machine.position();
        let Some(at) = self
            .history
            .checkpoints
            .iter()
            .rposition(|c| c.t_ms <= press.t_ms)
        else {
            let late_s = (arrived_ms - press.t_ms) / 1000;
            self.machine.ignore_key(
                press.key,
                format!(
                    "pressed {late_s} s before it reached the job, longer than the {} s a key can be placed back: press it again",
                    HISTORY_MS / 1000
                ),
                events,
            );
            self.take(Fed::Arrived(press.seq), control, events);
            return;
        };
        let checkpoint = self.history.checkpoints[at].clone();
        let from = (checkpoint.index - self.history.base) as usize;
        let steps: Vec<Step> = self.history.steps.drain(from..).collect();
        self.history.checkpoints.truncate(at + 1);
        self.machine = Machine::restore(checkpoint.machine, checkpoint.stays_base, &self.machine);
        // The steps before the press go again as they went; so do those after it.
        let mut again = Vec::new();
        let mut steps = steps.into_iter().peekable();
        let mut before: Option<Sample> = None;
        let mut last_t = None;
        while let Some(step) = steps.peek() {
            let t = step.t_ms().or(last_t);
            if t.is_some_and(|t| t > press.t_ms) {
                break;
            }
            last_t = t;
            before = step.sample().or(before);
            let step = steps.next().expect("peeked");
            self.take_again(&step, &mut again);
        }
        let after = steps.clone().find_map(|s| s.sample());
        if let (Some(a), Some(b)) = (before, after)
            && a.t_ms < press.t_ms
            && press.t_ms < b.t_ms
        {
            let made_up = Sample {
                seq: a.seq,
                t_ms: press.t_ms,
                counts: interpolate(&a, &b, press.t_ms),
            };
            let stood = Control::Reported {
                commanded: self.machine.controller().clone(),
                check: false,
            };
            self.take(Fed::Placed(Input::Sample(made_up)), &stood, &mut again);
        }
        let (pass, distance_m, total_at) = self.machine.position();
        let stood = Control::Reported {
            commanded: self.machine.controller().clone(),
            check: false,
        };
        let placed = KeyPress { seq: None, ..press };
        self.take(Fed::Placed(Input::Key(placed)), &stood, events);
        for step in steps {
            self.take_again(&step, &mut again);
        }
        let late = LateKey {
            key: press.key,
            pass,
            distance_m: finite(distance_m),
            late_ms: arrived_ms - press.t_ms,
            late_m: finite((total_then - total_at).max(0.0)),
        };
        if self.late.len() == LATE_KEYS_KEPT {
            self.late.pop_front();
        }
        self.late.push_back(late.clone());
        events.push(Event::KeyPlaced(late));
        self.take(Fed::Arrived(press.seq), control, events);
    }

    /// Counts a checked report, and warns `command_diverged` for one that differs, at
    /// most once a minute of the bridge's clock (the count says how many did).
    fn check(&mut self, diverged: bool, own: super::Commanded, events: &mut Vec<Event>) {
        self.reports.checked += 1;
        if !diverged {
            return;
        }
        self.reports.diverged += 1;
        let now = self.machine.clock();
        if let Some(w) = &mut self.reports.warning {
            w.count = self.reports.diverged;
        }
        if self
            .reports
            .raised_at
            .is_some_and(|(epoch, t)| epoch == now.0 && now.1 < t + DIVERGED_EVERY_MS)
        {
            return;
        }
        self.reports.raised_at = Some(now);
        let warning = Warning::CommandDiverged {
            seq: self.machine.last_seq().unwrap_or(0),
            bridge: Box::new(self.machine.controller().as_ref().clone()),
            server: Box::new(own),
        };
        self.reports.warning = Some(WarningSummary {
            code: warning.code(),
            count: self.reports.diverged,
            active: false,
            latest: warning.clone(),
        });
        events.push(Event::Warned(warning));
    }

    /// Takes a step again, with what the controller had after it the first time.
    fn take_again(&mut self, step: &Step, events: &mut Vec<Event>) {
        let stood = Control::Reported {
            commanded: step.controller.clone(),
            check: false,
        };
        self.take(step.fed, &stood, events);
    }
}

fn finite(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// The counts at `t_ms` between samples `a` and `b`, each sensor's interpolated (rounded
/// down) where both have it, else `a`'s.
fn interpolate(a: &Sample, b: &Sample, t_ms: u64) -> SensorCounts {
    let span = (b.t_ms - a.t_ms) as f64;
    let part = (t_ms - a.t_ms) as f64 / span;
    let mut counts = a.counts;
    for (slot, (from, to)) in counts.0.iter_mut().zip(a.counts.0.iter().zip(&b.counts.0)) {
        if let (Some(from), Some(to)) = (from, to) {
            let pulses = (f64::from(to.since(*from)) * part).floor() as u32;
            *slot = Some(PulseCount(from.0.wrapping_add(pulses)));
        }
    }
    counts
}
