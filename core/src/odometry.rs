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

/// The plausibility bound of a meter sensor when it gives none, pulses a second.
pub const DEFAULT_METER_PULSES_PER_S: u32 = 5_000;
/// The highest plausibility bound a meter sensor may give, pulses a second.
pub const MAX_METER_PULSES_PER_S: u32 = 1_000_000;

/// A sensor's name as a pattern: 1 to 32 of `a`-`z`, `0`-`9`, `_` and `-` (the names
/// bridges send in `counts`), as [`Implement::new`] checks it.
pub const SENSOR_NAME_PATTERN: &str = "^[a-z0-9_-]{1,32}$";

/// What a sensor counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    /// Ground distance: a sensor on the ground wheel.
    #[default]
    Wheel,
    /// The metering drive: a shaft encoder on the feed roller or spinner drive, or a flow
    /// meter's pulses (docs/method.md section 12).
    Meter,
}

impl SensorKind {
    fn is_wheel(&self) -> bool {
        *self == SensorKind::Wheel
    }
}

/// A sensor as a user describes it. Its schema says the rules across its fields too: a
/// wheel sensor (any `kind` but `meter`) needs its `pulses_per_rev`, 1 or more, and has
/// no `section` or `max_pulses_per_s` (a meter's).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "schema",
    schemars(extend(
        "if" = {"required": ["kind"], "properties": {"kind": {"const": "meter"}}},
        "else" = {"required": ["pulses_per_rev"], "properties": {"pulses_per_rev": {"minimum": 1},
            "section": {"type": "null"}, "max_pulses_per_s": {"type": "null"}}}
    ))
)]
pub struct SensorSpec {
    /// The name bridges use in `counts` (`encoder`, `proximity`).
    #[cfg_attr(feature = "schema", schemars(regex(pattern = SENSOR_NAME_PATTERN)))]
    pub name: String,
    /// `P`: pulses a wheel revolution (an encoder's line count, a disc's pin count). A
    /// meter needs none; the product per pulse comes from its catch tests.
    /// Required (1 to [`MAX_PULSES_PER_REV`]) for a wheel sensor.
    #[serde(default)]
    #[cfg_attr(feature = "schema", schemars(range(min = 0, max = MAX_PULSES_PER_REV)))]
    pub pulses_per_rev: u32,
    /// What it counts: the ground wheel (the default) or the metering drive.
    #[serde(default, skip_serializing_if = "SensorKind::is_wheel")]
    pub kind: SensorKind,
    /// A meter's section (0-based, left to right), where the implement has sections and
    /// the controller meters each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub section: Option<u32>,
    /// A meter's plausibility bound, pulses a second
    /// ([`DEFAULT_METER_PULSES_PER_S`] when not given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "schema", schemars(range(min = 1, max = MAX_METER_PULSES_PER_S)))]
    pub max_pulses_per_s: Option<u32>,
}

impl SensorSpec {
    /// A sensor on the ground wheel giving `pulses_per_rev` pulses a revolution.
    pub fn wheel(name: &str, pulses_per_rev: u32) -> SensorSpec {
        SensorSpec {
            name: name.into(),
            pulses_per_rev,
            kind: SensorKind::Wheel,
            section: None,
            max_pulses_per_s: None,
        }
    }

    /// A meter sensor for the whole implement, with the default plausibility bound.
    pub fn meter(name: &str) -> SensorSpec {
        SensorSpec {
            name: name.into(),
            pulses_per_rev: 0,
            kind: SensorKind::Meter,
            section: None,
            max_pulses_per_s: None,
        }
    }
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
    /// Its width, metres (more than 0).
    #[cfg_attr(feature = "schema", schemars(extend("exclusiveMinimum" = 0)))]
    pub width_m: f64,
}

impl ImplementSpec {
    /// The names of the sensors on the ground wheel, in order: the ones a calibration
    /// measures and a job corrects (a meter counts product, not distance).
    pub fn wheel_sensor_names(&self) -> Vec<String> {
        self.sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Wheel)
            .map(|s| s.name.clone())
            .collect()
    }

    /// The study's implement: a 3.6 m applicator on a 0.62 m ground wheel carrying a
    /// 360-line encoder and a 30-pin proximity switch, positioned by the proximity
    /// switch (which the study recommends as the cheaper of two equally good sensors).
    pub fn study() -> ImplementSpec {
        ImplementSpec {
            working_width_m: 3.6,
            wheel_diameter_m: 0.62,
            sensors: vec![
                SensorSpec::wheel("encoder", 360),
                SensorSpec::wheel("proximity", 30),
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
    /// `P` (0 for a meter that gave none).
    pub pulses_per_rev: u32,
    /// `pi D / P`: the distance one pulse stands for, metres (0 for a meter: its pulses
    /// are product, not distance).
    pub metres_per_pulse: f64,
    /// What it counts.
    pub kind: SensorKind,
    /// A meter's section.
    pub section: Option<u32>,
    /// The most pulses a second it may plausibly give: for a wheel sensor, what
    /// [`MAX_PLAUSIBLE_SPEED_M_S`] means in its pulses.
    pub max_pulses_per_s: f64,
}

impl Sensor {
    /// Whether it counts the metering drive.
    pub fn is_meter(&self) -> bool {
        self.kind == SensorKind::Meter
    }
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

/// Meters: at most one for the whole implement, or on an implement with sections one per
/// section naming it; a bound of their own; a section or bound only on a meter.
fn check_meters(c: &mut Checker, spec: &ImplementSpec) {
    let sectioned = !spec.sections.is_empty();
    for (i, s) in spec.sensors.iter().enumerate() {
        let field = |f: &str| format!("sensors[{i}].{f}");
        if s.kind == SensorKind::Wheel {
            if s.section.is_some() {
                c.problem(field("section"), "only a meter sensor has a section");
            }
            if s.max_pulses_per_s.is_some() {
                c.problem(
                    field("max_pulses_per_s"),
                    "only a meter sensor has a bound of its own: a wheel sensor's is 20 m/s",
                );
            }
            continue;
        }
        if let Some(bound) = s.max_pulses_per_s
            && !(1..=MAX_METER_PULSES_PER_S).contains(&bound)
        {
            c.problem(
                field("max_pulses_per_s"),
                format!("must be between 1 and {MAX_METER_PULSES_PER_S}, got {bound}"),
            );
        }
        match (s.section, sectioned) {
            (Some(_), false) => c.problem(
                field("section"),
                "the implement has no sections: leave the meter's section out",
            ),
            (None, true) => c.problem(
                field("section"),
                "the implement has sections: name the section this meter meters",
            ),
            (Some(k), true) if k as usize >= spec.sections.len() => c.problem(
                field("section"),
                format!(
                    "must be one of the implement's {} sections (0 to {}), got {k}",
                    spec.sections.len(),
                    spec.sections.len() - 1
                ),
            ),
            _ => {}
        }
        let before = &spec.sensors[..i];
        if before
            .iter()
            .any(|o| o.kind == SensorKind::Meter && o.section == s.section)
        {
            c.problem(
                field("kind"),
                match s.section {
                    None => "the implement has a meter sensor already: at most one".to_string(),
                    Some(k) => format!("section {k} has a meter sensor already: at most one"),
                },
            );
        }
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
            let meter = s.kind == SensorKind::Meter;
            if (s.pulses_per_rev == 0 && !meter) || s.pulses_per_rev > MAX_PULSES_PER_REV {
                c.problem(
                    format!("sensors[{i}].pulses_per_rev"),
                    format!("must be between 1 and {MAX_PULSES_PER_REV}"),
                );
            }
        }
        check_meters(&mut c, spec);
        let primary = spec
            .sensors
            .iter()
            .position(|s| s.name == spec.primary_sensor);
        match primary.map(|i| spec.sensors[i].kind) {
            None => c.problem(
                "primary_sensor",
                format!("'{}' is not one of the sensors", spec.primary_sensor),
            ),
            Some(SensorKind::Meter) => c.problem(
                "primary_sensor",
                format!(
                    "'{}' is a meter sensor: the primary sensor must count the ground wheel",
                    spec.primary_sensor
                ),
            ),
            Some(SensorKind::Wheel) => {}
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
                .map(|s| {
                    let metres_per_pulse = match s.kind {
                        SensorKind::Wheel => circumference / f64::from(s.pulses_per_rev.max(1)),
                        SensorKind::Meter => 0.0,
                    };
                    let max_pulses_per_s = match s.kind {
                        SensorKind::Wheel => MAX_PLAUSIBLE_SPEED_M_S / metres_per_pulse,
                        SensorKind::Meter => {
                            f64::from(s.max_pulses_per_s.unwrap_or(DEFAULT_METER_PULSES_PER_S))
                        }
                    };
                    Sensor {
                        name: s.name.clone(),
                        pulses_per_rev: s.pulses_per_rev,
                        metres_per_pulse,
                        kind: s.kind,
                        section: s.section,
                        max_pulses_per_s,
                    }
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

    /// The ids of the sensors on the ground wheel: the ones that give distance.
    pub fn wheel_ids(&self) -> impl Iterator<Item = SensorId> + '_ {
        self.sensor_ids().filter(|&id| !self.sensor(id).is_meter())
    }

    /// The meter sensor of the whole implement (`section` `None`) or of one section.
    pub fn meter(&self, section: Option<u32>) -> Option<SensorId> {
        self.sensor_ids().find(|&id| {
            let s = self.sensor(id);
            s.is_meter() && s.section == section
        })
    }

    /// Whether it has a meter sensor.
    pub fn has_meter(&self) -> bool {
        self.sensors.iter().any(Sensor::is_meter)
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
        /// What it would mean a second (infinite when no time passed): m/s from
        /// [`Counter::read`], pulses from [`Counter::read_bounded`].
        per_s: f64,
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

    /// Reads a new cumulative count taken at `t_ms`, for a wheel sensor of
    /// `metres_per_pulse`.
    pub fn read(&mut self, count: PulseCount, t_ms: u64, metres_per_pulse: f64) -> Reading {
        match self.read_bounded(count, t_ms, MAX_PLAUSIBLE_SPEED_M_S / metres_per_pulse) {
            Reading::Implausible { pulses, per_s } => Reading::Implausible {
                pulses,
                per_s: per_s * metres_per_pulse,
            },
            reading => reading,
        }
    }

    /// Reads a new cumulative count taken at `t_ms`, for a sensor that may give at most
    /// `max_pulses_per_s` (a meter's own bound; a wheel sensor's is 20 m/s in its
    /// pulses). A rejected reading says the rate it implied in pulses a second.
    pub fn read_bounded(&mut self, count: PulseCount, t_ms: u64, max_pulses_per_s: f64) -> Reading {
        let Some((previous, previous_t_ms)) = self.reference else {
            self.reference = Some((count, t_ms));
            return Reading::Reference;
        };
        let pulses = count.since(previous);
        // A clock that stepped back within a boot gives no time for the distance to be
        // driven in; treating it as zero time makes any movement implausible.
        let seconds = t_ms.saturating_sub(previous_t_ms) as f64 / 1000.0;
        // One pulse of slack keeps the quantisation of coarse sensors from tripping the rule.
        if f64::from(pulses) - 1.0 > max_pulses_per_s * seconds {
            let per_s = if seconds > 0.0 {
                f64::from(pulses) / seconds
            } else {
                f64::INFINITY
            };
            return Reading::Implausible { pulses, per_s };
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
    /// (implausible) reading (for a meter, its pulses a second).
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
            let sensor = implement.sensor(id);
            match self.counters[id.index()].read_bounded(count, t_ms, sensor.max_pulses_per_s) {
                Reading::Reference => {}
                Reading::Advanced(pulses) => self.pulses[id.index()] += u64::from(pulses),
                Reading::Implausible { per_s, .. } => {
                    // A wheel sensor's says the speed; a meter's its pulses a second.
                    let metres_per_pulse = if sensor.is_meter() {
                        1.0
                    } else {
                        sensor.metres_per_pulse
                    };
                    implausible[id.index()] = Some(per_s * metres_per_pulse);
                }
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
            Reading::Implausible {
                pulses,
                per_s: speed_m_s,
            } => {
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
                SensorSpec::wheel("enc", 0),
                SensorSpec::wheel("enc", 30),
                SensorSpec::wheel("Bad Name", 30),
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

    #[test]
    fn meters_are_checked_field_by_field() {
        let mut spec = ImplementSpec::study();
        spec.sensors.push(SensorSpec::meter("meter"));
        let implement = Implement::new(&spec).expect("a meter on the study's implement");
        let meter = implement.meter(None).expect("its meter");
        assert!(implement.sensor(meter).is_meter());
        assert_eq!(implement.sensor(meter).max_pulses_per_s, 5_000.0);
        assert_eq!(implement.wheel_ids().count(), 2);

        let mut bad = spec.clone();
        bad.sensors.push(SensorSpec {
            section: Some(0),
            max_pulses_per_s: Some(0),
            ..SensorSpec::meter("second")
        });
        bad.sensors[0].max_pulses_per_s = Some(10);
        bad.primary_sensor = "meter".into();
        let fields: Vec<String> = Implement::new(&bad)
            .expect_err("bad meters")
            .0
            .iter()
            .map(|p| p.field.clone())
            .collect();
        assert_eq!(
            fields,
            [
                "sensors[0].max_pulses_per_s",
                "sensors[3].max_pulses_per_s",
                "sensors[3].section",
                "primary_sensor",
            ]
        );
    }
}
