//! The driver's keys: the phases a key moves the job through, and the check of a pass's
//! length when it ends.

use super::Machine;
use super::profile::Reckoning;
use crate::job::{Event, PASS_LENGTH_FRACTION, PASS_LENGTH_MIN_M, Phase, Warning};
use crate::units::Key;
use std::sync::Arc;

impl Machine {
    pub(super) fn key(&mut self, key: Key, events: &mut Vec<Event>) {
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
                self.reckoning = Reckoning::of_pass(&self.learned, self.pass, self.direction);
                self.reckoning.anchor(0.0, 0.0, self.correction.factor());
                self.last_sample = Some((self.last_t_ms, 0.0));
                self.ahead_k = 0;
                for channel in &mut self.channels {
                    channel.ideal.begin_pass();
                    channel.real.begin_pass();
                }
                self.meters_begin_pass();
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
                self.anchor_at_row_end(distance_m, events);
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
                self.profile = self.learned.view(self.pass).map(Arc::new);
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
    pub(super) fn check_pass_length(&mut self, distance_m: f64, events: &mut Vec<Event>) {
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
}
