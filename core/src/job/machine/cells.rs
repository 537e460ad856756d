//! Cells and stays along a pass: the boundaries crossed since the last sample, the rate
//! each channel is given in a cell, and a stay closed into the record.

use super::Machine;
use super::channel::{OpenStay, Piece};
use crate::job::{Event, Stay};
use crate::limits::above_ceiling;
use crate::units::{CellIndex, Direction};

impl Machine {
    /// Brings the stays up to the current distance while applying: every cell boundary
    /// crossed since the last sample closes a stay exactly at the boundary and opens the
    /// next, so a sample that jumps several cells still enters each of them once. Once a
    /// pass is outside the field it stays outside: distance only grows along a pass.
    pub(super) fn advance(&mut self, events: &mut Vec<Event>) {
        if self.outside {
            return;
        }
        let s = self.pass_distance_m();
        if !s.is_finite() {
            // A distance that is not a number says no cell; see the module documentation.
            return;
        }
        let k_now = self.cells_into_pass(s);
        let Some(mut k) = self.k else {
            self.enter(k_now, s, events);
            return;
        };
        while k < k_now {
            let boundary = k as f64 * self.config.grid.cell_length_m() - self.grid_lead_m();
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
    pub(super) fn location(&self, ch: usize, k: i64) -> crate::grid::Location {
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
    pub(super) fn rate_of(&self, cell: CellIndex) -> (f64, bool) {
        let rate = self.config.prescription.rate(cell).unwrap_or(0.0);
        (
            rate,
            !rate.is_finite() || above_ceiling(rate, self.config.max_rate),
        )
    }

    /// Whether channel `ch`'s stays make the as-applied record: the whole implement's
    /// when it has no sections, else the sections'.
    pub(super) fn records(&self, ch: usize) -> bool {
        (ch == 0) == (self.channels.len() == 1)
    }

    /// Opens a stay in the `k`-th cell of the pass from `from_m` for every channel inside
    /// the field, or warns that the implement is outside it. Answers whether any channel
    /// was inside.
    ///
    /// A cell whose rate is refused (see the module documentation) still gets an open
    /// stay, marked refused, so that [`Machine::advance`] finds its far boundary; it raises
    /// the warning instead of entering the cell's rate.
    pub(super) fn enter(&mut self, k: i64, from_m: f64, events: &mut Vec<Event>) -> bool {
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

    pub(super) fn close_stay(&mut self, events: &mut Vec<Event>) {
        let s = self.pass_distance_m();
        self.close_stay_at(s, events);
        self.meters_idle(events);
    }

    pub(super) fn close_stay_at(&mut self, to_m: f64, events: &mut Vec<Event>) {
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
                let (measured_kg, measured_rate) = self.measured(ch, from_m, to_m, area_ha);
                let stay = Stay {
                    pass: self.pass,
                    m: open.cell.m,
                    n: open.cell.n,
                    from_m,
                    to_m,
                    area_ha,
                    rate,
                    amount_kg: self.unit.amount(rate, area_ha),
                    section,
                    commanded,
                    measured_kg,
                    measured_rate,
                    placed_from_m: None,
                    placed_to_m: None,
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
                if let (Some(kg), Some(watch)) = (measured_kg, self.channels[ch].meter.as_mut()) {
                    watch.measured_kg += kg;
                }
                self.stays.push(stay);
                events.push(Event::StayClosed(stay));
            }
        }
    }

    /// Sets channel `ch`'s target rate; the whole implement's change is an event.
    pub(super) fn set_target(&mut self, ch: usize, rate: f64, events: &mut Vec<Event>) {
        let lands_ms = self.delayed().then_some(self.last_t_ms + self.delay_ms);
        if self.channels[ch].ideal.set(rate, lands_ms) && ch == 0 {
            events.push(Event::RateChanged { rate });
        }
    }

    /// Stops every channel.
    pub(super) fn stop(&mut self, events: &mut Vec<Event>) {
        for ch in 0..self.channels.len() {
            self.set_target(ch, 0.0, events);
        }
    }
}
