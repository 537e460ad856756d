//! A metering channel, the whole implement or one section: its open stay, and the two
//! flows of rates on their way to the ground through the metering delay, the job's own
//! and the controller's, from which a stay's pieces are cut.

use super::meter::MeterWatch;
use crate::odometry::Implement;
use crate::units::{CellIndex, RateUnit};
use std::collections::VecDeque;

/// An open stay: where it began.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct OpenStay {
    pub(super) cell: CellIndex,
    pub(super) from_m: f64,
    pub(super) rate: f64,
    /// Whether the cell's rate was refused: the stay is kept only to find the cell's far
    /// boundary, applies nothing and is not recorded.
    pub(super) refused: bool,
    /// The input that opened it (`Machine::inputs`).
    pub(super) opened: u64,
}

/// A stretch of a stay and what reached the ground there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Piece {
    pub(super) from_m: f64,
    pub(super) to_m: f64,
    pub(super) rate: f64,
    /// Whether the rate was the job's own command for this place.
    pub(super) commanded: bool,
}

/// Rates on their way to the ground through a metering delay: one channel's commands,
/// either the job's own or the controller's.
#[derive(Debug, Clone, Default)]
pub(super) struct Flow {
    /// The rate commanded now.
    pub(super) target: f64,
    /// Commanded rates on their way to the ground: when each lands, and the rate.
    pub(super) pending: VecDeque<(u64, f64)>,
    /// The rate landing on the ground now.
    pub(super) ground: f64,
    /// The rate on the ground where the open stay began.
    pub(super) stay_ground: f64,
    /// Where in the open stay the rate on the ground changed, and to what.
    pub(super) changes: Vec<(f64, f64)>,
}

impl Flow {
    /// Sets the target rate, and when it lands if the implement meters with a delay;
    /// answers whether it changed.
    pub(super) fn set(&mut self, rate: f64, lands_ms: Option<u64>) -> bool {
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
    pub(super) fn reach_ground(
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
    pub(super) fn begin_pass(&mut self) {
        self.changes.clear();
        self.stay_ground = self.ground;
    }

    /// The open stay ends at `to_m`: what landed past it belongs to the next one.
    pub(super) fn close_at(&mut self, to_m: f64) {
        if let Some(&(_, rate)) = self.changes.iter().rfind(|&&(at, _)| at < to_m) {
            self.stay_ground = rate;
        }
        self.changes.retain(|&(at, _)| at >= to_m);
    }
}

/// One metering channel: the whole implement (channel 0, which the one-channel fields of
/// a command and the record of an implement without sections follow) or one section.
#[derive(Debug, Clone)]
pub(super) struct Channel {
    /// The section's index, `None` for the whole implement.
    pub(super) section: Option<u32>,
    /// The centre's distance from the implement's left edge, metres.
    pub(super) centre_m: f64,
    pub(super) width_m: f64,
    pub(super) open: Option<OpenStay>,
    /// The job's own commands.
    pub(super) ideal: Flow,
    /// The controller's, with a metering delay (without one, `held` says where they
    /// differ).
    pub(super) real: Flow,
    /// Without a metering delay: the controller's rate when it is not the job's own
    /// command (0 when it is not metering).
    pub(super) held: Option<f64>,
    /// `held` where the open stay began.
    pub(super) stay_held: Option<f64>,
    /// Where in the open stay `held` changed, and to what.
    pub(super) held_changes: Vec<(f64, Option<f64>)>,
    /// The rate look-ahead found for the cell it last looked at (`Machine::looked_ahead`).
    pub(super) ahead_rate: f64,
    /// Its meter sensor, when it has one.
    pub(super) meter: Option<Box<MeterWatch>>,
}

impl Channel {
    pub(super) fn new(section: Option<u32>, left_m: f64, width_m: f64) -> Channel {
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
            meter: None,
        }
    }

    /// The whole implement, then a channel for each section.
    pub(super) fn of(implement: &Implement) -> Vec<Channel> {
        let mut channels = vec![Channel::new(None, 0.0, implement.working_width_m())];
        let mut left_m = 0.0;
        for (i, &width_m) in implement.sections().iter().enumerate() {
            channels.push(Channel::new(Some(i as u32), left_m, width_m));
            left_m += width_m;
        }
        for channel in &mut channels {
            channel.meter = implement
                .meter(channel.section)
                .map(|id| Box::new(MeterWatch::new(id)));
        }
        channels
    }

    /// The stretches of an open stay up to `to_m` that put product down, and the rate in
    /// each. Without a metering delay that is the cell's rate from the boundary (the
    /// controller changes at the sample that notices the crossing, a sample's travel
    /// later, which the record does not split off), or the controller's own rate where
    /// it was not given the job's. With a delay, the rate that landed, split where it
    /// changed.
    pub(super) fn pieces(
        &self,
        open: &OpenStay,
        to_m: f64,
        delayed: bool,
        mut f: impl FnMut(Piece),
    ) {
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
    pub(super) fn delayed_pieces(&self, open: &OpenStay, to_m: f64, mut f: impl FnMut(Piece)) {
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
    pub(super) fn open_totals(&self, to_m: f64, delayed: bool, unit: RateUnit) -> (f64, f64) {
        let Some(open) = self.open.filter(|o| !o.refused) else {
            return (0.0, 0.0);
        };
        let (mut area, mut amount) = (0.0, 0.0);
        self.pieces(&open, to_m, delayed, |p| {
            let a = (p.to_m - p.from_m).max(0.0) * self.width_m / 10_000.0;
            area += a;
            amount += unit.amount(p.rate, a);
        });
        (area, amount)
    }
}
