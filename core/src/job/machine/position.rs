//! Where the implement is: the distances the pulses give, what each sample does (the
//! rates landing after the metering delay, the commands ahead of the implement, the
//! speed, the uncertainty since the last anchor), and the cross-check of the secondary
//! sensors against the primary.

use super::Machine;
use crate::job::{
    CHECKPOINT_SPACING_M, DISAGREEMENT_CLEAR, DISAGREEMENT_RAISE, DISAGREEMENT_WINDOW_M, Event,
    Phase, SPEED_WINDOW_MS, Sample, Warning, WarningCode,
};
use crate::odometry::SensorId;
use crate::units::Direction;

impl Machine {
    pub(super) fn primary_raw_total_m(&self) -> f64 {
        self.odometer
            .raw_m(&self.config.implement, self.config.implement.primary())
    }

    pub(super) fn corrected_total_m(&self, id: SensorId) -> f64 {
        self.config
            .correction(id)
            .apply(self.odometer.raw_m(&self.config.implement, id))
    }

    /// The primary's raw distance since the pass began; 0 outside a pass.
    pub(super) fn pass_raw_m(&self) -> f64 {
        match self.phase {
            Phase::Applying | Phase::Paused => self.primary_raw_total_m() - self.pass_start_raw_m,
            _ => 0.0,
        }
    }

    /// `S`: the corrected distance since the pass began — the last anchor's, plus the raw
    /// metres since, corrected at each place by the slip profile where it knows the place
    /// and by the factor in force elsewhere (without marks and a profile: the
    /// calibration's, from the pass start, as the study has it).
    pub(super) fn pass_distance_m(&self) -> f64 {
        match self.phase {
            Phase::Applying | Phase::Paused => self.reckoning.distance_m(self.pass_raw_m()),
            _ => 0.0,
        }
    }

    /// The primary's coefficient in force here: the profile's where it knows the place.
    pub(super) fn coefficient_now(&self) -> f64 {
        match self.phase {
            Phase::Applying | Phase::Paused => self
                .reckoning
                .slip_at(self.pass_raw_m())
                .unwrap_or_else(|| self.correction.coefficient()),
            _ => self.correction.coefficient(),
        }
    }

    /// `uncertainty_m`: the residual per metre times the distance since the last anchor.
    pub(super) fn uncertainty_m(&self) -> f64 {
        let since = (self.pass_distance_m() - self.anchor_s).max(0.0);
        self.config.accuracy.residual_per_m.abs() * since
    }

    /// How far the grid's far edge lies behind the start of a pass driven back: a reverse
    /// pass starts at the row's end, inside the grid's last cell when the row is not a
    /// whole number of cells, and counts its cells from the grid's edge (0 forward).
    pub(super) fn grid_lead_m(&self) -> f64 {
        match self.direction {
            Direction::Forward => 0.0,
            Direction::Reverse => {
                (self.config.grid.row_length_m() - self.config.row_length_m()).max(0.0)
            }
        }
    }

    /// The cells of the pass up to `s` metres into it, counted from the grid's edge the
    /// pass starts at (`ceil((S + lead) / l1)`).
    pub(super) fn cells_into_pass(&self, s: f64) -> i64 {
        self.config.grid.cells_into_pass(s + self.grid_lead_m())
    }

    /// The corrected distance into the current pass of a position along the row.
    pub(super) fn pass_distance_of(&self, position_m: f64) -> f64 {
        match self.direction {
            Direction::Forward => position_m,
            Direction::Reverse => self.config.row_length_m() - position_m,
        }
    }

    pub(super) fn sample(&mut self, sample: &Sample, events: &mut Vec<Event>) {
        self.last_t_ms = self.last_t_ms.max(sample.t_ms);
        let implausible = self
            .odometer
            .read(&self.config.implement, &sample.counts, sample.t_ms);
        for id in self.config.implement.sensor_ids() {
            if let Some(speed_m_s) = implausible[id.index()] {
                let sensor = self.config.implement.sensor(id).name.clone();
                let meter = self.config.implement.sensor(id).is_meter();
                self.warn(
                    Warning::ImplausibleCount {
                        sensor,
                        seq: sample.seq,
                        speed_m_s: if meter { f64::NAN } else { speed_m_s },
                        pulses_per_s: meter.then_some(speed_m_s),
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
        self.meters_sample(sample.t_ms);
        if self.phase == Phase::Applying {
            self.advance(events);
            self.check_uncertainty(events);
            if self.delayed() {
                self.command_ahead(events);
                self.last_sample = Some((sample.t_ms, self.pass_distance_m()));
            }
        }
        if self.kg_per_pulse().is_some() {
            self.meters_check(sample.t_ms, events);
            self.meters_prune();
        }
    }

    /// Whether the implement meters with a delay, so the ground lags the commands.
    pub(super) fn delayed(&self) -> bool {
        self.delay_ms > 0
    }

    /// Lands the commanded rates whose delay has passed by `t_ms`, each where the
    /// implement was then (between the last sample and this one).
    pub(super) fn reach_ground(&mut self, t_ms: u64) {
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
    pub(super) fn command_ahead(&mut self, events: &mut Vec<Event>) {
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
            let k = self.cells_into_pass(ahead).max(self.ahead_k);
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
    pub(super) fn check_uncertainty(&mut self, events: &mut Vec<Event>) {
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

    pub(super) fn measure_speed(&mut self, t_ms: u64) {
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

    pub(super) fn speed_m_s(&self) -> f64 {
        match (self.speed_window.front(), self.speed_window.back()) {
            (Some(&(t0, d0)), Some(&(t1, d1))) if t1 > t0 => {
                (d1 - d0) / ((t1 - t0) as f64 / 1000.0)
            }
            _ => 0.0,
        }
    }

    pub(super) fn cross_check(&mut self, events: &mut Vec<Event>) {
        let primary = self.config.implement.primary();
        let p_now = self.corrected_total_m(primary);
        for id in self.config.implement.sensor_ids() {
            if id == primary || self.config.implement.sensor(id).is_meter() {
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
                    self.clear(WarningCode::SensorDisagreement, events);
                }
            }
        }
    }
}
