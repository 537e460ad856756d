//! The simulated metering drive: the product a rate controller's drive puts out when it
//! is told a flow, counted as a meter sensor's pulses (docs/method.md section 11).
//!
//! A real drive (a feed roller, a spinner's gate, a pump) does not follow its command at
//! once. It starts after a dead time (the controller's cycle, the product falling from
//! the roller to the ground) and then closes on the new flow as a first-order lag, so
//! after a step the delivered flow has covered half of the change at
//! `delay + lag ln 2`: the T50 a job measures. Around what the lag gives, the flow wanders
//! by a few percent as a roller's uneven fill does, slowly rather than as white noise. A
//! hopper, when given, empties: once that much product has gone out the drive turns no
//! more. The meter on the drive gives one pulse per `kg_per_pulse` of product, counted
//! cumulatively and wrapping at 2^32 like a bridge's counter; the part of a pulse not yet
//! out is kept for the next.
//!
//! Time is the simulation's clock (`t_ms`, as on the samples). Between the moments the
//! drive is told of, the lag is integrated exactly, so the product out does not depend on
//! how finely the drive is advanced. Randomness is a seeded ChaCha generator, so a seed
//! replays the same drive.

use crate::odometry::MAX_METERING_DELAY_S;
use crate::units::PulseCount;
use crate::wire::Command;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// The longest lag (time constant) a drive may have, seconds.
pub const MAX_LAG_S: f64 = 30.0;
/// The most a drive's flow may wander, as a fraction of its flow.
pub const MAX_NOISE: f64 = 0.5;
/// How long the flow's wander stays alike, seconds: a roller's fill changes over about a
/// turn, not from one sample to the next.
const NOISE_CORRELATION_S: f64 = 1.0;

/// A product flow, kg/s. Never negative and never NaN: the only ways in say their unit.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct Flow(f64);

impl Flow {
    /// No flow.
    pub const ZERO: Flow = Flow(0.0);

    /// A flow of `kg_s` kg a second; a negative or non-finite one is no flow (a drive
    /// does not run backwards, and a broken figure must not run it flat out).
    pub fn kg_per_s(kg_s: f64) -> Flow {
        if kg_s.is_finite() && kg_s > 0.0 {
            Flow(kg_s)
        } else {
            Flow::ZERO
        }
    }

    /// A flow of `kg_min` kg a minute, as rate commands give it.
    pub fn kg_per_min(kg_min: f64) -> Flow {
        Flow::kg_per_s(kg_min / 60.0)
    }

    /// The flow in kg a second.
    pub fn as_kg_per_s(self) -> f64 {
        self.0
    }
}

/// The flow a rate command asks the drive for: its `flow_kg_min` while it is applying,
/// none otherwise.
///
/// With sections, the drive is the implement's whole: it puts out the share of the
/// implement's flow that the applying sections' rates make, `sum(rate_k) / (K rate)`
/// over the `K` sections, taking them as equal in width (a command does not carry their
/// widths). A command that applies no section asks for nothing.
pub fn commanded_flow(command: &Command) -> Flow {
    if !command.applying {
        return Flow::ZERO;
    }
    let whole = Flow::kg_per_min(command.flow_kg_min);
    if command.sections.is_empty() {
        return whole;
    }
    if !(command.rate.is_finite() && command.rate > 0.0) {
        return Flow::ZERO;
    }
    let applied: f64 = command
        .sections
        .iter()
        .filter(|s| s.applying)
        .map(|s| s.rate)
        .sum();
    let share = applied / (command.sections.len() as f64 * command.rate);
    Flow::kg_per_s(whole.as_kg_per_s() * share)
}

/// How a simulated drive behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterSpec {
    /// The product one meter pulse truly stands for, kg (what a perfect catch test would
    /// find).
    pub kg_per_pulse: f64,
    /// The dead time from a command to the drive starting to change, seconds.
    pub delay_s: f64,
    /// The first-order lag's time constant, seconds (0: the flow jumps after the dead
    /// time).
    pub lag_s: f64,
    /// How far the delivered flow wanders from the lagged command: its standard
    /// deviation, as a fraction (0.02 for two percent).
    pub noise: f64,
    /// The product in the hopper, kg: once that much has gone out the drive stops.
    /// `None`: it never runs empty.
    pub hopper_kg: Option<f64>,
    /// The random seed of the wander.
    pub seed: u64,
}

impl Default for MeterSpec {
    fn default() -> MeterSpec {
        MeterSpec {
            kg_per_pulse: 0.01,
            delay_s: 1.5,
            lag_s: 0.8,
            noise: 0.02,
            hopper_kg: None,
            seed: 1,
        }
    }
}

/// What is wrong with a [`MeterSpec`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MeterSpecError {
    /// `kg_per_pulse` is not a finite number above 0.
    #[error("the product per pulse must be a finite number of kg above 0, got {0}")]
    KgPerPulse(f64),
    /// `delay_s` is outside 0 to [`MAX_METERING_DELAY_S`].
    #[error("the dead time must be 0 to {MAX_METERING_DELAY_S} s, got {0}")]
    Delay(f64),
    /// `lag_s` is outside 0 to [`MAX_LAG_S`].
    #[error("the lag must be 0 to {MAX_LAG_S} s, got {0}")]
    Lag(f64),
    /// `noise` is outside 0 to [`MAX_NOISE`].
    #[error("the noise must be a fraction from 0 to {MAX_NOISE}, got {0}")]
    Noise(f64),
    /// `hopper_kg` is not a finite number above 0.
    #[error("the hopper must hold a finite number of kg above 0, got {0}")]
    Hopper(f64),
}

impl MeterSpec {
    /// Checks the spec.
    pub fn check(&self) -> Result<(), MeterSpecError> {
        let within = |x: f64, max: f64| x.is_finite() && (0.0..=max).contains(&x);
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(self.kg_per_pulse) {
            return Err(MeterSpecError::KgPerPulse(self.kg_per_pulse));
        }
        if !within(self.delay_s, MAX_METERING_DELAY_S) {
            return Err(MeterSpecError::Delay(self.delay_s));
        }
        if !within(self.lag_s, MAX_LAG_S) {
            return Err(MeterSpecError::Lag(self.lag_s));
        }
        if !within(self.noise, MAX_NOISE) {
            return Err(MeterSpecError::Noise(self.noise));
        }
        match self.hopper_kg {
            Some(kg) if !positive(kg) => Err(MeterSpecError::Hopper(kg)),
            _ => Ok(()),
        }
    }
}

/// A simulated metering drive with its meter sensor. See the module documentation.
#[derive(Debug, Clone)]
pub struct MeterDrive {
    spec: MeterSpec,
    rng: ChaCha8Rng,
    /// Commanded flows not yet in force: when each takes effect (the command's moment
    /// plus the dead time, simulation seconds) and the flow, in order.
    pending: VecDeque<(f64, f64)>,
    /// The latest flow commanded, kg/s, and when.
    commanded: (f64, f64),
    /// The flow the lag closes on now, kg/s.
    target: f64,
    /// The lagged flow now, before its wander, kg/s.
    lagged: f64,
    /// The wander now, a fraction of the flow.
    wander: f64,
    /// How far the drive has run, simulation seconds.
    now_s: f64,
    /// Product out so far, kg.
    delivered_kg: f64,
    empty: bool,
}

impl MeterDrive {
    /// A drive at rest at time 0, its meter at 0, with nothing commanded.
    pub fn new(spec: MeterSpec) -> Result<MeterDrive, MeterSpecError> {
        spec.check()?;
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x6d_6574_6572);
        let wander = spec.noise * unit_draw(&mut rng);
        Ok(MeterDrive {
            spec,
            rng,
            pending: VecDeque::new(),
            commanded: (0.0, 0.0),
            target: 0.0,
            lagged: 0.0,
            wander,
            now_s: 0.0,
            delivered_kg: 0.0,
            empty: false,
        })
    }

    /// The drive is told `flow` at `t_ms`: it takes effect a dead time later. A command
    /// stamped before an earlier one counts as given with it, so the drive never runs
    /// back in time; one that asks for the flow already asked for changes nothing.
    pub fn command(&mut self, t_ms: u64, flow: Flow) {
        let t = (t_ms as f64 / 1000.0).max(self.commanded.1);
        let flow = flow.as_kg_per_s();
        self.commanded.1 = t;
        if flow == self.commanded.0 {
            return;
        }
        self.commanded.0 = flow;
        self.pending.push_back((t + self.spec.delay_s, flow));
    }

    /// Runs the drive on to `t_ms` and answers the meter's count then: the whole pulses
    /// the product out so far makes, cumulative, wrapping at 2^32. A moment before the
    /// last one runs nothing.
    pub fn advance(&mut self, t_ms: u64) -> PulseCount {
        let t = t_ms as f64 / 1000.0;
        if t > self.now_s {
            self.wander_over(t - self.now_s);
            while let Some(&(at, flow)) = self.pending.front() {
                if at > t {
                    break;
                }
                self.run_until(at);
                self.target = flow;
                self.pending.pop_front();
            }
            self.run_until(t);
        }
        self.count()
    }

    /// The meter's count now.
    pub fn count(&self) -> PulseCount {
        // Truncating to 32 bits is exactly the wrap of a bridge's counter.
        PulseCount(self.pulses() as u32)
    }

    /// The meter's whole pulses so far, unwrapped.
    pub fn pulses(&self) -> u64 {
        (self.delivered_kg / self.spec.kg_per_pulse).floor() as u64
    }

    /// Product out so far, kg.
    pub fn delivered_kg(&self) -> f64 {
        self.delivered_kg
    }

    /// The flow the drive delivers now.
    pub fn flow(&self) -> Flow {
        if self.empty {
            return Flow::ZERO;
        }
        Flow::kg_per_s(self.lagged * (1.0 + self.wander))
    }

    /// Whether the hopper has run empty.
    pub fn is_empty(&self) -> bool {
        self.empty
    }

    /// The spec it runs by.
    pub fn spec(&self) -> &MeterSpec {
        &self.spec
    }

    /// The wander moves on over `h` seconds: an Ornstein-Uhlenbeck step, so its spread
    /// stays `noise` whatever the steps, and it forgets itself over
    /// [`NOISE_CORRELATION_S`].
    fn wander_over(&mut self, h: f64) {
        let keep = (-h / NOISE_CORRELATION_S).exp();
        let draw = unit_draw(&mut self.rng);
        self.wander = keep * self.wander + self.spec.noise * (1.0 - keep * keep).sqrt() * draw;
    }

    /// Runs the lag on to `b` seconds at the current target, exactly: over `h` the lagged
    /// flow `f` closes on the target `F` as `F + (f - F) e^(-h/lag)`, putting out
    /// `F h + (f - F) lag (1 - e^(-h/lag))`.
    fn run_until(&mut self, b: f64) {
        let h = b - self.now_s;
        if h <= 0.0 {
            return;
        }
        self.now_s = b;
        let (f, target, lag) = (self.lagged, self.target, self.spec.lag_s);
        let (out, next) = if lag > 0.0 {
            let keep = (-h / lag).exp();
            (
                target * h + (f - target) * lag * (1.0 - keep),
                target + (f - target) * keep,
            )
        } else {
            (target * h, target)
        };
        self.lagged = next;
        if self.empty {
            return;
        }
        self.delivered_kg += (1.0 + self.wander).max(0.0) * out;
        if let Some(hopper) = self.spec.hopper_kg
            && self.delivered_kg >= hopper
        {
            self.delivered_kg = hopper;
            self.empty = true;
        }
    }
}

/// A draw of mean 0 and standard deviation 1 (uniform, so it is bounded).
fn unit_draw(rng: &mut ChaCha8Rng) -> f64 {
    rng.random_range(-1.0..=1.0) * 3f64.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::SectionState;
    use proptest::prelude::*;

    /// The sample period the tests step by, ms.
    const STEP_MS: u64 = 100;

    fn drive(delay_s: f64, lag_s: f64, noise: f64, hopper_kg: Option<f64>) -> MeterDrive {
        MeterDrive::new(MeterSpec {
            kg_per_pulse: 0.01,
            delay_s,
            lag_s,
            noise,
            hopper_kg,
            seed: 7,
        })
        .expect("a valid drive")
    }

    /// Steps `drive` every [`STEP_MS`] until `until_ms`, answering `(t_ms, count, flow)`
    /// at each step.
    fn run(drive: &mut MeterDrive, from_ms: u64, until_ms: u64) -> Vec<(u64, u32, f64)> {
        (from_ms / STEP_MS + 1..=until_ms / STEP_MS)
            .map(|i| {
                let t = i * STEP_MS;
                let count = drive.advance(t);
                (t, count.0, drive.flow().as_kg_per_s())
            })
            .collect()
    }

    /// When the delivered flow first covers half of a step from 0 to `flow`, seconds.
    fn half_way_s(steps: &[(u64, u32, f64)], flow: f64) -> f64 {
        steps
            .iter()
            .find(|s| s.2 >= flow / 2.0)
            .map(|s| s.0 as f64 / 1000.0)
            .expect("the flow reaches half")
    }

    #[test]
    fn a_step_is_half_way_at_the_dead_time_plus_lag_ln_2() {
        // 1.5 s and 0.8 s: 1.5 + 0.8 ln 2 = 2.05 s.
        let expected = 1.5 + 0.8 * std::f64::consts::LN_2;
        let step = STEP_MS as f64 / 1000.0;
        for noise in [0.0, 0.02] {
            let mut d = drive(1.5, 0.8, noise, None);
            d.command(0, Flow::kg_per_s(1.0));
            let steps = run(&mut d, 0, 10_000);
            let half = half_way_s(&steps, 1.0);
            assert!(
                (half - expected).abs() <= step,
                "noise {noise}: half way at {half} s"
            );
            // Nothing at all before the dead time is over.
            assert!(steps.iter().filter(|s| s.0 <= 1_500).all(|s| s.1 == 0));
        }
        // Measured from the meter's pulses, as a job would: the mean flow over each step.
        let mut d = drive(1.5, 0.8, 0.0, None);
        d.command(3_000, Flow::kg_per_s(2.0));
        let steps = run(&mut d, 0, 12_000);
        let half = steps
            .windows(2)
            .find(|w| f64::from(w[1].1 - w[0].1) * 0.01 / step >= 1.0)
            .map(|w| (w[0].0 + w[1].0) as f64 / 2000.0 - 3.0)
            .expect("the meter reaches half");
        assert!((half - expected).abs() <= step, "{half}");
    }

    #[test]
    fn the_lag_follows_a_change_down_as_it_does_up() {
        let mut d = drive(1.0, 0.5, 0.0, None);
        d.command(0, Flow::kg_per_s(1.0));
        run(&mut d, 0, 20_000);
        assert!((d.flow().as_kg_per_s() - 1.0).abs() < 1e-9);
        d.command(20_000, Flow::kg_per_s(0.4));
        let steps = run(&mut d, 20_000, 30_000);
        // Half of the 0.6 kg/s change down at 1 + 0.5 ln 2 = 1.35 s after it.
        let half = steps
            .iter()
            .find(|s| s.2 <= 0.7)
            .map(|s| s.0 as f64 / 1000.0 - 20.0)
            .expect("half way down");
        assert!((half - 1.347).abs() <= 0.1, "{half}");
        assert!((d.flow().as_kg_per_s() - 0.4).abs() < 1e-6);
    }

    #[test]
    fn the_pulses_are_the_product_out_to_within_a_pulse() {
        let (delay, lag, flow) = (1.5, 0.8, 0.37);
        let mut d = drive(delay, lag, 0.0, None);
        d.command(0, Flow::kg_per_s(flow));
        for t_ms in (0..=60_000).step_by(STEP_MS as usize) {
            let count = d.advance(t_ms);
            // The integral of F (1 - e^(-(t - delay)/lag)) from the dead time on.
            let t = (t_ms as f64 / 1000.0 - delay).max(0.0);
            let out = flow * t - flow * lag * (1.0 - (-t / lag).exp());
            let metered = f64::from(count.0) * 0.01;
            assert!(
                metered <= out + 1e-9 && out < metered + 0.01 + 1e-9,
                "{t_ms}: {metered} vs {out}"
            );
            assert!((d.delivered_kg() - out).abs() < 1e-9, "{t_ms}");
        }
    }

    #[test]
    fn with_noise_the_product_wanders_but_keeps_to_the_command_over_time() {
        let mut d = drive(1.5, 0.8, 0.02, None);
        d.command(0, Flow::kg_per_s(0.5));
        let steps = run(&mut d, 0, 600_000);
        // After the start, the flow wanders by about 2 % either way, slowly.
        let flows: Vec<f64> = steps[100..].iter().map(|s| s.2).collect();
        let mean = flows.iter().sum::<f64>() / flows.len() as f64;
        let sd =
            (flows.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / flows.len() as f64).sqrt();
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        assert!((0.005..0.02).contains(&sd), "{sd}");
        // From one 100 ms step to the next it keeps most of its wander (e^-0.1 of it).
        let lagged: f64 = flows
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (flows.len() - 1) as f64;
        let correlation = lagged / (sd * sd);
        assert!(correlation > 0.8, "not white noise: {correlation}");
        // Ten minutes at 0.5 kg/s, less the 2.3 s the drive lags: 298.85 kg.
        let metered = f64::from(steps.last().expect("steps").1) * 0.01;
        assert!((metered - 298.85).abs() < 298.85 * 0.005, "{metered}");
        // The same seed, the same drive.
        let mut again = drive(1.5, 0.8, 0.02, None);
        again.command(0, Flow::kg_per_s(0.5));
        assert_eq!(run(&mut again, 0, 600_000), steps);
    }

    #[test]
    fn the_hopper_stops_the_drive_at_its_mass() {
        let mut d = drive(1.5, 0.8, 0.02, Some(2.0));
        d.command(0, Flow::kg_per_s(1.0));
        let steps = run(&mut d, 0, 20_000);
        assert!(d.is_empty());
        assert_eq!(d.delivered_kg(), 2.0);
        let last = steps.last().expect("steps").1;
        assert!((199..=200).contains(&last), "{last}");
        // Empty a little after 2 kg at about 1 kg/s: from then on, no pulse and no flow.
        let emptied = steps
            .iter()
            .position(|s| s.0 > 2_000 && s.2 == 0.0)
            .expect("it stops");
        assert!(
            (4_000..5_000).contains(&steps[emptied].0),
            "{}",
            steps[emptied].0
        );
        assert!(steps[emptied..].iter().all(|s| s.1 == last && s.2 == 0.0));
        d.command(20_000, Flow::kg_per_s(5.0));
        assert_eq!(run(&mut d, 20_000, 40_000).last().expect("steps").1, last);
    }

    #[test]
    fn no_command_no_pulses() {
        let mut d = drive(1.5, 0.8, 0.05, None);
        assert!(
            run(&mut d, 0, 120_000)
                .iter()
                .all(|s| s.1 == 0 && s.2 == 0.0)
        );
        // Nor after a stop has taken effect and the lag has died away.
        d.command(120_000, Flow::kg_per_s(1.0));
        d.command(130_000, Flow::ZERO);
        run(&mut d, 120_000, 200_000);
        let resting = d.count();
        assert!(resting.0 > 0);
        assert!(
            run(&mut d, 200_000, 260_000)
                .iter()
                .all(|s| s.1 == resting.0)
        );
    }

    #[test]
    fn the_counter_wraps_at_32_bits() {
        let mut d = MeterDrive::new(MeterSpec {
            kg_per_pulse: 1e-6,
            noise: 0.0,
            ..MeterSpec::default()
        })
        .expect("valid");
        d.command(0, Flow::kg_per_s(1_000.0));
        d.advance(6_000_000);
        assert!(d.pulses() > u64::from(u32::MAX));
        assert_eq!(d.count().0, d.pulses() as u32);
    }

    #[test]
    fn commands_become_flows() {
        let command = Command {
            seq: 4,
            job_id: 1,
            applying: true,
            m: Some(3),
            n: Some(1),
            rate: 180.0,
            unit: "kg/ha".into(),
            speed_m_s: 2.5,
            flow_kg_min: 9.72,
            sections: Vec::new(),
        };
        assert!((commanded_flow(&command).as_kg_per_s() - 0.162).abs() < 1e-12);
        let stopped = Command {
            applying: false,
            ..command.clone()
        };
        assert_eq!(commanded_flow(&stopped), Flow::ZERO);
        let section = |applying, rate| SectionState {
            m: Some(3),
            n: Some(1),
            rate,
            applying,
        };
        // Two of three sections at the whole's rate, one shut: two thirds of the flow.
        let sectioned = Command {
            sections: vec![
                section(true, 180.0),
                section(true, 180.0),
                section(false, 0.0),
            ],
            ..command.clone()
        };
        assert!((commanded_flow(&sectioned).as_kg_per_s() - 0.108).abs() < 1e-12);
        for bad in [f64::NAN, f64::INFINITY, -3.0] {
            let broken = Command {
                flow_kg_min: bad,
                ..command.clone()
            };
            assert_eq!(commanded_flow(&broken), Flow::ZERO, "{bad}");
        }
    }

    #[test]
    fn bad_specs_are_refused_naming_what() {
        let ok = MeterSpec::default();
        assert_eq!(ok.check(), Ok(()));
        let cases = [
            (
                MeterSpec {
                    kg_per_pulse: 0.0,
                    ..ok
                },
                MeterSpecError::KgPerPulse(0.0),
            ),
            (
                MeterSpec {
                    delay_s: -1.0,
                    ..ok
                },
                MeterSpecError::Delay(-1.0),
            ),
            (MeterSpec { lag_s: 31.0, ..ok }, MeterSpecError::Lag(31.0)),
            (MeterSpec { noise: 0.6, ..ok }, MeterSpecError::Noise(0.6)),
            (
                MeterSpec {
                    hopper_kg: Some(-2.0),
                    ..ok
                },
                MeterSpecError::Hopper(-2.0),
            ),
        ];
        for (spec, expected) in cases {
            assert_eq!(MeterDrive::new(spec).map(|_| ()), Err(expected));
        }
    }

    /// The drive told a job's commands, its meter read back by the job: with the drive's
    /// own product per pulse, the job measures the product it commanded, less what the
    /// lag still owed when each pass ended.
    #[test]
    fn a_job_measures_the_drive_it_commands() {
        use crate::grid::{FieldGrid, GridSpec};
        use crate::job::{Input, Job, JobConfig, Metering};
        use crate::odometry::{Implement, ImplementSpec, SensorSpec};
        use crate::simulate::{Drive, Simulator};
        let mut spec = ImplementSpec::study();
        spec.sensors.push(SensorSpec::meter("meter"));
        let implement = Implement::new(&spec).expect("implement");
        let meter = implement.meter(None).expect("a meter");
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: 7,
            cells_across: 2,
        })
        .expect("grid");
        let cells: Vec<String> = (1..=7)
            .flat_map(|m| (1..=2).map(move |n| (m, n)))
            .map(|(m, n)| format!(r#"{{"m":{m},"n":{n},"rate":{}}}"#, 100 * (1 + m % 2)))
            .collect();
        let text = format!(r#"{{"unit":"kg/ha","cells":[{}]}}"#, cells.join(","));
        let prescription =
            crate::prescription::parse_json(&grid, text.as_bytes(), f64::INFINITY).expect("ok");
        let mut job = Job::new(JobConfig {
            grid,
            implement: implement.clone(),
            prescription: prescription.into(),
            corrections: vec![crate::correction::Correction::Coefficient(0.038); 3],
            start_direction: crate::units::Direction::Forward,
            max_rate: f64::INFINITY,
            metering: Metering {
                kg_per_pulse: Some(0.01),
                ..Metering::default()
            },
            accuracy: Default::default(),
        });
        let mut drive = MeterDrive::new(MeterSpec::default()).expect("drive");
        let tractor = Drive {
            passes: 2,
            pass_length_m: 279.0,
            ..Drive::default()
        };
        for step in Simulator::new(&implement, tractor) {
            let mut input = step.input();
            if let Input::Sample(sample) = &mut input {
                sample.counts.set(meter, drive.advance(step.t_ms));
            }
            job.feed(input);
            drive.command(step.t_ms, commanded_flow(&job.command(1, step.seq)));
        }
        job.finish();
        let (commanded, measured) = job.stays().iter().fold((0.0, 0.0), |(c, m), s| {
            (c + s.amount_kg, m + s.measured_kg.expect("measured"))
        });
        // Both passes end in a 200 kg/ha cell, 0.18 kg/s at 2.5 m/s, with the drive still
        // owing (dead time + lag) of that flow: 0.83 kg in all. The rest is the wander
        // and the wavering speed at the ends.
        let owed = 2.0 * 0.18 * (1.5 + 0.8);
        assert!(
            (measured - (commanded - owed)).abs() < 0.015 * commanded,
            "{measured} kg measured of {commanded} kg commanded"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The lag is integrated exactly: however finely the drive is advanced, the same
        /// commands put out the same product.
        #[test]
        fn the_product_out_does_not_depend_on_the_steps(
            mut commands in proptest::collection::vec((0u64..60_000, 0.0f64..3.0), 1..12),
            steps in proptest::collection::vec(1u64..3_000, 1..60),
        ) {
            commands.sort_by_key(|c| c.0);
            let product = |steps: &[u64]| {
                let mut d = drive(1.5, 0.8, 0.0, None);
                let mut t = 0;
                let mut next = commands.iter().peekable();
                for &h in steps {
                    t += h;
                    while let Some(&&(at, flow)) = next.peek() {
                        if at > t {
                            break;
                        }
                        d.command(at, Flow::kg_per_s(flow));
                        next.next();
                    }
                    d.advance(t);
                }
                (t, d.delivered_kg())
            };
            let (end, coarse) = product(&steps);
            let mut fine = vec![10; (end / 10) as usize];
            if end % 10 > 0 {
                fine.push(end % 10);
            }
            let (_, finely) = product(&fine);
            prop_assert!((coarse - finely).abs() < 1e-9 * (1.0 + coarse), "{} vs {}", coarse, finely);
        }
    }
}
