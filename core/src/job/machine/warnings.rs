//! The warnings a job raises and clears: leaving the field, a refused rate, and the
//! summary each warning keeps.

use super::Machine;
use crate::job::{Event, Warning, WarningCode, WarningSummary};
use crate::units::CellIndex;

impl Machine {
    /// Raises the outside-field warning on leaving the field (`Some(m, n)`) and clears it
    /// on coming back or ending the pass (`None`).
    pub(super) fn set_outside(&mut self, at: Option<(i64, i64)>, events: &mut Vec<Event>) {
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
                self.clear(WarningCode::OutsideField, events);
            }
            _ => {}
        }
    }

    /// Raises the rate-refused warning on entering a cell whose rate is refused
    /// (`Some(cell, rate)`, every entering) and clears it on entering a good cell, leaving
    /// the field or ending the pass (`None`).
    pub(super) fn set_refused(&mut self, at: Option<(CellIndex, f64)>, events: &mut Vec<Event>) {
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
                self.clear(WarningCode::RateRefused, events);
            }
            None => {}
        }
    }

    pub(super) fn warn(&mut self, warning: Warning, standing: bool, events: &mut Vec<Event>) {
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

    /// Restates a standing warning's latest instance as it grows (a stopped meter's
    /// stretch), without counting it again or telling anyone.
    pub(super) fn restate(&mut self, warning: Warning) {
        let code = warning.code();
        if let Some(summary) = self.warnings.iter_mut().find(|w| w.code == code) {
            summary.latest = warning;
        }
    }

    pub(super) fn clear(&mut self, code: WarningCode, events: &mut Vec<Event>) {
        if let Some(summary) = self.warnings.iter_mut().find(|w| w.code == code) {
            summary.active = false;
        }
        events.push(Event::Cleared { code });
    }
}
