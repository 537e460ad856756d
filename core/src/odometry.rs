//! From pulse counts to raw distance.
//!
//! A sensor turns with the ground wheel and gives `P` pulses a revolution; with wheel
//! diameter `D` and `N` pulses the raw distance is `S = N pi D / P` (docs/method.md section 1).
//! Several sensors may sit on the same wheel, each with its own `P`.
//!
//! Bridges report cumulative unsigned 32-bit counts since they booted. A [`Counter`] keeps
//! the reference reading of one sensor and turns each new reading into pulses: differences
//! are taken modulo 2^32, and a difference that would mean more than
//! [`MAX_PLAUSIBLE_SPEED_M_S`] since the previous accepted reading is rejected, leaving the
//! reference where it was (docs/bridge-protocol.md, "Rules the server applies").

use crate::units::PulseCount;
use crate::validate::{Checker, Invalid};
use serde::{Deserialize, Serialize};

/// The most sensors one implement may have on its wheel. Four covers every fitting seen
/// (the study used two) and lets a sample's counts live in a fixed array.
pub const MAX_SENSORS: usize = 4;

/// A pulse difference implying more than this speed is `implausible_count`.
pub const MAX_PLAUSIBLE_SPEED_M_S: f64 = 20.0;

/// The widest implement accepted, metres.
pub const MAX_WORKING_WIDTH_M: f64 = 60.0;
/// The longest metering delay an implement may declare, seconds (docs/api.md's limit).
pub const MAX_METERING_DELAY_S: f64 = 30.0;

/// The most sections an implement may have (a boom with a nozzle valve every half metre
/// of a 36 m boom needs 72; ISOBUS task controllers handle up to 256).
pub const MAX_SECTIONS: usize = 128;
/// How far the sections' widths may sum from the working width, metres.
const SECTION_SUM_TOLERANCE_M: f64 = 0.001;

/// The largest wheel accepted, metres.
pub const MAX_WHEEL_DIAMETER_M: f64 = 5.0;

/// The finest sensor accepted, pulses a revolution.
pub const MAX_PULSES_PER_REV: u32 = 100_000;

/// A sensor as a user describes it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct SensorSpec {
    /// The name bridges use in `counts` (`encoder`, `proximity`).
    #[cfg_attr(feature = "schema", schemars(regex(pattern = r"^[a-z0-9_-]{1,32}$")))]
    pub name: String,
    /// `P`: pulses a wheel revolution (an encoder's line count, a disc's pin count).
    #[cfg_attr(feature = "schema", schemars(range(min = 1, max = MAX_PULSES_PER_REV)))]
    pub pulses_per_rev: u32,
}

/// An implement as a user describes it (the API's implement shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ImplementSpec {
    /// `d`: the working width, metres.
    pub working_width_m: f64,
    /// `D`: the ground wheel's diameter, metres.
    pub wheel_diameter_m: f64,
    /// The sensors on the wheel, in the order their counts are kept.
    pub sensors: Vec<SensorSpec>,
    /// The sensor whose distance positions the implement; the others cross-check it.
    pub primary_sensor: String,
    /// The time from a rate command to the new rate on the ground (a spinner disc, an
    /// air boom), seconds; 0 when not given. Jobs then command each cell's rate this long
    /// before the implement reaches it (docs/method.md section 8).
    #[serde(default)]
    #[cfg_attr(feature = "schema", schemars(range(min = 0.0, max = MAX_METERING_DELAY_S)))]
    pub metering_delay_s: f64,
    /// The sections of a boom or spreader, left to right in the driving direction,
    /// their widths summing to `working_width_m`; none when the implement meters as one
    /// (docs/method.md section 9).
    #[serde(default)]
    pub sections: Vec<SectionSpec>,
}

/// One section of an implement, as a user describes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct SectionSpec {
    /// Its width, metres.
    pub width_m: f64,
}

impl ImplementSpec {
    /// The study's implement: a 3.6 m applicator on a 0.62 m ground wheel carrying a
    /// 360-line encoder and a 30-pin proximity switch, positioned by the proximity
    /// switch (which the study recommends as the cheaper of two equally good sensors).
    pub fn study() -> ImplementSpec {
        ImplementSpec {
            working_width_m: 3.6,
            wheel_diameter_m: 0.62,
            sensors: vec![
                SensorSpec {
                    name: "encoder".into(),
                    pulses_per_rev: 360,
                },
                SensorSpec {
                    name: "proximity".into(),
                    pulses_per_rev: 30,
                },
            ],
            primary_sensor: "proximity".into(),
            metering_delay_s: 0.0,
            sections: Vec::new(),
        }
    }
}

/// Names a sensor of one implement by its place in [`Implement::sensors`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct SensorId(pub u8);

impl SensorId {
    /// The index into per-sensor arrays.
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

/// A checked sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Its name.
    pub name: String,
    /// `P`.
    pub pulses_per_rev: u32,
    /// `pi D / P`: the distance one pulse stands for, metres.
    pub metres_per_pulse: f64,
}

/// A checked implement. [`Implement::new`] is the only way to make one.
#[derive(Debug, Clone, PartialEq)]
pub struct Implement {
    working_width_m: f64,
    wheel_diameter_m: f64,
    metering_delay_s: f64,
    sections: Vec<f64>,
    sensors: Vec<Sensor>,
    primary: SensorId,
}

fn valid_sensor_name(name: &str) -> bool {
    (1..=32).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
}

/// Sections: at most [`MAX_SECTIONS`], each wider than 0, together as wide as the
/// implement.
fn check_sections(c: &mut Checker, spec: &ImplementSpec) {
    if spec.sections.is_empty() {
        return;
    }
    if spec.sections.len() > MAX_SECTIONS {
        c.problem(
            "sections",
            format!(
                "may list at most {MAX_SECTIONS} sections, got {}",
                spec.sections.len()
            ),
        );
        return;
    }
    for (i, section) in spec.sections.iter().enumerate() {
        c.positive(&format!("sections[{i}].width_m"), section.width_m);
    }
    let sum: f64 = spec.sections.iter().map(|s| s.width_m).sum();
    if sum.is_finite()
        && spec.working_width_m.is_finite()
        && (sum - spec.working_width_m).abs() > SECTION_SUM_TOLERANCE_M
    {
        c.problem(
            "sections",
            format!(
                "the widths must sum to working_width_m ({} m), got {} m",
                spec.working_width_m,
                (sum * 1000.0).round() / 1000.0
            ),
        );
    }
}

impl Implement {
    /// Checks an implement description, naming every bad field.
    pub fn new(spec: &ImplementSpec) -> Result<Implement, Invalid> {
        let mut c = Checker::new();
        c.positive("working_width_m", spec.working_width_m);
        if spec.working_width_m > MAX_WORKING_WIDTH_M {
            c.problem(
                "working_width_m",
                format!("must be at most {MAX_WORKING_WIDTH_M} m"),
            );
        }
        c.positive("wheel_diameter_m", spec.wheel_diameter_m);
        if spec.wheel_diameter_m > MAX_WHEEL_DIAMETER_M {
            c.problem(
                "wheel_diameter_m",
                format!("must be at most {MAX_WHEEL_DIAMETER_M} m"),
            );
        }
        if spec.sensors.is_empty() || spec.sensors.len() > MAX_SENSORS {
            c.problem("sensors", format!("must list 1 to {MAX_SENSORS} sensors"));
        }
        for (i, s) in spec.sensors.iter().enumerate() {
            if !valid_sensor_name(&s.name) {
                c.problem(
                    format!("sensors[{i}].name"),
                    "must be 1 to 32 characters of a-z, 0-9, '_' or '-'",
                );
            } else if spec.sensors[..i].iter().any(|o| o.name == s.name) {
                c.problem(
                    format!("sensors[{i}].name"),
                    format!("'{}' is listed twice", s.name),
                );
            }
            if s.pulses_per_rev == 0 || s.pulses_per_rev > MAX_PULSES_PER_REV {
                c.problem(
                    format!("sensors[{i}].pulses_per_rev"),
                    format!("must be between 1 and {MAX_PULSES_PER_REV}"),
                );
            }
        }
        let primary = spec
            .sensors
            .iter()
            .position(|s| s.name == spec.primary_sensor);
        if primary.is_none() {
            c.problem(
                "primary_sensor",
                format!("'{}' is not one of the sensors", spec.primary_sensor),
            );
        }
        c.within_unit(
            "metering_delay_s",
            spec.metering_delay_s,
            0.0,
            MAX_METERING_DELAY_S,
            "s",
        );
        check_sections(&mut c, spec);
        let circumference = std::f64::consts::PI * spec.wheel_diameter_m;
        let implement = Implement {
            working_width_m: spec.working_width_m,
            wheel_diameter_m: spec.wheel_diameter_m,
            metering_delay_s: spec.metering_delay_s,
            sections: spec.sections.iter().map(|s| s.width_m).collect(),
            sensors: spec
                .sensors
                .iter()
                .map(|s| Sensor {
                    name: s.name.clone(),
                    pulses_per_rev: s.pulses_per_rev,
                    metres_per_pulse: circumference / f64::from(s.pulses_per_rev.max(1)),
                })
                .collect(),
            primary: SensorId(primary.unwrap_or(0) as u8),
        };
        c.finish(implement)
    }

    /// `d`, metres.
    pub fn working_width_m(&self) -> f64 {
        self.working_width_m
    }

    /// `D`, metres.
    pub fn wheel_diameter_m(&self) -> f64 {
        self.wheel_diameter_m
    }

    /// The time from a rate command to the rate on the ground, seconds.
    pub fn metering_delay_s(&self) -> f64 {
        self.metering_delay_s
    }

    /// The sections' widths, left to right in the driving direction; empty when the
    /// implement meters as one.
    pub fn sections(&self) -> &[f64] {
        &self.sections
    }

    /// The sensors, indexed by [`SensorId`].
    pub fn sensors(&self) -> &[Sensor] {
        &self.sensors
    }

    /// One sensor.
    pub fn sensor(&self, id: SensorId) -> &Sensor {
        &self.sensors[id.index()]
    }

    /// The sensor that positions the implement.
    pub fn primary(&self) -> SensorId {
        self.primary
    }

    /// The sensor of this name.
    pub fn sensor_id(&self, name: &str) -> Option<SensorId> {
        self.sensors
            .iter()
            .position(|s| s.name == name)
            .map(|i| SensorId(i as u8))
    }

    /// Every sensor id.
    pub fn sensor_ids(&self) -> impl Iterator<Item = SensorId> + use<> {
        (0..self.sensors.len() as u8).map(SensorId)
    }

    /// Equation 1, `S = N pi D / P`, for one sensor.
    pub fn raw_distance_m(&self, id: SensorId, pulses: u64) -> f64 {
        pulses as f64 * self.sensor(id).metres_per_pulse
    }
}

/// The counts of one sample, per sensor of the implement; `None` where a sensor gave none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorCounts(pub [Option<PulseCount>; MAX_SENSORS]);

impl SensorCounts {
    /// Counts for the first sensors in order.
    pub fn from_slice(counts: &[u32]) -> SensorCounts {
        let mut out = SensorCounts::default();
        for (slot, &c) in out.0.iter_mut().zip(counts) {
            *slot = Some(PulseCount(c));
        }
        out
    }

    /// The count of one sensor.
    pub fn get(&self, id: SensorId) -> Option<PulseCount> {
        self.0.get(id.index()).copied().flatten()
    }

    /// Sets the count of one sensor.
    pub fn set(&mut self, id: SensorId, count: PulseCount) {
        self.0[id.index()] = Some(count);
    }
}

/// What a new reading of one sensor meant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    /// The first reading of this counter: it becomes the reference, no distance yet.
    Reference,
    /// Accepted: this many pulses since the previous accepted reading.
    Advanced(u32),
    /// Rejected: the difference would mean this speed. The reference stays.
    Implausible {
        /// The pulse difference, modulo 2^32.
        pulses: u32,
        /// The speed it would mean, m/s (infinite when no time passed).
        speed_m_s: f64,
    },
}

/// The reference reading of one sensor's counter within one boot epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counter {
    reference: Option<(PulseCount, u64)>,
}

impl Counter {
    /// A counter that takes its first reading as the reference: a job attached to a bridge
    /// that has been counting for a while starts from wherever the count is.
    pub fn new() -> Counter {
        Counter::default()
    }

    /// A counter of a new boot epoch: the bridge's counts restarted at 0 at `t_ms = 0`, so
    /// the pulses of its first reading are distance driven since the boot.
    pub fn new_epoch() -> Counter {
        Counter {
            reference: Some((PulseCount(0), 0)),
        }
    }

    /// Reads a new cumulative count taken at `t_ms`, for a sensor of `metres_per_pulse`.
    pub fn read(&mut self, count: PulseCount, t_ms: u64, metres_per_pulse: f64) -> Reading {
        let Some((previous, previous_t_ms)) = self.reference else {
            self.reference = Some((count, t_ms));
            return Reading::Reference;
        };
        let pulses = count.since(previous);
        // A clock that stepped back within a boot gives no time for the distance to be
        // driven in; treating it as zero time makes any movement implausible.
        let seconds = t_ms.saturating_sub(previous_t_ms) as f64 / 1000.0;
        let distance = f64::from(pulses) * metres_per_pulse;
        // One pulse of slack keeps the quantisation of coarse sensors from tripping the rule.
        if distance - metres_per_pulse > MAX_PLAUSIBLE_SPEED_M_S * seconds {
            let speed_m_s = if seconds > 0.0 {
                distance / seconds
            } else {
                f64::INFINITY
            };
            return Reading::Implausible { pulses, speed_m_s };
        }
        self.reference = Some((count, t_ms.max(previous_t_ms)));
        Reading::Advanced(pulses)
    }
}

/// Every sensor's counter and the pulses accepted since it started: the distance part of
/// a job or a live calibration run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Odometer {
    counters: [Counter; MAX_SENSORS],
    pulses: [u64; MAX_SENSORS],
}

impl Odometer {
    /// An odometer whose counters take their first readings as references.
    pub fn new() -> Odometer {
        Odometer::default()
    }

    /// The bridge began a new counter epoch: every count restarts from 0 at `t_ms = 0`.
    /// Pulses already accepted stay.
    pub fn new_epoch(&mut self) {
        self.counters = [Counter::new_epoch(); MAX_SENSORS];
    }

    /// Reads one sample's counts; answers, per sensor, the speed of a rejected
    /// (implausible) reading.
    pub fn read(
        &mut self,
        implement: &Implement,
        counts: &SensorCounts,
        t_ms: u64,
    ) -> [Option<f64>; MAX_SENSORS] {
        let mut implausible = [None; MAX_SENSORS];
        for id in implement.sensor_ids() {
            let Some(count) = counts.get(id) else {
                continue;
            };
            let metres_per_pulse = implement.sensor(id).metres_per_pulse;
            match self.counters[id.index()].read(count, t_ms, metres_per_pulse) {
                Reading::Reference => {}
                Reading::Advanced(pulses) => self.pulses[id.index()] += u64::from(pulses),
                Reading::Implausible { speed_m_s, .. } => implausible[id.index()] = Some(speed_m_s),
            }
        }
        implausible
    }

    /// Accepted pulses of one sensor since the odometer started.
    pub fn pulses(&self, id: SensorId) -> u64 {
        self.pulses[id.index()]
    }

    /// Raw distance of one sensor since the odometer started (equation 1).
    pub fn raw_m(&self, implement: &Implement, id: SensorId) -> f64 {
        implement.raw_distance_m(id, self.pulses(id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_implement() -> Implement {
        Implement::new(&ImplementSpec::study()).expect("valid implement")
    }

    #[test]
    fn equation_1_gives_distance_per_sensor() {
        let imp = paper_implement();
        let enc = imp.sensor_id("encoder").expect("encoder");
        let prox = imp.sensor_id("proximity").expect("proximity");
        // One revolution each: 360 encoder pulses and 30 proximity pulses are pi * 0.62 m.
        let rev = std::f64::consts::PI * 0.62;
        assert!((imp.raw_distance_m(enc, 360) - rev).abs() < 1e-12);
        assert!((imp.raw_distance_m(prox, 30) - rev).abs() < 1e-12);
        assert!((imp.raw_distance_m(prox, 3000) - 100.0 * rev).abs() < 1e-9);
        assert_eq!(imp.primary(), prox);
    }

    #[test]
    fn counter_wrapping_through_2_pow_32_is_no_jump() {
        let mut c = Counter::new();
        assert_eq!(
            c.read(PulseCount(u32::MAX - 2), 0, 0.01),
            Reading::Reference
        );
        assert_eq!(c.read(PulseCount(7), 100, 0.01), Reading::Advanced(10));
        assert_eq!(c.read(PulseCount(17), 200, 0.01), Reading::Advanced(10));
    }

    #[test]
    fn implausible_jump_is_rejected_and_the_reference_stays() {
        let mpp = 0.065;
        let mut c = Counter::new();
        c.read(PulseCount(100), 1000, mpp);
        // 20 m/s over 0.1 s is 2 m, about 31 pulses; 400 pulses is 26 m.
        match c.read(PulseCount(500), 1100, mpp) {
            Reading::Implausible { pulses, speed_m_s } => {
                assert_eq!(pulses, 400);
                assert!((speed_m_s - 260.0).abs() < 1e-9);
            }
            other => panic!("expected implausible, got {other:?}"),
        }
        // The next reading is measured from 100, not 500.
        assert_eq!(c.read(PulseCount(110), 1200, mpp), Reading::Advanced(10));
        // A counter that went backwards is a huge forward jump, so it is rejected too.
        assert!(matches!(
            c.read(PulseCount(105), 1300, mpp),
            Reading::Implausible { .. }
        ));
        // Movement with no time passed cannot be plausible.
        assert!(matches!(
            c.read(PulseCount(120), 1200, mpp),
            Reading::Implausible { .. }
        ));
        assert_eq!(c.read(PulseCount(110), 1200, mpp), Reading::Advanced(0));
    }

    #[test]
    fn sections_must_be_positive_and_as_wide_as_the_implement() {
        let with = |widths: &[f64]| ImplementSpec {
            working_width_m: 12.0,
            sections: widths
                .iter()
                .map(|&width_m| SectionSpec { width_m })
                .collect(),
            ..ImplementSpec::study()
        };
        let ok = Implement::new(&with(&[4.0, 4.0, 4.0])).expect("valid");
        assert_eq!(ok.sections(), &[4.0, 4.0, 4.0]);
        let err = Implement::new(&with(&[4.0, 0.0, 4.0]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("sections[1].width_m"), "{err}");
        let err = Implement::new(&with(&[4.0, 4.0])).unwrap_err().to_string();
        assert!(
            err.contains("sections") && err.contains("sum to working_width_m (12 m), got 8 m"),
            "{err}"
        );
        let many = vec![12.0 / 200.0; 200];
        let err = Implement::new(&with(&many)).unwrap_err().to_string();
        assert!(err.contains("at most 128 sections, got 200"), "{err}");
    }

    #[test]
    fn plausible_limit_is_twenty_metres_a_second() {
        // 1 cm pulses over one second: 2000 pulses is exactly 20 m/s, 2002 is beyond the
        // one-pulse slack.
        let mut c = Counter::new();
        c.read(PulseCount(0), 0, 0.01);
        assert_eq!(
            c.read(PulseCount(2001), 1000, 0.01),
            Reading::Advanced(2001)
        );
        assert!(matches!(
            c.read(PulseCount(4003), 2000, 0.01),
            Reading::Implausible { .. }
        ));
    }

    #[test]
    fn a_new_epoch_counts_from_zero_at_boot() {
        let mut c = Counter::new_epoch();
        assert_eq!(c.read(PulseCount(40), 500, 0.065), Reading::Advanced(40));
    }

    #[test]
    fn every_bad_implement_field_is_named() {
        let err = Implement::new(&ImplementSpec {
            metering_delay_s: 0.0,
            sections: Vec::new(),
            working_width_m: -1.0,
            wheel_diameter_m: 9.0,
            sensors: vec![
                SensorSpec {
                    name: "enc".into(),
                    pulses_per_rev: 0,
                },
                SensorSpec {
                    name: "enc".into(),
                    pulses_per_rev: 30,
                },
                SensorSpec {
                    name: "Bad Name".into(),
                    pulses_per_rev: 30,
                },
            ],
            primary_sensor: "wheel".into(),
        })
        .unwrap_err();
        let fields: Vec<_> = err.0.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "working_width_m",
                "wheel_diameter_m",
                "sensors[0].pulses_per_rev",
                "sensors[1].name",
                "sensors[2].name",
                "primary_sensor"
            ]
        );
    }
}
