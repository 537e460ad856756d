//! Re-anchoring at a field's reference marks (docs/method.md section 7) and at the row's
//! end (section 13): a `marker` press taken at the mark ahead, a `pass_end` at a row
//! length the field knows, and the segment each closes measured into the slip profile
//! and placing the stays behind it.

use super::Machine;
use crate::correction::Correction;
use crate::job::{
    CAPTURE_FRACTION, CAPTURE_MIN_M, Event, MIN_SEGMENT_M, PASS_LENGTH_FRACTION, PASS_LENGTH_MIN_M,
    SEGMENT_COEFFICIENT_LIMIT, Warning,
};
use crate::numeric::floor_tolerant;

impl Machine {
    /// A `marker` press in a pass over a field with marks (docs/method.md section 7):
    /// re-anchors at the nearest mark ahead of the last anchor when it is within the
    /// capture window, or warns `mark_not_found`.
    pub(super) fn anchor(&mut self, events: &mut Vec<Event>) {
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
                let at_m = self.pass_distance_of(s_now);
                self.warn(
                    Warning::MarkNotFound {
                        pass,
                        mark_m,
                        distance_m,
                        at_m,
                    },
                    false,
                    events,
                );
            }
            return;
        };
        let coefficient = self.close_segment(s_now, s_mark);
        if let Some((t, _)) = self.last_sample {
            self.last_sample = Some((t, s_mark));
        }
        // The mark may put the implement behind where look-ahead had got to.
        self.ahead_k = 0;
        self.anchors += 1;
        events.push(Event::Anchored {
            pass: self.pass,
            mark_m,
            from_m: s_now,
            to_m: s_mark,
            coefficient,
        });
        // The implement is where the mark is: if that is another cell than the one the
        // job had it in, the stay there ends here and the mark's cell begins. A mark on a
        // boundary is the start of the cell ahead, which the implement is entering.
        let lead = self.grid_lead_m();
        let k = (floor_tolerant((s_mark + lead) / self.config.grid.cell_length_m()) + 1).max(1);
        match self.k {
            Some(open_k) if open_k != k => {
                self.close_stay_at(s_mark, events);
                self.enter(k, s_mark, events);
            }
            Some(_) => {}
            None => self.advance(events),
        }
    }

    /// The row's end as a mark (docs/method.md section 13): a `pass_end` at `s_now`
    /// within the pass check's tolerance of the row length the field knows ends the
    /// segment since the last anchor at the row's end.
    pub(super) fn anchor_at_row_end(&mut self, s_now: f64, events: &mut Vec<Event>) {
        let Some(row) = self
            .config
            .accuracy
            .row_length_m
            .filter(|_| !self.config.accuracy.without_profile)
        else {
            return;
        };
        let allowed = (PASS_LENGTH_FRACTION * row).max(PASS_LENGTH_MIN_M);
        if !s_now.is_finite() || (s_now - row).abs() > allowed || row <= self.anchor_s {
            return;
        }
        let coefficient = self.close_segment(s_now, row);
        self.anchors += 1;
        events.push(Event::Anchored {
            pass: self.pass,
            mark_m: self.pass_distance_of(row),
            from_m: s_now,
            to_m: row,
            coefficient,
        });
    }

    /// The segment since the last anchor ends at `s_true` metres into the pass, where the
    /// job had it at `s_now`: its stays are placed, its slip (`u = (raw - true) / true`)
    /// kept in the profile and put in force where the profile knows nothing, and the
    /// reckoning starts again from there. A segment shorter than [`MIN_SEGMENT_M`]
    /// places its stays but measures nothing: the driver's timing at its two ends (half a
    /// metre either way) would swamp its slip. Answers the coefficient now in force.
    fn close_segment(&mut self, s_now: f64, s_true: f64) -> f64 {
        let since = s_now - self.anchor_s;
        let true_seg = s_true - self.anchor_s;
        let raw_seg = self.pass_raw_m() - self.anchor_raw_m;
        let u_seg = ((raw_seg - true_seg) / true_seg)
            .clamp(-SEGMENT_COEFFICIENT_LIMIT, SEGMENT_COEFFICIENT_LIMIT);
        if since > 0.0 {
            self.place_segment(true_seg / since);
        }
        if u_seg.is_finite() && true_seg >= MIN_SEGMENT_M {
            // The exact inverse of what the segment measured (`raw = true (1 + u)`).
            self.correction = Correction::Scale(1.0 + u_seg);
            self.carried = Some(self.correction);
            let (a, b) = (
                self.pass_distance_of(self.anchor_s),
                self.pass_distance_of(s_true),
            );
            if !self.config.accuracy.without_profile {
                self.learned.add(self.pass, a, b, u_seg);
            }
        }
        self.anchor_s = s_true;
        self.anchor_raw_m = self.pass_raw_m();
        self.reckoning
            .anchor(self.anchor_raw_m, self.anchor_s, self.correction.factor());
        self.correction.coefficient()
    }

    /// Places the record of the segment since the last anchor by `ratio` about the
    /// anchor, so that it ends where the anchor is: the stays closed in it carry their
    /// placed extents (and their area and amount become the placed ones'); the open stays
    /// and the rates on their way to the ground move with it, so that what is recorded
    /// from here on is in the anchor's reckoning. The rates stay what was commanded, the
    /// record says where they went. The live reckoning already spread the profile's slip
    /// along the segment, so one ratio spreads what the anchor showed the same way.
    pub(super) fn place_segment(&mut self, ratio: f64) {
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
            if stay.placed_to_m.is_some() {
                continue;
            }
            let width = match stay.section {
                Some(i) => self.channels[i as usize + 1].width_m,
                None => self.channels[0].width_m,
            };
            self.area_ha -= stay.area_ha;
            self.amount_kg -= stay.amount_kg;
            let (from_m, to_m) = (moved(stay.from_m), moved(stay.to_m));
            stay.placed_from_m = Some(from_m);
            stay.placed_to_m = Some(to_m);
            stay.area_ha = (to_m - from_m).max(0.0) * width / 10_000.0;
            stay.amount_kg = self.unit.amount(stay.rate, stay.area_ha);
            stay.measured_rate = stay
                .measured_kg
                .filter(|_| stay.area_ha > 0.0)
                .map(|amount| self.unit.rate_of(amount, stay.area_ha));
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
}
