//! The field's slip, learned (docs/method.md section 13): the slip each pass measured
//! between two anchors, kept along the row ([`Learned`]), and the dead reckoning that
//! turns a pass's raw metres into metres into the pass with what the passes before it
//! measured at each place ([`Reckoning`]).

use crate::job::{MAX_PROFILE_BINS, PROFILE_BIN_M, PROFILE_PASSES, SlipProfile};
use crate::units::Direction;
use std::cell::Cell;

/// One segment a pass measured between two anchors, metres from the start edge.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Measured {
    pass: u32,
    from_x: f64,
    to_x: f64,
    /// `u = (raw - true) / true` over the segment.
    slip: f64,
}

/// What the job has learned of the field's slip: the segments the latest
/// [`PROFILE_PASSES`] passes measured.
#[derive(Debug, Clone)]
pub(super) struct Learned {
    row_m: f64,
    bin_m: f64,
    segments: Vec<Measured>,
}

impl Learned {
    /// Nothing learned yet, of a row `row_m` long.
    pub(super) fn new(row_m: f64) -> Learned {
        let row_m = if row_m.is_finite() && row_m > 0.0 {
            row_m
        } else {
            PROFILE_BIN_M
        };
        Learned {
            row_m,
            bin_m: PROFILE_BIN_M.max(row_m / MAX_PROFILE_BINS as f64),
            segments: Vec::new(),
        }
    }

    fn bins(&self) -> usize {
        ((self.row_m / self.bin_m).ceil() as usize).clamp(1, MAX_PROFILE_BINS)
    }

    /// The extent of bin `i` along the row.
    fn bin(&self, i: usize) -> (f64, f64) {
        let lo = i as f64 * self.bin_m;
        (lo, (lo + self.bin_m).min(self.row_m))
    }

    /// Keeps what pass `pass` measured between `a` and `b` (metres from the start edge,
    /// either order); forgets the passes older than the latest [`PROFILE_PASSES`].
    pub(super) fn add(&mut self, pass: u32, a: f64, b: f64, slip: f64) {
        let (from_x, to_x) = (a.min(b).max(0.0), a.max(b).min(self.row_m));
        if !slip.is_finite() || to_x <= from_x {
            return;
        }
        self.segments.push(Measured {
            pass,
            from_x,
            to_x,
            slip,
        });
        let mut passes = self.passes();
        if passes.len() > PROFILE_PASSES {
            let oldest = passes.swap_remove(passes.len() - PROFILE_PASSES);
            self.segments.retain(|s| s.pass >= oldest);
        }
    }

    /// The passes it holds, oldest first.
    fn passes(&self) -> Vec<u32> {
        let mut passes: Vec<u32> = self.segments.iter().map(|s| s.pass).collect();
        passes.sort_unstable();
        passes.dedup();
        passes
    }

    /// The slip in each bin for pass `pass`: the mean of what the other passes measured
    /// there, each pass weighted `2^-(|pass - p| - 1)` (the next pass over 1, the one
    /// beyond 1/2, ...) times the share of the bin its segments cover. `None` where none
    /// measured. Each pass's segments are drawn as a line through their middles, moved
    /// segment by segment to keep each segment's own mean ([`Learned::shape`]).
    pub(super) fn slip_for(&self, pass: u32) -> Vec<Option<f64>> {
        let n = self.bins();
        let mut sum = vec![0.0; n];
        let mut weight = vec![0.0; n];
        for p in self.passes().into_iter().filter(|&p| p != pass) {
            let w = 0.5f64.powi(pass.abs_diff(p).min(64) as i32 - 1);
            let mut segments: Vec<Measured> = self
                .segments
                .iter()
                .filter(|s| s.pass == p)
                .copied()
                .collect();
            segments.sort_by(|a, b| a.from_x.total_cmp(&b.from_x));
            for (i, share, slip) in self.shape(&segments) {
                sum[i] += w * share * slip;
                weight[i] += w * share;
            }
        }
        sum.iter()
            .zip(&weight)
            .map(|(&s, &w)| (w > 0.0).then(|| s / w))
            .collect()
    }

    /// One pass's segments, bin by bin: `(bin, share of it covered, slip)`. The slip
    /// follows the line through the segments' middles (flat before the first and past
    /// the last), plus each segment's own offset that keeps its mean what it measured: a
    /// slip changing along the row is followed inside a segment, not stepped at its ends.
    fn shape(&self, segments: &[Measured]) -> Vec<(usize, f64, f64)> {
        let middles: Vec<(f64, f64)> = segments
            .iter()
            .map(|s| ((s.from_x + s.to_x) / 2.0, s.slip))
            .collect();
        let line = |x: f64| {
            let i = middles.partition_point(|m| m.0 <= x);
            match (i.checked_sub(1).map(|j| middles[j]), middles.get(i)) {
                (Some(a), Some(b)) => a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0),
                (Some(a), None) => a.1,
                (None, Some(b)) => b.1,
                (None, None) => 0.0,
            }
        };
        let n = self.bins();
        let mut out = Vec::new();
        for s in segments {
            let first = ((s.from_x / self.bin_m).floor() as usize).min(n);
            let last = ((s.to_x / self.bin_m).ceil() as usize).min(n);
            let start = out.len();
            let (mut covered, mut integral) = (0.0, 0.0);
            for i in first..last {
                let (lo, hi) = self.bin(i);
                let (a, b) = (s.from_x.max(lo), s.to_x.min(hi));
                if b <= a {
                    continue;
                }
                let slip = line((a + b) / 2.0);
                covered += b - a;
                integral += (b - a) * slip;
                out.push((i, (b - a) / (hi - lo), slip));
            }
            let offset = if covered > 0.0 {
                s.slip - integral / covered
            } else {
                0.0
            };
            for bin in &mut out[start..] {
                bin.2 += offset;
            }
        }
        out
    }

    /// The profile as the job shows it, for pass `pass`; `None` before anything is learned.
    pub(super) fn view(&self, pass: u32) -> Option<SlipProfile> {
        if self.segments.is_empty() {
            return None;
        }
        Some(SlipProfile {
            pass,
            bin_m: self.bin_m,
            row_length_m: self.row_m,
            slip: self.slip_for(pass),
            passes: self.passes(),
        })
    }

    /// The profile along pass `pass` driven in `direction`, in the pass's own order: the
    /// end of each stretch (metres into the pass) and its slip.
    fn along_pass(&self, pass: u32, direction: Direction) -> Vec<(f64, Option<f64>)> {
        let slip = self.slip_for(pass);
        let mut stretches: Vec<(f64, Option<f64>)> = match direction {
            Direction::Forward => (0..slip.len()).map(|i| (self.bin(i).1, slip[i])).collect(),
            Direction::Reverse => (0..slip.len())
                .rev()
                .map(|i| (self.row_m - self.bin(i).0, slip[i]))
                .collect(),
        };
        // Neighbours alike make one stretch: a pass nothing is known for has none.
        stretches.dedup_by(|next, kept| {
            let same = next.1 == kept.1;
            if same {
                kept.0 = next.0;
            }
            same
        });
        if stretches.iter().all(|s| s.1.is_none()) {
            stretches.clear();
        }
        stretches
    }
}

/// One point of the reckoning: from `raw_m` (the primary's raw metres into the pass) on,
/// metres into the pass grow from `s_m` by `factor` a raw metre; `slip` is the profile's
/// there, `None` where the correction in force applies.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    raw_m: f64,
    s_m: f64,
    factor: f64,
    slip: Option<f64>,
}

/// How the current pass's raw metres become metres into the pass: from its last anchor,
/// stretch by stretch with the profile's slip, and by the correction in force where the
/// profile knows nothing and past the row's end.
#[derive(Debug, Clone, Default)]
pub(super) struct Reckoning {
    /// The profile along this pass (see [`Learned::along_pass`]).
    stretches: Vec<(f64, Option<f64>)>,
    /// From the last anchor on, ascending.
    points: Vec<Point>,
    /// The point the last look-up found: the implement moves on a little each sample, so
    /// the next look-up starts there.
    hint: Cell<usize>,
}

impl Reckoning {
    /// The reckoning of pass `pass`, driven in `direction`, before its first anchor.
    pub(super) fn of_pass(learned: &Learned, pass: u32, direction: Direction) -> Reckoning {
        Reckoning {
            stretches: learned.along_pass(pass, direction),
            points: Vec::new(),
            hint: Cell::new(0),
        }
    }

    /// Starts again from an anchor: `raw_m` raw metres into the pass are `s_m` metres
    /// into it, and `factor` corrects a raw metre where the profile knows nothing.
    pub(super) fn anchor(&mut self, raw_m: f64, s_m: f64, factor: f64) {
        self.points.clear();
        self.hint.set(0);
        let mut at = Point {
            raw_m,
            s_m,
            factor,
            slip: None,
        };
        for &(end_m, slip) in &self.stretches {
            if end_m <= at.s_m {
                continue;
            }
            let here = slip.map_or(factor, |u| 1.0 / (1.0 + u));
            if self.points.is_empty() || Some(slip) != self.points.last().map(|p| p.slip) {
                self.points.push(Point {
                    factor: here,
                    slip,
                    ..at
                });
            }
            at.raw_m += (end_m - at.s_m) / here;
            at.s_m = end_m;
        }
        if self.points.last().is_none_or(|p| p.slip.is_some()) {
            self.points.push(at);
        }
    }

    /// The point in force at `raw_m` raw metres into the pass.
    fn at(&self, raw_m: f64) -> Option<&Point> {
        let points = &self.points;
        let hint = self.hint.get();
        let holds = |i: usize| {
            points.get(i).is_some_and(|p| p.raw_m <= raw_m)
                && points.get(i + 1).is_none_or(|p| p.raw_m > raw_m)
        };
        let i = if holds(hint) {
            hint
        } else if holds(hint + 1) {
            hint + 1
        } else {
            points
                .partition_point(|p| p.raw_m <= raw_m)
                .saturating_sub(1)
        };
        self.hint.set(i);
        points.get(i)
    }

    /// Metres into the pass at `raw_m` raw metres into it.
    pub(super) fn distance_m(&self, raw_m: f64) -> f64 {
        match self.at(raw_m) {
            Some(p) => p.s_m + (raw_m - p.raw_m) * p.factor,
            None => 0.0,
        }
    }

    /// The profile's slip at `raw_m` raw metres into the pass, if it knows the place.
    pub(super) fn slip_at(&self, raw_m: f64) -> Option<f64> {
        self.at(raw_m).and_then(|p| p.slip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::size_of;

    /// The heap a job's profile and reckoning hold, bytes.
    fn heap_bytes(learned: &Learned, reckoning: &Reckoning, view: &SlipProfile) -> usize {
        learned.segments.capacity() * size_of::<Measured>()
            + reckoning.stretches.capacity() * size_of::<(f64, Option<f64>)>()
            + reckoning.points.capacity() * size_of::<Point>()
            + view.slip.capacity() * size_of::<Option<f64>>()
            + view.passes.capacity() * size_of::<u32>()
    }

    #[test]
    fn the_profile_of_a_1000_m_row_stays_small_however_many_passes() {
        let mut learned = Learned::new(1000.0);
        for pass in 0..200u32 {
            for j in 0..5 {
                let from = f64::from(j) * 200.0;
                let wave = (f64::from(pass) * 0.1 + from / 300.0).sin();
                learned.add(pass, from, from + 200.0, 0.038 + 0.01 * wave);
            }
        }
        let mut reckoning = Reckoning::of_pass(&learned, 200, Direction::Reverse);
        reckoning.anchor(0.0, 0.0, 0.96);
        let view = learned.view(200).expect("a profile");
        assert_eq!(view.slip.len(), 100);
        assert!(view.slip.iter().all(Option::is_some));
        assert_eq!(learned.segments.len(), 30);
        let bytes = heap_bytes(&learned, &reckoning, &view);
        println!("a 1,000 m row's profile and reckoning: {bytes} bytes");
        assert!(bytes < 16 * 1024, "{bytes} bytes");
    }

    #[test]
    fn nearer_passes_weigh_more_and_bins_take_their_share() {
        let mut learned = Learned::new(100.0);
        learned.add(0, 0.0, 100.0, 0.02);
        learned.add(1, 0.0, 55.0, 0.04);
        let slip = learned.slip_for(2);
        assert_eq!(slip.len(), 10);
        // Pass 1 weighs 1, pass 0 a half: (0.04 + 0.5 0.02) / 1.5.
        assert!((slip[0].unwrap() - 0.05 / 1.5).abs() < 1e-12);
        // Bin 5 (50 to 60 m): half of it measured by pass 1.
        assert!((slip[5].unwrap() - (0.5 * 0.04 + 0.5 * 0.02) / 1.0).abs() < 1e-12);
        assert!((slip[9].unwrap() - 0.02).abs() < 1e-12);
    }

    #[test]
    fn only_the_latest_passes_are_kept() {
        let mut learned = Learned::new(100.0);
        for pass in 0..10 {
            learned.add(pass, 0.0, 100.0, f64::from(pass) / 100.0);
        }
        assert_eq!(learned.passes(), (4..10).collect::<Vec<_>>());
    }

    #[test]
    fn the_reckoning_follows_the_profile_and_the_correction_past_it() {
        let mut learned = Learned::new(100.0);
        learned.add(0, 0.0, 50.0, 0.05);
        let mut forward = Reckoning::of_pass(&learned, 1, Direction::Forward);
        forward.anchor(0.0, 0.0, 0.96);
        // 50 m at 5 % slip is 52.5 raw metres; beyond, the correction in force.
        assert!((forward.distance_m(52.5) - 50.0).abs() < 1e-9);
        assert!((forward.distance_m(62.5) - 59.6).abs() < 1e-9);
        assert_eq!(forward.slip_at(10.0), Some(0.05));
        assert_eq!(forward.slip_at(60.0), None);
        // Driven back, the profile's half is the second half of the pass.
        let mut reverse = Reckoning::of_pass(&learned, 1, Direction::Reverse);
        reverse.anchor(0.0, 0.0, 0.96);
        assert!((reverse.distance_m(50.0 / 0.96) - 50.0).abs() < 1e-9);
        assert!((reverse.distance_m(50.0 / 0.96 + 10.5) - 60.0).abs() < 1e-9);
        // From an anchor half way along the profile's stretch.
        forward.anchor(30.0, 25.0, 0.96);
        assert!((forward.distance_m(30.0 + 26.25) - 50.0).abs() < 1e-9);
    }

    #[test]
    fn without_a_profile_the_reckoning_is_the_correction_in_force() {
        let learned = Learned::new(100.0);
        let mut r = Reckoning::of_pass(&learned, 0, Direction::Forward);
        r.anchor(10.0, 9.0, 0.9);
        assert_eq!(r.distance_m(20.0), 9.0 + 10.0 * 0.9);
        assert_eq!(r.slip_at(20.0), None);
    }
}
