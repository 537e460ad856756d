//! The meter sensor: what the metering drive put out, beside what the controller was
//! given (docs/method.md section 12). A metering channel with a meter keeps the points
//! of its pass (where the implement was, the meter's pulses, the product commanded so
//! far), from which a stay's pieces take their `measured_kg`, the last
//! [`OFF_RATE_MIN_M`] gives the measured rate and says whether it is off, and each
//! commanded change gives the time until the measured rate covered half of it (T50).

use super::Machine;
use crate::job::{
    Event, MAX_OFF_RATE_CELLS, MAX_OFF_RATES, METER_STOPPED_MS, OFF_RATE_MIN_M, OffRate,
    OffRateCause, Phase, Warning, WarningCode,
};
use crate::odometry::SensorId;
use std::collections::VecDeque;

/// The measured rate T50 is read from is taken over this long a window, centred on the
/// moment it is read at.
const T50_WINDOW_MS: u64 = 1_000;
/// A change whose half is not covered within this long gives no T50.
const T50_MAX_MS: u64 = 15_000;
/// A change smaller than this fraction of the larger rate gives no T50: the meter's
/// noise would be most of it.
const T50_MIN_CHANGE: f64 = 0.2;
/// The response time off-rate stretches are judged by is the median of this many of the
/// latest T50s: the drive as it is now.
const RESPONSE_OF: usize = 15;
/// The most T50s one job keeps.
const MAX_T50S: usize = 10_000;
/// `meter_stopped` is raised only where the commanded flow means at least this many
/// pulses in [`METER_STOPPED_MS`]: a meter turning slower than that is not seen to stop.
const STOPPED_MIN_PULSES: f64 = 3.0;
/// A meter starting from still (a pass begins, a pause ends) is missed only when it has
/// given no pulse this long after it was told to start (or the metering delay, when
/// longer): its dead time and lag come first.
const START_MS: u64 = 3_000;
/// A stretch is `meter_lag` when it lies within twice the response time after a
/// commanded change (and the window's travel): the meter follows, late. The response
/// time is the job's median T50 once it has measured a few, else the implement's
/// metering delay, or this many seconds when that is shorter.
const LAG_S: f64 = 2.0;
/// The most points a pass keeps; beyond it every other old point is dropped, which
/// coarsens the split of a very long stay's pulses, never their sum.
const MAX_POINTS: usize = 4_096;

/// The pass at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    t_ms: u64,
    /// Corrected metres into the pass.
    s: f64,
    /// The meter's pulses since the job began.
    pulses: f64,
    /// Product commanded since the pass began: the controller's rate over the ground.
    commanded_kg: f64,
}

/// A commanded change whose T50 is being looked for.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Change {
    t_ms: u64,
    from: f64,
    to: f64,
    /// The share of the change covered at the last moment read, and when that was.
    last: Option<(u64, f64)>,
}

/// An off stretch while it lasts.
#[derive(Debug, Clone, PartialEq)]
struct Run {
    from_m: f64,
    to_m: f64,
    /// Whether the measured rate was found off only within the response time of a
    /// commanded change each time.
    lagging: bool,
    from_pulses: f64,
    from_commanded_kg: f64,
    cells: Vec<[u32; 2]>,
}

/// One metering channel's meter. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct MeterWatch {
    pub(super) id: SensorId,
    /// This pass's points, oldest first: from before the open stay began and the last
    /// [`OFF_RATE_MIN_M`].
    points: VecDeque<Point>,
    /// `(t_ms, corrected metres since the job began, pulses)` of the last
    /// [`T50_MAX_MS`] and a window, across passes, within the boot.
    recent: VecDeque<(u64, f64, f64)>,
    /// The controller's rate for the channel now.
    commanded: f64,
    /// Where the channel began applying without a break (metres into the pass).
    applying_from: Option<f64>,
    /// When the meter last gave a pulse while applying (or applying began), and where.
    last_pulse: Option<(u64, f64)>,
    /// The index in `Machine::off_rates` of the standing `meter_stopped`.
    stopped: Option<usize>,
    run: Option<Run>,
    change: Option<Change>,
    /// The latest commanded change in this pass: where, metres into it.
    last_change_s: Option<f64>,
    /// The measured rate over the last [`OFF_RATE_MIN_M`], when the pass has gone that far
    /// applying.
    pub(super) rate: Option<f64>,
    /// Product measured in the stays so far.
    pub(super) measured_kg: f64,
    /// The T50s measured, seconds.
    pub(super) delays_s: Vec<f64>,
    /// The median of the latest [`RESPONSE_OF`] T50s, once there are three.
    response_s: Option<f64>,
    /// In a checkpoint's copy: how many of `delays_s` it stands for (it holds none).
    kept_delays: usize,
}

impl MeterWatch {
    pub(super) fn new(id: SensorId) -> MeterWatch {
        MeterWatch {
            id,
            points: VecDeque::new(),
            recent: VecDeque::new(),
            commanded: 0.0,
            applying_from: None,
            last_pulse: None,
            stopped: None,
            run: None,
            change: None,
            last_change_s: None,
            rate: None,
            measured_kg: 0.0,
            delays_s: Vec::new(),
            response_s: None,
            kept_delays: 0,
        }
    }

    /// The meter's pulses since the job began when the implement was `s` metres into the
    /// pass: those of the last point not past it, and a share of the next point's.
    pub(super) fn pulses_at(&self, s: f64) -> f64 {
        let i = self.points.partition_point(|p| p.s <= s);
        match (i.checked_sub(1).map(|j| self.points[j]), self.points.get(i)) {
            (Some(a), Some(b)) if b.s > a.s => {
                a.pulses + (b.pulses - a.pulses) * ((s - a.s) / (b.s - a.s))
            }
            (Some(a), _) => a.pulses,
            (None, Some(b)) => b.pulses,
            (None, None) => 0.0,
        }
    }

    /// The product commanded since the pass began when the implement was `s` metres
    /// into it (0 before the pass).
    fn commanded_kg_at(&self, s: f64) -> f64 {
        let i = self.points.partition_point(|p| p.s <= s);
        match (i.checked_sub(1).map(|j| self.points[j]), self.points.get(i)) {
            (Some(a), Some(b)) if b.s > a.s => {
                a.commanded_kg + (b.commanded_kg - a.commanded_kg) * ((s - a.s) / (b.s - a.s))
            }
            (Some(a), _) => a.commanded_kg,
            _ => 0.0,
        }
    }

    /// The metering system's response time as this job knows it: the median of its
    /// latest T50s once it has three, else the implement's metering delay or [`LAG_S`].
    fn response_s(&self, metering_delay_s: f64) -> f64 {
        self.response_s
            .unwrap_or_else(|| metering_delay_s.max(LAG_S))
    }

    /// Keeps a T50 just measured, and the response time the latest of them make.
    fn measured_t50(&mut self, t50_s: f64) {
        if self.delays_s.len() < MAX_T50S {
            self.delays_s.push(t50_s);
        }
        let n = self.delays_s.len();
        if n >= 3 {
            let latest = self.delays_s[n.saturating_sub(RESPONSE_OF)..].to_vec();
            self.response_s = crate::numeric::median(latest);
        }
    }

    /// The pass begins: its points start afresh.
    fn begin_pass(&mut self) {
        self.points.clear();
        self.applying_from = None;
        self.rate = None;
        self.run = None;
        self.last_change_s = None;
    }

    /// A new boot epoch: its clock cannot be set against the last one's.
    pub(super) fn boot(&mut self) {
        self.recent.clear();
        self.change = None;
        self.last_pulse = None;
    }

    fn push(&mut self, point: Point) {
        match self.points.back_mut() {
            // Standing still: the pulses stay with the place.
            Some(last) if last.s == point.s => *last = point,
            _ => self.points.push_back(point),
        }
    }

    /// Forgets the points no stay from `keep_from_m` and no window needs.
    fn prune(&mut self, keep_from_m: f64) {
        while self.points.get(1).is_some_and(|p| p.s <= keep_from_m) {
            self.points.pop_front();
        }
        if self.points.len() > MAX_POINTS {
            let keep = self.points.len() / 4;
            let old: Vec<Point> = self.points.drain(..self.points.len() - keep).collect();
            let mut thinned: VecDeque<Point> = old.iter().step_by(2).copied().collect();
            if old.last() != thinned.back() {
                thinned.push_back(*old.last().expect("old points"));
            }
            thinned.extend(self.points.drain(..));
            self.points = thinned;
        }
    }

    /// The T50 of the pending change, read at each recent moment half a window old:
    /// the first at which the measured rate has covered half the change.
    fn read_t50(&mut self, now_ms: u64, width_m: f64, kg_per_pulse: f64) {
        let Some(mut change) = self.change else {
            return;
        };
        let half = T50_WINDOW_MS / 2;
        let start = change.last.map_or(change.t_ms, |(t, _)| t + 1);
        let from = self.recent.partition_point(|p| p.0 < start);
        for i in from..self.recent.len() {
            let t = self.recent[i].0;
            if t + half > now_ms {
                break;
            }
            if t > change.t_ms + T50_MAX_MS {
                self.change = None;
                return;
            }
            let Some(rate) = self
                .windowed_rate(t, half, width_m)
                .map(|r| r * kg_per_pulse)
            else {
                continue;
            };
            let share = (rate - change.from) / (change.to - change.from);
            if share >= 0.5 {
                let crossed = match change.last {
                    Some((t0, s0)) if share > s0 => {
                        t0 as f64 + (t - t0) as f64 * ((0.5 - s0) / (share - s0))
                    }
                    _ => t as f64,
                };
                self.measured_t50(((crossed - change.t_ms as f64) / 1000.0).max(0.0));
                self.change = None;
                return;
            }
            change.last = Some((t, share));
        }
        self.change = Some(change);
    }

    /// The product per hectare the meter put out over `t - half ..= t + half` (in
    /// pulses; the caller's product per pulse makes it a rate), or `None` where the
    /// implement hardly moved.
    fn windowed_rate(&self, t: u64, half: u64, width_m: f64) -> Option<f64> {
        let (d0, p0) = self.recent_at(t.saturating_sub(half))?;
        let (d1, p1) = self.recent_at(t + half)?;
        let area_ha = (d1 - d0) * width_m / 10_000.0;
        (area_ha > 1e-7).then(|| (p1 - p0) / area_ha)
    }

    /// The distance and pulses at `t`, between the recent moments around it.
    fn recent_at(&self, t: u64) -> Option<(f64, f64)> {
        let i = self.recent.partition_point(|p| p.0 <= t);
        let a = self.recent.get(i.checked_sub(1)?)?;
        let Some(b) = self.recent.get(i) else {
            return (a.0 == t).then_some((a.1, a.2));
        };
        let k = (t - a.0) as f64 / (b.0 - a.0) as f64;
        Some((a.1 + (b.1 - a.1) * k, a.2 + (b.2 - a.2) * k))
    }
}

/// Where the implement is at a sample, and what the meter's channel is.
struct At {
    t_ms: u64,
    s: f64,
    cell: Option<[u32; 2]>,
    width_m: f64,
    section: Option<u32>,
    pass: u32,
    kg_per_pulse: f64,
    speed_m_s: f64,
    off_rate: f64,
    /// How long a meter starting from still may take to give its first pulse.
    start_ms: u64,
    /// The implement's metering delay, seconds.
    metering_delay_s: f64,
}

/// What a sample found of a meter while its channel applies.
enum Checked {
    /// Nothing to tell.
    Steady,
    /// A stopped meter gave pulses again.
    Resumed,
    /// The meter stopped: the stretch so far.
    Stopped(OffRate),
    /// It is still stopped: the stretch at this index of `Machine::off_rates` grows.
    StillStopped(usize),
    /// The measured rate is back within the off-rate fraction.
    Back,
}

impl MeterWatch {
    /// A sample while the channel applies at its commanded rate (after [`Self::push`]
    /// took the sample's point): whether the meter stopped, and whether the measured
    /// rate over the last [`OFF_RATE_MIN_M`] is off. `next` is the index the stretch of
    /// a newly stopped meter gets.
    fn check(&mut self, at: &At, next: usize) -> Checked {
        let from = *self.applying_from.get_or_insert(at.s);
        let now = *self.points.back().expect("a point at this sample");
        let moved = self
            .points
            .iter()
            .rev()
            .nth(1)
            .is_some_and(|p| now.pulses > p.pulses);
        if moved {
            self.last_pulse = Some((at.t_ms, at.s));
        } else if self.last_pulse.is_none() {
            // The meter starts: it has its response time to turn before it is missed.
            let allowance = at.start_ms.saturating_sub(METER_STOPPED_MS);
            self.last_pulse = Some((at.t_ms + allowance, at.s));
        }
        let (since_ms, since_m) = self.last_pulse.expect("set above");
        if let Some(i) = self.stopped {
            if !moved {
                return Checked::StillStopped(i);
            }
            self.stopped = None;
            self.run = None;
            return Checked::Resumed;
        }
        let expected = self.commanded * at.width_m * at.speed_m_s / 10_000.0 / at.kg_per_pulse
            * (METER_STOPPED_MS as f64 / 1000.0);
        if at.t_ms.saturating_sub(since_ms) >= METER_STOPPED_MS && expected >= STOPPED_MIN_PULSES {
            self.run = None;
            self.stopped = Some(next);
            return Checked::Stopped(OffRate {
                pass: at.pass,
                section: at.section,
                from_m: since_m,
                to_m: at.s,
                cells: at.cell.into_iter().collect(),
                cause: OffRateCause::MeterStopped,
                rate: self.commanded,
                measured_rate: 0.0,
            });
        }
        // The measured rate over the last few metres, and whether it is off.
        let j = self
            .points
            .partition_point(|p| p.s <= at.s - OFF_RATE_MIN_M);
        let start = match j.checked_sub(1).map(|j| self.points[j]) {
            Some(start) if start.s >= from => start,
            _ => {
                self.rate = None;
                return Checked::Steady;
            }
        };
        let area_ha = (at.s - start.s) * at.width_m / 10_000.0;
        let measured = (now.pulses - start.pulses) * at.kg_per_pulse / area_ha;
        let target = (now.commanded_kg - start.commanded_kg) / area_ha;
        self.rate = Some(measured);
        if !(target > 0.0 && (measured / target - 1.0).abs() > at.off_rate) {
            return Checked::Back;
        }
        // Lag: off within twice the response time (and the window's travel) of the
        // latest commanded change.
        let reach_m =
            2.0 * self.response_s(at.metering_delay_s) * at.speed_m_s.max(0.0) + OFF_RATE_MIN_M;
        let run = self.run.get_or_insert_with(|| Run {
            from_m: start.s,
            to_m: at.s,
            lagging: true,
            from_pulses: start.pulses,
            from_commanded_kg: start.commanded_kg,
            cells: Vec::new(),
        });
        run.to_m = at.s;
        run.lagging &= self.last_change_s.is_some_and(|c| at.s - c <= reach_m);
        if let Some(cell) = at.cell
            && run.cells.last() != Some(&cell)
            && run.cells.len() < MAX_OFF_RATE_CELLS
        {
            run.cells.push(cell);
        }
        Checked::Steady
    }
}

impl Machine {
    /// What a pulse of the job's meters is worth in rate over area, when it has any
    /// measured figures: the catch test's kilograms (or litres) a pulse in the
    /// prescription's unit times hectares, so that pulses over hectares are a rate in
    /// that unit (kilograms a pulse itself for `kg/ha`).
    pub(super) fn kg_per_pulse(&self) -> Option<f64> {
        let kg = self.config.metering.kg_per_pulse?;
        Some(kg / self.unit.metric_rate(1.0))
    }

    /// The stretch `from_m..to_m` of the open stay of channel `ch`: what its meter
    /// measured there, and that per hectare of `area_ha`.
    pub(super) fn measured(
        &self,
        ch: usize,
        from_m: f64,
        to_m: f64,
        area_ha: f64,
    ) -> (Option<f64>, Option<f64>) {
        let (Some(watch), Some(kg_per_pulse)) = (&self.channels[ch].meter, self.kg_per_pulse())
        else {
            return (None, None);
        };
        let per_area = (watch.pulses_at(to_m) - watch.pulses_at(from_m)).max(0.0) * kg_per_pulse;
        let rate = (area_ha > 0.0).then(|| per_area / area_ha);
        (Some(self.unit.amount(per_area, 1.0)), rate)
    }

    /// Takes every meter's T50s out, for a checkpoint's copy to be made without them.
    pub(super) fn meters_take_delays(&mut self) -> Vec<Vec<f64>> {
        self.channels
            .iter_mut()
            .map(|c| {
                c.meter.as_mut().map_or_else(Vec::new, |w| {
                    let delays = std::mem::take(&mut w.delays_s);
                    w.kept_delays = delays.len();
                    delays
                })
            })
            .collect()
    }

    /// Gives the T50s [`Machine::meters_take_delays`] took back.
    pub(super) fn meters_give_delays(&mut self, delays: Vec<Vec<f64>>) {
        for (channel, delays) in self.channels.iter_mut().zip(delays) {
            if let Some(watch) = channel.meter.as_mut() {
                watch.delays_s = delays;
            }
        }
    }

    /// A checkpoint's copy takes its T50s back from `now`: the first of them, as many as
    /// it had.
    pub(super) fn meters_restore_delays(&mut self, now: &Machine) {
        for (channel, later) in self.channels.iter_mut().zip(&now.channels) {
            if let (Some(watch), Some(later)) = (channel.meter.as_mut(), later.meter.as_ref()) {
                let kept = watch.kept_delays.min(later.delays_s.len());
                watch.delays_s = later.delays_s[..kept].to_vec();
            }
        }
    }

    /// A pass begins: every meter's points start afresh.
    pub(super) fn meters_begin_pass(&mut self) {
        let t_ms = self.last_t_ms;
        for channel in &mut self.channels {
            let Some(watch) = channel.meter.as_mut() else {
                continue;
            };
            watch.begin_pass();
            watch.push(Point {
                t_ms,
                s: 0.0,
                pulses: self.odometer.pulses(watch.id) as f64,
                commanded_kg: 0.0,
            });
        }
    }

    /// A new boot epoch.
    pub(super) fn meters_boot(&mut self) {
        for watch in self.channels.iter_mut().filter_map(|c| c.meter.as_mut()) {
            watch.boot();
        }
    }

    /// Notes what the controller was just given: a change of a metered channel's rate
    /// starts the wait for its T50.
    pub(super) fn meters_commanded(&mut self) {
        let t_ms = self.last_t_ms;
        let s = self.pass_distance_m();
        let measured = self.kg_per_pulse().is_some();
        for ch in 0..self.channels.len() {
            let rate = self.controller.channel_value(ch);
            let Some(watch) = self.channels[ch].meter.as_mut() else {
                continue;
            };
            if rate == watch.commanded {
                continue;
            }
            let (from, to) = (watch.commanded, rate);
            watch.commanded = rate;
            watch.last_change_s = Some(s);
            let big = (to - from).abs() >= T50_MIN_CHANGE * from.abs().max(to.abs());
            watch.change =
                (measured && big && from.is_finite() && to.is_finite()).then_some(Change {
                    t_ms,
                    from,
                    to,
                    last: None,
                });
        }
    }

    /// Reads every meter at a sample: before the stays are brought up to it, so that a
    /// stay closing at a boundary the sample crossed finds the pulses on both sides.
    pub(super) fn meters_sample(&mut self, t_ms: u64) {
        let Some(kg_per_pulse) = self.kg_per_pulse() else {
            return;
        };
        let s = self.pass_distance_m();
        let total_m = self.corrected_total_m(self.config.implement.primary());
        let in_pass = matches!(self.phase, Phase::Applying | Phase::Paused) && s.is_finite();
        for ch in 0..self.channels.len() {
            let Some(id) = self.channels[ch].meter.as_ref().map(|w| w.id) else {
                continue;
            };
            let pulses = self.odometer.pulses(id) as f64;
            let width_m = self.channels[ch].width_m;
            let watch = self.channels[ch].meter.as_mut().expect("a meter");
            if total_m.is_finite() {
                watch.recent.push_back((t_ms, total_m, pulses));
                while watch
                    .recent
                    .front()
                    .is_some_and(|p| p.0 + T50_MAX_MS + 2 * T50_WINDOW_MS < t_ms)
                {
                    watch.recent.pop_front();
                }
            }
            watch.read_t50(t_ms, width_m, kg_per_pulse);
            if !in_pass {
                continue;
            }
            let commanded_kg = watch.points.back().map_or(0.0, |p| {
                p.commanded_kg + (s - p.s).max(0.0) * width_m / 10_000.0 * watch.commanded
            });
            watch.push(Point {
                t_ms,
                s,
                pulses,
                commanded_kg,
            });
        }
    }

    /// After the stays are brought up to a sample: each metered channel's measured rate
    /// over the last [`OFF_RATE_MIN_M`], whether its meter stopped, and whether the rate
    /// is off.
    pub(super) fn meters_check(&mut self, t_ms: u64, events: &mut Vec<Event>) {
        let Some(kg_per_pulse) = self.kg_per_pulse() else {
            return;
        };
        let speed_m_s = self.speed_m_s();
        let s = self.pass_distance_m();
        for ch in 0..self.channels.len() {
            if self.channels[ch].meter.is_none() {
                continue;
            }
            let applying = self.phase == Phase::Applying
                && self.channels[ch].open.is_some_and(|o| !o.refused)
                && s.is_finite();
            let commanded = self.channels[ch]
                .meter
                .as_ref()
                .map_or(0.0, |w| w.commanded);
            if !applying || commanded <= 0.0 {
                self.meter_idle(ch, events);
                continue;
            }
            let cell = self.channels[ch].open.map(|o| [o.cell.m, o.cell.n]);
            let channel = &mut self.channels[ch];
            let at = At {
                t_ms,
                s,
                cell,
                width_m: channel.width_m,
                section: channel.section,
                pass: self.pass,
                kg_per_pulse,
                speed_m_s,
                off_rate: self.config.metering.off_rate,
                start_ms: self.delay_ms.max(START_MS),
                metering_delay_s: self.config.implement.metering_delay_s(),
            };
            let watch = channel.meter.as_mut().expect("a meter");
            match watch.check(&at, self.off_rates.len()) {
                Checked::Steady => {}
                Checked::Resumed => self.clear(WarningCode::OffRate, events),
                Checked::Stopped(off) => {
                    if self.off_rates.len() < MAX_OFF_RATES {
                        self.off_rates.push(off.clone());
                    }
                    self.warn(Warning::OffRate(off), true, events);
                }
                Checked::StillStopped(i) => {
                    if let Some(off) = self.off_rates.get_mut(i) {
                        off.to_m = s;
                        if let Some(cell) = cell
                            && off.cells.last() != Some(&cell)
                            && off.cells.len() < MAX_OFF_RATE_CELLS
                        {
                            off.cells.push(cell);
                        }
                        let off = off.clone();
                        self.restate(Warning::OffRate(off));
                    }
                }
                Checked::Back => self.end_run(ch, events),
            }
        }
    }

    /// Channel `ch` stopped applying (or its rate is 0): a standing `meter_stopped`
    /// clears, an off stretch ends, and its next applying starts afresh.
    pub(super) fn meter_idle(&mut self, ch: usize, events: &mut Vec<Event>) {
        self.end_run(ch, events);
        let Some(watch) = self.channels[ch].meter.as_mut() else {
            return;
        };
        watch.applying_from = None;
        watch.last_pulse = None;
        watch.rate = None;
        if watch.stopped.take().is_some() {
            self.clear(WarningCode::OffRate, events);
        }
    }

    /// Ends channel `ch`'s off stretch, warning of it when it was long enough.
    fn end_run(&mut self, ch: usize, events: &mut Vec<Event>) {
        let Some(kg_per_pulse) = self.kg_per_pulse() else {
            return;
        };
        let width_m = self.channels[ch].width_m;
        let Some(watch) = self.channels[ch].meter.as_mut() else {
            return;
        };
        let Some(run) = watch.run.take() else {
            return;
        };
        if run.to_m - run.from_m <= OFF_RATE_MIN_M {
            return;
        }
        let area_ha = (run.to_m - run.from_m) * width_m / 10_000.0;
        let end = watch.pulses_at(run.to_m);
        let measured_rate = (end - run.from_pulses).max(0.0) * kg_per_pulse / area_ha;
        let rate = (watch.commanded_kg_at(run.to_m) - run.from_commanded_kg) / area_ha;
        let lagging = run.lagging;
        let cause = if lagging {
            OffRateCause::MeterLag
        } else if measured_rate < rate {
            OffRateCause::MeterLow
        } else {
            OffRateCause::MeterHigh
        };
        let off = OffRate {
            pass: self.pass,
            section: self.channels[ch].section,
            from_m: run.from_m,
            to_m: run.to_m,
            cells: run.cells,
            cause,
            rate,
            measured_rate,
        };
        if self.off_rates.len() < MAX_OFF_RATES {
            self.off_rates.push(off.clone());
        }
        self.warn(Warning::OffRate(off), false, events);
    }

    /// Every metered channel stopped applying: a pass ended, a pause, the job finished.
    pub(super) fn meters_idle(&mut self, events: &mut Vec<Event>) {
        for ch in 0..self.channels.len() {
            self.meter_idle(ch, events);
        }
    }

    /// The product measured in the stays so far, with the open stays' part up to `s`.
    pub(super) fn measured_total_kg(&self, s: f64) -> Option<f64> {
        self.kg_per_pulse()?;
        let mut total = None;
        for ch in (0..self.channels.len()).filter(|&ch| self.records(ch)) {
            let channel = &self.channels[ch];
            let Some(watch) = &channel.meter else {
                continue;
            };
            let open = channel.open.filter(|o| !o.refused).map_or(0.0, |o| {
                self.measured(ch, o.from_m, s, 0.0).0.unwrap_or(0.0)
            });
            *total.get_or_insert(0.0) += watch.measured_kg + open;
        }
        total
    }

    /// The T50s every meter measured, seconds, in the order measured per meter.
    pub(in crate::job) fn measured_delays_s(&self) -> Vec<f64> {
        self.channels
            .iter()
            .filter_map(|c| c.meter.as_ref())
            .flat_map(|w| w.delays_s.iter().copied())
            .collect()
    }

    /// Forgets the points no open stay and no window needs.
    pub(super) fn meters_prune(&mut self) {
        let s = self.pass_distance_m();
        for channel in &mut self.channels {
            let keep_from = channel
                .open
                .map_or(s, |o| o.from_m)
                .min(s - OFF_RATE_MIN_M)
                .min(
                    channel
                        .meter
                        .as_ref()
                        .and_then(|w| w.run.as_ref())
                        .map_or(f64::INFINITY, |r| r.to_m),
                );
            if let Some(watch) = channel.meter.as_mut() {
                watch.prune(keep_from);
            }
        }
    }
}
