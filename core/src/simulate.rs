//! A slip-aware simulated tractor: the messages a bridge on a real implement would send.
//!
//! The simulator drives a field pass by pass at a speed that wavers, with a wheel that
//! slips by a fraction that drifts around its mean, and counts the pulses of every sensor
//! on that wheel exactly as a bridge's counters would (cumulative, wrapping at 2^32). It
//! presses `pass_start` and `pass_end` at the headlands and, for a calibration run,
//! `marker` level with each pole. Each key is preceded by a sample taken at the same moment,
//! as a bridge that snapshots its counters on a key press does, so the key's position is
//! exact. It is deterministic for a seed: randomness is a seeded ChaCha generator passed
//! in, never a global one, so tests and benchmarks replay the same tractor.
//!
//! A meter sensor does not turn with the wheel: the tractor leaves its count out, and
//! [`meter`]'s drive, told the controller's commands, gives it.

pub mod meter;

pub use meter::{Flow, MeterDrive, MeterSpec, MeterSpecError, commanded_flow};

use crate::job::{Input, KeyPress, Sample};
use crate::odometry::{Implement, MAX_SENSORS, SensorCounts};
use crate::units::{Key, PulseCount};
use crate::wire::{BridgeMessage, Hello, KeyFrame, PROTOCOL_VERSION, SampleFrame};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, VecDeque};

/// How the simulated tractor drives.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// Number of passes.
    pub passes: u32,
    /// Ground length of each pass, metres.
    pub pass_length_m: f64,
    /// Ground distance of each headland turn, metres (pulses count, no pass does).
    pub turn_m: f64,
    /// Mean ground speed, m/s.
    pub speed_m_s: f64,
    /// Each tick's speed varies by up to this fraction either way.
    pub speed_variation: f64,
    /// Mean slip: the wheel rolls `1 + slip` metres per metre of ground (the study's
    /// wheel read about 3.8 % long).
    pub slip: f64,
    /// How far the slip drifts from its mean, as a fraction (0.005 for half a percent).
    pub slip_variation: f64,
    /// Sample period of the bridge, ms (100 for the study's 10 Hz).
    pub sample_period_ms: u64,
    /// Marker poles this far apart along each pass (a calibration run), if any.
    pub pole_spacing_m: Option<f64>,
    /// The counters' readings at the start, per sensor (to start near a wrap, say).
    pub start_counts: [u32; MAX_SENSORS],
    /// The random seed.
    pub seed: u64,
    /// Slip that varies with the place along the row (changing soil) instead of drifting
    /// in time, when given (docs/accuracy.md).
    pub slip_field: Option<SlipField>,
    /// Reference marks along the rows, metres from the start edge: the driver presses
    /// `marker` level with each, the first pass driving away from the start edge.
    pub marks_m: Vec<f64>,
    /// The driver's timing at a mark: each press lands uniformly within this many metres
    /// of it, either way.
    pub mark_error_m: f64,
    /// The driver's timing at the row's end: each pass's `pass_end` lands uniformly
    /// within this many metres of `pass_length_m`, either way (0: exactly there).
    pub pass_end_error_m: f64,
    /// The field's row length, where the reverse passes start (the pass length when not
    /// given): a pass may end short of the far edge, and marks and soil are where they are.
    pub row_length_m: Option<f64>,
}

/// Slip as a smooth random function of the place along the row: a sum of eight sinusoids
/// whose wavelengths lie uniformly between the two given, scaled so its standard
/// deviation is `amplitude / 1.5` (about ±`amplitude` most of the row), their phases
/// drifting a little from pass to pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipField {
    /// How far the slip strays from its mean, as a fraction (0.01 for a percent).
    pub amplitude: f64,
    /// The shortest and the longest wavelength, metres.
    pub wavelengths_m: (f64, f64),
    /// How far each component's phase moves from one pass to the next, radians.
    pub drift_per_pass: f64,
}

/// One component of a [`SlipField`].
#[derive(Debug, Clone, Copy)]
struct Wave {
    weight: f64,
    wavenumber: f64,
    phase: f64,
    drift: f64,
}

impl Default for Drive {
    fn default() -> Self {
        Drive {
            passes: 2,
            pass_length_m: 280.0,
            turn_m: 12.0,
            speed_m_s: 2.5,
            speed_variation: 0.05,
            slip: 0.038,
            slip_variation: 0.003,
            sample_period_ms: 100,
            pole_spacing_m: None,
            start_counts: [0; MAX_SENSORS],
            seed: 1,
            slip_field: None,
            marks_m: Vec::new(),
            mark_error_m: 0.0,
            pass_end_error_m: 0.0,
            row_length_m: None,
        }
    }
}

/// What the simulated bridge sends next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Emitted {
    /// Counts per sensor, in the implement's sensor order (none for a meter sensor).
    Sample(SensorCounts),
    /// A key press.
    Key(Key),
}

/// One message of the simulated bridge, with the ground truth at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Its `seq`, from 1.
    pub seq: u64,
    /// Its `t_ms`.
    pub t_ms: u64,
    /// What it is.
    pub emitted: Emitted,
    /// The pass being driven (the one just ended, while turning).
    pub pass: u32,
    /// True ground distance into the current pass, metres (0 while turning).
    pub true_distance_m: f64,
}

impl Step {
    /// The step as the job state machine reads it, as a server would after the wire.
    pub fn input(&self) -> Input {
        match self.emitted {
            Emitted::Sample(counts) => Input::Sample(Sample {
                seq: self.seq,
                t_ms: self.t_ms,
                counts,
            }),
            Emitted::Key(key) => Input::Key(KeyPress {
                seq: Some(self.seq),
                t_ms: self.t_ms,
                key,
            }),
        }
    }

    /// The step as a bridge protocol frame.
    pub fn to_frame(&self, implement: &Implement) -> BridgeMessage {
        match self.emitted {
            Emitted::Sample(counts) => {
                let counts: BTreeMap<String, u32> = implement
                    .sensor_ids()
                    .filter_map(|id| {
                        counts
                            .get(id)
                            .map(|c| (implement.sensor(id).name.clone(), c.0))
                    })
                    .collect();
                BridgeMessage::Sample(SampleFrame {
                    seq: self.seq,
                    t_ms: self.t_ms,
                    counts,
                    controller: None,
                })
            }
            Emitted::Key(key) => BridgeMessage::Key(KeyFrame {
                seq: self.seq,
                t_ms: self.t_ms,
                key,
                controller: None,
                press: None,
            }),
        }
    }
}

/// The `hello` a simulated bridge opens with.
pub fn hello(implement: &Implement, boot: &str) -> BridgeMessage {
    BridgeMessage::Hello(Hello {
        protocol: PROTOCOL_VERSION,
        boot: boot.to_string(),
        sensors: implement.sensors().iter().map(|s| s.name.clone()).collect(),
        job: None,
    })
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    Pass(u32),
    Turn(u32),
    /// The last pass ended: a second standing still, then nothing.
    Standing(u32),
    Done,
}

/// The simulated tractor, an iterator of [`Step`]s.
#[derive(Debug, Clone)]
pub struct Simulator {
    drive: Drive,
    /// Per sensor, the metres of wheel one pulse stands for; `None` for a meter sensor,
    /// whose pulses are product, not distance.
    metres_per_pulse: Vec<Option<f64>>,
    rng: ChaCha8Rng,
    segment: Segment,
    /// Ground metres into the current segment.
    into_segment_m: f64,
    next_pole: u32,
    /// Metres the wheel has rolled since the start.
    wheel_m: f64,
    slip_now: f64,
    t_ms: f64,
    standing_from_ms: f64,
    seq: u64,
    queue: VecDeque<Step>,
    /// The slip field's components (none without a field).
    waves: Vec<Wave>,
    /// Where this pass's marker presses fall, ground metres into the pass, ascending.
    presses_m: VecDeque<f64>,
    /// Where this pass's `pass_end` falls, ground metres into the pass.
    end_m: f64,
    /// Randomness of the field and the presses, apart from the drive's own so that a drive
    /// without them is the same tractor as before.
    place_rng: ChaCha8Rng,
}

impl Simulator {
    /// A tractor with `implement` about to start its first pass.
    pub fn new(implement: &Implement, drive: Drive) -> Simulator {
        let mut sim = Simulator {
            metres_per_pulse: implement
                .sensors()
                .iter()
                .map(|s| (!s.is_meter()).then_some(s.metres_per_pulse))
                .collect(),
            rng: ChaCha8Rng::seed_from_u64(drive.seed),
            segment: Segment::Pass(0),
            into_segment_m: 0.0,
            next_pole: 1,
            wheel_m: 0.0,
            slip_now: drive.slip,
            t_ms: 0.0,
            standing_from_ms: 0.0,
            seq: 0,
            queue: VecDeque::new(),
            waves: Vec::new(),
            presses_m: VecDeque::new(),
            end_m: drive.pass_length_m,
            place_rng: ChaCha8Rng::seed_from_u64(drive.seed ^ 0x5eed_f1e1d),
            drive,
        };
        if let Some(field) = sim.drive.slip_field {
            sim.waves = (0..8)
                .map(|_| Wave {
                    weight: sim.place_rng.random_range(0.5..1.0),
                    wavenumber: std::f64::consts::TAU
                        / sim
                            .place_rng
                            .random_range(field.wavelengths_m.0..field.wavelengths_m.1),
                    phase: sim.place_rng.random_range(0.0..std::f64::consts::TAU),
                    drift: field.drift_per_pass * sim.place_rng.random_range(-1.0..1.0),
                })
                .collect();
            sim.slip_now = sim.field_slip(0, 0.0);
        }
        sim.plan_presses(0);
        if sim.drive.passes == 0 {
            sim.segment = Segment::Done;
        } else {
            sim.emit_sample();
            sim.emit_key(Key::PassStart);
        }
        sim
    }

    fn counts(&self) -> SensorCounts {
        let mut counts = SensorCounts::default();
        for (i, mpp) in self.metres_per_pulse.iter().enumerate() {
            let Some(mpp) = mpp else { continue };
            let pulses = (self.wheel_m / mpp).floor() as u64;
            // Truncating to 32 bits is exactly the wrap of a bridge's counter.
            counts.0[i] = Some(PulseCount(
                (u64::from(self.drive.start_counts[i]) + pulses) as u32,
            ));
        }
        counts
    }

    fn push(&mut self, emitted: Emitted) {
        self.seq += 1;
        let (pass, true_distance_m) = match self.segment {
            Segment::Pass(p) => (p, self.into_segment_m),
            Segment::Turn(p) | Segment::Standing(p) => (p, 0.0),
            Segment::Done => (self.drive.passes.saturating_sub(1), 0.0),
        };
        self.queue.push_back(Step {
            seq: self.seq,
            t_ms: self.t_ms.round() as u64,
            emitted,
            pass,
            true_distance_m,
        });
    }

    fn emit_sample(&mut self) {
        let counts = self.counts();
        self.push(Emitted::Sample(counts));
    }

    fn emit_key(&mut self, key: Key) {
        self.push(Emitted::Key(key));
    }

    /// Where the reverse passes start.
    fn row_length_m(&self) -> f64 {
        self.drive.row_length_m.unwrap_or(self.drive.pass_length_m)
    }

    /// The slip the field gives at ground metres `into_pass_m` into pass `pass`.
    fn field_slip(&self, pass: u32, into_pass_m: f64) -> f64 {
        let Some(field) = self.drive.slip_field else {
            return self.drive.slip;
        };
        // Even passes drive away from the start edge, odd ones back towards it.
        let x = if pass.is_multiple_of(2) {
            into_pass_m
        } else {
            self.row_length_m() - into_pass_m
        };
        let norm = (self.waves.iter().map(|w| w.weight * w.weight).sum::<f64>() / 2.0).sqrt();
        let sum: f64 = self
            .waves
            .iter()
            .map(|w| w.weight * (w.wavenumber * x + w.phase + w.drift * f64::from(pass)).sin())
            .sum();
        self.drive.slip + field.amplitude / 1.5 * sum / norm.max(f64::MIN_POSITIVE)
    }

    /// Where the driver will press `marker` in pass `pass`: level with each mark, off by
    /// their timing.
    fn plan_presses(&mut self, pass: u32) {
        let end_e = self.drive.pass_end_error_m;
        self.end_m = self.drive.pass_length_m;
        if end_e > 0.0 {
            self.end_m += self.place_rng.random_range(-end_e..=end_e);
        }
        let length = self.end_m;
        let row = self.row_length_m();
        let e = self.drive.mark_error_m;
        let mut presses: Vec<f64> = Vec::new();
        for &mark in &self.drive.marks_m {
            let into = if pass.is_multiple_of(2) {
                mark
            } else {
                row - mark
            };
            let off = if e > 0.0 {
                self.place_rng.random_range(-e..=e)
            } else {
                0.0
            };
            let at = into + off;
            if at > 0.0 && at < length {
                presses.push(at);
            }
        }
        presses.sort_by(f64::total_cmp);
        self.presses_m = presses.into();
    }

    /// Ground metres from here to the next thing that happens in this segment, and what.
    fn next_mark(&self) -> Option<(f64, Key)> {
        match self.segment {
            Segment::Pass(_) => {
                let end = (self.end_m - self.into_segment_m, Key::PassEnd);
                let pole = self.drive.pole_spacing_m.map(|b| {
                    (
                        f64::from(self.next_pole) * b - self.into_segment_m,
                        Key::Marker,
                    )
                });
                let press = self
                    .presses_m
                    .front()
                    .map(|&at| (at - self.into_segment_m, Key::Marker));
                let first = match pole {
                    Some(pole) if pole.0 <= end.0 => pole,
                    _ => end,
                };
                Some(match press {
                    Some(press) if press.0 <= first.0 => press,
                    _ => first,
                })
            }
            Segment::Turn(_) => Some((self.drive.turn_m - self.into_segment_m, Key::PassStart)),
            Segment::Standing(_) | Segment::Done => None,
        }
    }

    /// Moves the wheel `ground_m` over the ground and the clock on at `speed`.
    fn roll(&mut self, ground_m: f64, speed: f64) {
        if let (Some(_), Segment::Pass(pass)) = (self.drive.slip_field, self.segment) {
            // The soil under the middle of this stretch.
            self.slip_now = self.field_slip(pass, self.into_segment_m + ground_m / 2.0);
        }
        self.into_segment_m += ground_m;
        self.wheel_m += ground_m * (1.0 + self.slip_now);
        if speed > 0.0 {
            self.t_ms += ground_m / speed * 1000.0;
        }
    }

    fn reach(&mut self, key: Key) {
        self.emit_sample();
        self.emit_key(key);
        match (key, self.segment) {
            (Key::Marker, _) => {
                // A press at a mark, or else at a pole.
                let at_press = self
                    .presses_m
                    .front()
                    .is_some_and(|&at| (at - self.into_segment_m).abs() < 1e-9);
                if at_press {
                    self.presses_m.pop_front();
                } else {
                    self.next_pole += 1;
                }
            }
            (Key::PassEnd, Segment::Pass(p)) => {
                self.into_segment_m = 0.0;
                self.next_pole = 1;
                self.segment = if p + 1 < self.drive.passes {
                    Segment::Turn(p)
                } else {
                    Segment::Standing(p)
                };
            }
            (Key::PassStart, Segment::Turn(p)) => {
                self.into_segment_m = 0.0;
                self.segment = Segment::Pass(p + 1);
                self.plan_presses(p + 1);
            }
            _ => {}
        }
    }

    /// One sample period of driving.
    fn tick(&mut self) {
        let period_s = self.drive.sample_period_ms as f64 / 1000.0;
        let tick_end_ms = self.t_ms + self.drive.sample_period_ms as f64;
        if let Segment::Standing(_) = self.segment {
            self.t_ms = tick_end_ms;
            self.emit_sample();
            if self.t_ms - self.standing_from_ms >= 1000.0 {
                self.segment = Segment::Done;
            }
            return;
        }
        let wobble: f64 = self.rng.random_range(-1.0..=1.0);
        let speed = self.drive.speed_m_s * (1.0 + self.drive.speed_variation * wobble);
        // The slip drifts back towards its mean with a random push: a wheel on changing
        // soil, not white noise.
        let push: f64 = self.rng.random_range(-1.0..=1.0);
        let v = self.drive.slip_variation;
        self.slip_now += 0.1 * (self.drive.slip - self.slip_now) + 0.3 * v * push;
        self.slip_now = self
            .slip_now
            .clamp(self.drive.slip - 3.0 * v, self.drive.slip + 3.0 * v);
        let mut remaining = speed * period_s;
        while let Some((to_mark, key)) = self.next_mark() {
            if to_mark > remaining {
                break;
            }
            self.roll(to_mark.max(0.0), speed);
            remaining -= to_mark.max(0.0);
            self.reach(key);
            if matches!(self.segment, Segment::Standing(_)) {
                self.standing_from_ms = self.t_ms;
                return;
            }
        }
        self.roll(remaining, speed);
        self.t_ms = tick_end_ms.max(self.t_ms);
        self.emit_sample();
    }
}

impl Iterator for Simulator {
    type Item = Step;

    fn next(&mut self) -> Option<Step> {
        while self.queue.is_empty() {
            if self.segment == Segment::Done {
                return None;
            }
            self.tick();
        }
        self.queue.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::odometry::ImplementSpec;

    fn implement() -> Implement {
        Implement::new(&ImplementSpec::study()).expect("valid implement")
    }

    fn keys(steps: &[Step]) -> Vec<Key> {
        steps
            .iter()
            .filter_map(|s| match s.emitted {
                Emitted::Key(k) => Some(k),
                Emitted::Sample(_) => None,
            })
            .collect()
    }

    #[test]
    fn the_same_seed_gives_the_same_tractor() {
        let a: Vec<Step> = Simulator::new(
            &implement(),
            Drive {
                seed: 4,
                ..Drive::default()
            },
        )
        .collect();
        let b: Vec<Step> = Simulator::new(
            &implement(),
            Drive {
                seed: 4,
                ..Drive::default()
            },
        )
        .collect();
        let c: Vec<Step> = Simulator::new(
            &implement(),
            Drive {
                seed: 5,
                ..Drive::default()
            },
        )
        .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn seq_counts_every_message_and_time_never_runs_back() {
        let steps: Vec<Step> = Simulator::new(&implement(), Drive::default()).collect();
        for (i, s) in steps.iter().enumerate() {
            assert_eq!(s.seq, i as u64 + 1);
        }
        assert!(steps.windows(2).all(|w| w[0].t_ms <= w[1].t_ms));
        // Samples at 10 Hz: 2 x 292 m at 2.5 m/s is about 234 s.
        let last = steps.last().expect("steps").t_ms;
        assert!((225_000..245_000).contains(&last), "{last}");
    }

    #[test]
    fn keys_come_at_the_headlands_and_the_poles() {
        let drive = Drive {
            passes: 2,
            pass_length_m: 100.0,
            pole_spacing_m: Some(25.0),
            ..Drive::default()
        };
        let steps: Vec<Step> = Simulator::new(&implement(), drive).collect();
        use Key::*;
        let marker4 = [Marker, Marker, Marker, Marker];
        let expected: Vec<Key> = [
            vec![PassStart],
            marker4.to_vec(),
            vec![PassEnd, PassStart],
            marker4.to_vec(),
            vec![PassEnd],
        ]
        .concat();
        // The fourth pole stands at the pass end: the marker comes first.
        assert_eq!(keys(&steps), expected);
        for s in steps.iter().filter(|s| s.emitted == Emitted::Key(Marker)) {
            let pole_m = (s.true_distance_m / 25.0).round() * 25.0;
            assert!(
                (s.true_distance_m - pole_m).abs() < 1e-9,
                "{}",
                s.true_distance_m
            );
        }
    }

    #[test]
    fn counts_follow_the_slipping_wheel() {
        let imp = implement();
        let drive = Drive {
            passes: 1,
            pass_length_m: 100.0,
            slip: 0.04,
            slip_variation: 0.0,
            ..Drive::default()
        };
        let steps: Vec<Step> = Simulator::new(&imp, drive).collect();
        let counts = steps
            .iter()
            .rev()
            .find_map(|s| match s.emitted {
                Emitted::Sample(c) => Some(c),
                Emitted::Key(_) => None,
            })
            .expect("a sample");
        // 100 m of ground is 104 m of wheel: 104 / (pi 0.62 / 360) encoder pulses.
        let encoder = counts
            .get(imp.sensor_id("encoder").expect("encoder"))
            .expect("count")
            .0;
        let expected = (104.0 / (std::f64::consts::PI * 0.62 / 360.0)).floor() as u32;
        assert!(encoder.abs_diff(expected) <= 1, "{encoder} vs {expected}");
    }

    #[test]
    fn a_slip_field_varies_along_the_row_and_the_driver_presses_near_each_mark() {
        let imp = implement();
        let drive = Drive {
            passes: 2,
            pass_length_m: 1000.0,
            slip_field: Some(SlipField {
                amplitude: 0.01,
                wavelengths_m: (105.0, 450.0),
                drift_per_pass: 0.15,
            }),
            marks_m: vec![200.0, 400.0, 600.0, 800.0],
            mark_error_m: 0.5,
            ..Drive::default()
        };
        let sim = Simulator::new(&imp, drive.clone());
        // The field: around its mean, a few percent at most, and not the same everywhere.
        let slips: Vec<f64> = (0..=100)
            .map(|i| sim.field_slip(0, f64::from(i) * 10.0))
            .collect();
        let (lo, hi) = slips
            .iter()
            .fold((1.0f64, -1.0f64), |(l, h), &x| (l.min(x), h.max(x)));
        assert!(lo > 0.038 - 0.03 && hi < 0.038 + 0.03, "{lo} {hi}");
        assert!(hi - lo > 0.005, "it varies: {lo} {hi}");
        // Neighbouring metres are alike: no white noise. A metre apart the slip differs by
        // well under a tenth of its range.
        let step = (0..1000)
            .map(|i| {
                (sim.field_slip(0, f64::from(i) + 1.0) - sim.field_slip(0, f64::from(i))).abs()
            })
            .fold(0.0f64, f64::max);
        assert!(step < 0.1 * (hi - lo), "{step} vs {}", hi - lo);
        let steps: Vec<Step> = sim.collect();
        let presses: Vec<(u32, f64)> = steps
            .iter()
            .filter(|s| s.emitted == Emitted::Key(Key::Marker))
            .map(|s| (s.pass, s.true_distance_m))
            .collect();
        assert_eq!(presses.len(), 8, "four marks a pass");
        for (pass, at) in presses {
            let mark = if pass == 0 { at } else { 1000.0 - at };
            let nearest = (mark / 200.0).round() * 200.0;
            assert!((mark - nearest).abs() <= 0.5 + 1e-9, "pass {pass}: {at}");
        }
        // The same seed, the same field and presses.
        assert_eq!(steps, Simulator::new(&imp, drive).collect::<Vec<_>>());
    }
}
