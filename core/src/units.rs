//! Small domain types where a mix-up is possible.
//!
//! Distances stay `f64` metres with the unit in every name (`_m`, `_m_s`): they are
//! added, scaled and compared everywhere, and a newtype would only add noise. What does get
//! a type is what is easy to confuse: a wrapping pulse count is not a number of pulses, a
//! cell is two 1-based indices in a fixed order, and a direction is not a boolean.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A cumulative pulse count as a bridge reports it: unsigned 32-bit, wrapping to 0 after
/// `u32::MAX` (docs/bridge-protocol.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PulseCount(pub u32);

impl PulseCount {
    /// Pulses counted from `earlier` to `self`, modulo 2^32: a counter that wrapped is no
    /// jump. (A counter that went backwards shows as a huge count, which the plausibility
    /// rule then rejects.)
    pub fn since(self, earlier: PulseCount) -> u32 {
        self.0.wrapping_sub(earlier.0)
    }
}

/// A grid cell: `m` counts along the rows from the start edge, `n` across from the origin,
/// both from 1 (docs/method.md section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CellIndex {
    /// Along the rows, `1..=cells_along`.
    pub m: u32,
    /// Across the rows, `1..=cells_across`.
    pub n: u32,
}

impl fmt::Display for CellIndex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", self.m, self.n)
    }
}

/// The direction of a pass: forward is away from the start edge (`F = 1`), reverse is back
/// towards it (`F = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Away from the start edge.
    Forward,
    /// Towards the start edge.
    Reverse,
}

impl Direction {
    /// The other direction: each turn at the headland flips it.
    pub fn flipped(self) -> Direction {
        match self {
            Direction::Forward => Direction::Reverse,
            Direction::Reverse => Direction::Forward,
        }
    }

    /// The direction of pass `pass` (from 0) of a job whose first pass ran `start`: each
    /// turn at the headland flips it, so every other pass runs as the first.
    pub fn of_pass(start: Direction, pass: u32) -> Direction {
        if pass.is_multiple_of(2) {
            start
        } else {
            start.flipped()
        }
    }

    /// The name used on the wire and in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Reverse => "reverse",
        }
    }
}

/// A key the driver presses (docs/method.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Key {
    /// The next pass begins here: distance restarts from 0 and application resumes.
    PassStart,
    /// The headland is reached: application stops, the pass count rises, direction flips.
    PassEnd,
    /// Application stops within a pass; distance keeps counting.
    Pause,
    /// Application restarts after a pause.
    Resume,
    /// The implement is level with a marker pole.
    Marker,
}

impl Key {
    /// Every key, in the order the cab page shows them.
    pub const ALL: [Key; 5] = [
        Key::PassStart,
        Key::PassEnd,
        Key::Pause,
        Key::Resume,
        Key::Marker,
    ];

    /// The name used on the wire and in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Key::PassStart => "pass_start",
            Key::PassEnd => "pass_end",
            Key::Pause => "pause",
            Key::Resume => "resume",
            Key::Marker => "marker",
        }
    }

    /// The key with this wire name, if any.
    pub fn from_name(name: &str) -> Option<Key> {
        Key::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Hectares in an international acre (4,046.8564224 m², exactly).
pub const HECTARES_PER_ACRE: f64 = 0.404_685_642_24;
/// Kilograms in an avoirdupois pound, exactly.
pub const KG_PER_LB: f64 = 0.453_592_37;
/// Litres in a US gallon (231 cubic inches), exactly.
pub const LITRES_PER_GALLON: f64 = 3.785_411_784;

/// What a rate's unit means in figures: the area it is per (a hectare or an acre) and what
/// one of its product units is in kilograms or litres (docs/method.md section 6). A
/// prescription keeps its rates in its own unit, so `150` lb/ac is 150 in the upload, the
/// pages, the record and every export; only the implement's flow and the meter, which are
/// metric, see `metric_rate`. For `kg/ha` and `L/ha` every conversion is the identity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateUnit {
    /// Hectares in the unit's area: 1 for `/ha`, [`HECTARES_PER_ACRE`] for `/ac`.
    area_ha: f64,
    /// Kilograms (or litres) in one product unit: [`KG_PER_LB`] for `lb`,
    /// [`LITRES_PER_GALLON`] for `gal`, 1 for anything else (`kg`, `L`, `seeds`).
    metric: f64,
}

impl RateUnit {
    /// Kilograms (or litres, seeds) per hectare.
    pub const METRIC: RateUnit = RateUnit {
        area_ha: 1.0,
        metric: 1.0,
    };

    /// The meaning of `unit`, `<product>/ha` or `<product>/ac` (an unknown area counts as
    /// a hectare: a checked prescription has only these two).
    pub fn of(unit: &str) -> RateUnit {
        let (product, area) = split(unit);
        let area_ha = if area == "ac" { HECTARES_PER_ACRE } else { 1.0 };
        RateUnit {
            area_ha,
            metric: Measure::of(product).metric,
        }
    }

    /// Whether `area` (what follows the `/` of a unit) is one a rate can be per.
    pub fn is_area(area: &str) -> bool {
        matches!(area, "ha" | "ac")
    }

    /// Whether the unit is per acre: the pages then give areas in acres too.
    pub fn per_acre(self) -> bool {
        self.area_ha == HECTARES_PER_ACRE
    }

    /// `area_ha` in the unit's area (acres for `lb/ac`).
    pub fn area(self, area_ha: f64) -> f64 {
        area_ha / self.area_ha
    }

    /// The product a rate puts on `area_ha`, in the unit's product (lb for `lb/ac`).
    pub fn amount(self, rate: f64, area_ha: f64) -> f64 {
        rate * self.area(area_ha)
    }

    /// The rate `amount` (of the unit's product) over `area_ha` is.
    pub fn rate_of(self, amount: f64, area_ha: f64) -> f64 {
        amount / self.area(area_ha)
    }

    /// `rate` in kilograms (or litres) per hectare: what the implement's flow and meter
    /// work in.
    pub fn metric_rate(self, rate: f64) -> f64 {
        rate * self.metric / self.area_ha
    }

    /// `amount` of the unit's product in kilograms (or litres).
    pub fn metric_amount(self, amount: f64) -> f64 {
        amount * self.metric
    }
}

/// A unit's product and area: `("lb", "ac")` for `lb/ac` (an area left out counts as a
/// hectare).
fn split(unit: &str) -> (&str, &str) {
    unit.rsplit_once('/').unwrap_or((unit, "ha"))
}

/// What a rate's product measures.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// A mass: `kg`, `lb`, also of one nutrient (`kg N`).
    Mass,
    /// A volume: `L`, `gal`.
    Volume,
    /// Anything else (`seeds`, `名`), counted as it is.
    Count,
}

/// A product unit read: its kind, what one of it is in kilograms or litres, and what
/// follows the mass's name (` N` for `kg N`).
struct Measure<'a> {
    kind: Kind,
    metric: f64,
    rest: &'a str,
}

impl Measure<'_> {
    fn of(product: &str) -> Measure<'_> {
        let (head, rest) = match product.find(' ') {
            Some(at) => product.split_at(at),
            None => (product, ""),
        };
        let (kind, metric) = match head {
            "kg" => (Kind::Mass, 1.0),
            "lb" | "lbs" => (Kind::Mass, KG_PER_LB),
            "L" | "l" | "litres" | "liters" if rest.is_empty() => (Kind::Volume, 1.0),
            "gal" if rest.is_empty() => (Kind::Volume, LITRES_PER_GALLON),
            _ => (Kind::Count, 1.0),
        };
        match kind {
            Kind::Count => Measure {
                kind,
                metric,
                rest: product,
            },
            _ => Measure { kind, metric, rest },
        }
    }
}

/// The units a user reads the pages' figures in (docs/pages.md, "Units"): each
/// prescription's own (the default), metric, or US customary. Only what the pages show
/// converts; the API, the record and every export keep a prescription's own unit, so
/// what was uploaded comes back exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// Each prescription's rates in its own unit, as uploaded.
    #[default]
    AsGiven,
    /// Kilograms, litres and hectares.
    Metric,
    /// Pounds, US gallons and acres.
    Us,
}

impl Units {
    /// Every choice, in the order the pages offer them.
    pub const ALL: [Units; 3] = [Units::AsGiven, Units::Metric, Units::Us];

    /// The name used in the API and the database.
    pub fn as_str(self) -> &'static str {
        match self {
            Units::AsGiven => "as_given",
            Units::Metric => "metric",
            Units::Us => "us",
        }
    }

    /// The choice with this name, if any.
    pub fn from_name(name: &str) -> Option<Units> {
        Units::ALL.into_iter().find(|u| u.as_str() == name)
    }

    /// How a rate in `unit` reads in these units: `kg/ha` reads as `lb/ac` in US units,
    /// by exact factors; a product that is neither a mass nor a volume (`seeds/ha`) keeps
    /// its name and converts its area only.
    pub fn shown(self, unit: &str) -> Shown {
        let (product, area) = split(unit);
        let given = RateUnit::of(unit);
        let measure = Measure::of(product);
        let (name, metric, area_ha) = match self {
            Units::AsGiven => (product.to_string(), measure.metric, given.area_ha),
            Units::Metric | Units::Us => {
                let us = self == Units::Us;
                let (head, metric) = match (measure.kind, us) {
                    (Kind::Mass, false) => ("kg", 1.0),
                    (Kind::Mass, true) => ("lb", KG_PER_LB),
                    (Kind::Volume, false) => ("L", 1.0),
                    (Kind::Volume, true) => ("gal", LITRES_PER_GALLON),
                    (Kind::Count, _) => ("", 1.0),
                };
                let area_ha = if us { HECTARES_PER_ACRE } else { 1.0 };
                (format!("{head}{}", measure.rest), metric, area_ha)
            }
        };
        let area_name = match self {
            Units::AsGiven => area,
            Units::Metric => "ha",
            Units::Us => "ac",
        };
        Shown {
            unit: format!("{name}/{area_name}"),
            amount: measure.metric / metric,
            rate: measure.metric / metric * area_ha / given.area_ha,
            per_acre: area_ha == HECTARES_PER_ACRE,
            product: name,
        }
    }

    /// A mass in kilograms as these units show it: pounds in US units.
    pub fn mass(self, kg: f64) -> (f64, &'static str) {
        match self {
            Units::Us => (kg / KG_PER_LB, "lb"),
            _ => (kg, "kg"),
        }
    }

    /// A mass per hectare in kilograms as these units show it: pounds an acre in US units.
    pub fn mass_rate(self, kg_ha: f64) -> (f64, &'static str) {
        match self {
            Units::Us => (kg_ha / KG_PER_LB * HECTARES_PER_ACRE, "lb/ac"),
            _ => (kg_ha, "kg/ha"),
        }
    }
}

/// How a stored choice is read (the server's `#[sqlx(try_from = "String")]`).
impl TryFrom<String> for Units {
    type Error = String;

    fn try_from(name: String) -> Result<Units, String> {
        Units::from_name(&name).ok_or_else(|| format!("unknown units '{name}'"))
    }
}

/// A rate's unit as a reader sees it ([`Units::shown`]): its name, its product's, and the
/// exact factors from the prescription's own unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Shown {
    /// The unit shown: `lb/ac`.
    pub unit: String,
    /// Its product: `lb`.
    pub product: String,
    /// Whether areas read in acres (the hectares beside).
    pub per_acre: bool,
    rate: f64,
    amount: f64,
}

impl Shown {
    /// A rate in the prescription's unit, in the shown one.
    pub fn rate(&self, rate: f64) -> f64 {
        rate * self.rate
    }

    /// An amount of the prescription's product, in the shown product.
    pub fn amount(&self, amount: f64) -> f64 {
        amount * self.amount
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_other_pass_runs_as_the_first() {
        use Direction::{Forward, Reverse};
        for (start, pass, expected) in [
            (Forward, 0, Forward),
            (Forward, 1, Reverse),
            (Forward, 6, Forward),
            (Reverse, 0, Reverse),
            (Reverse, 3, Forward),
            (Reverse, u32::MAX, Forward),
        ] {
            assert_eq!(
                Direction::of_pass(start, pass),
                expected,
                "{start:?} {pass}"
            );
        }
    }

    #[test]
    fn pulse_difference_wraps_modulo_2_pow_32() {
        let cases = [
            (0, 0, 0),
            (10, 25, 15),
            (u32::MAX, 4, 5),
            (u32::MAX - 9, 0, 10),
            (5, 4, u32::MAX),
        ];
        for (earlier, later, expected) in cases {
            assert_eq!(
                PulseCount(later).since(PulseCount(earlier)),
                expected,
                "{earlier} -> {later}"
            );
        }
    }

    #[test]
    fn key_names_round_trip() {
        for key in Key::ALL {
            assert_eq!(Key::from_name(key.as_str()), Some(key));
        }
        assert_eq!(Key::from_name("PassStart"), None);
    }

    #[test]
    fn a_rate_in_pounds_an_acre_converts_exactly_where_the_implement_needs_kilograms() {
        let lb_ac = RateUnit::of("lb/ac");
        // 1 lb/ac is 0.45359237 kg over 0.40468564224 ha: 1.12085116 kg/ha (1 gal/ac 9.35395623 L/ha).
        assert!((lb_ac.metric_rate(1.0) - 1.120_851_156_6).abs() < 1e-9);
        // 150 lb/ac over one acre is 150 lb, and 150 lb over it is 150 lb/ac again.
        assert_eq!(lb_ac.amount(150.0, HECTARES_PER_ACRE), 150.0);
        assert_eq!(lb_ac.rate_of(150.0, HECTARES_PER_ACRE), 150.0);
        assert_eq!(lb_ac.metric_amount(1.0), KG_PER_LB);
        let gal_ac = RateUnit::of("gal/ac");
        assert!((gal_ac.metric_rate(1.0) - 9.353_956_229).abs() < 1e-9);
        // Metric units and unknown products are left as they are, exactly.
        for unit in ["kg/ha", "L/ha", "kg N/ha", "seeds/ha"] {
            let u = RateUnit::of(unit);
            assert_eq!(u, RateUnit::METRIC, "{unit}");
            assert_eq!(u.amount(0.1, 0.3), 0.1 * 0.3, "{unit}");
        }
        assert_eq!(RateUnit::of("seeds/ac").metric_rate(HECTARES_PER_ACRE), 1.0);
    }
    #[test]
    fn each_users_units_convert_a_rate_exactly_and_keep_what_is_neither_mass_nor_volume() {
        let cases = [
            // (units, unit, shown, rate factor, amount factor, per acre)
            (Units::AsGiven, "kg/ha", "kg/ha", 1.0, 1.0, false),
            (Units::AsGiven, "lb/ac", "lb/ac", 1.0, 1.0, true),
            (Units::Metric, "kg/ha", "kg/ha", 1.0, 1.0, false),
            (
                Units::Metric,
                "lb/ac",
                "kg/ha",
                KG_PER_LB / HECTARES_PER_ACRE,
                KG_PER_LB,
                false,
            ),
            (
                Units::Metric,
                "gal/ac",
                "L/ha",
                LITRES_PER_GALLON / HECTARES_PER_ACRE,
                LITRES_PER_GALLON,
                false,
            ),
            (
                Units::Us,
                "kg/ha",
                "lb/ac",
                HECTARES_PER_ACRE / KG_PER_LB,
                1.0 / KG_PER_LB,
                true,
            ),
            (
                Units::Us,
                "L/ha",
                "gal/ac",
                HECTARES_PER_ACRE / LITRES_PER_GALLON,
                1.0 / LITRES_PER_GALLON,
                true,
            ),
            (
                Units::Us,
                "kg N/ha",
                "lb N/ac",
                HECTARES_PER_ACRE / KG_PER_LB,
                1.0 / KG_PER_LB,
                true,
            ),
            (
                Units::Metric,
                "lb N/ac",
                "kg N/ha",
                KG_PER_LB / HECTARES_PER_ACRE,
                KG_PER_LB,
                false,
            ),
            (
                Units::Us,
                "seeds/ha",
                "seeds/ac",
                HECTARES_PER_ACRE,
                1.0,
                true,
            ),
            (
                Units::Metric,
                "seeds/ac",
                "seeds/ha",
                1.0 / HECTARES_PER_ACRE,
                1.0,
                false,
            ),
            (Units::Us, "lb/ac", "lb/ac", 1.0, 1.0, true),
        ];
        for (units, unit, shown, rate, amount, per_acre) in cases {
            let s = units.shown(unit);
            assert_eq!(s.unit, shown, "{units:?} {unit}");
            assert!(
                (s.rate(1.0) - rate).abs() < 1e-12,
                "{units:?} {unit}: {}",
                s.rate(1.0)
            );
            assert!((s.amount(1.0) - amount).abs() < 1e-12, "{units:?} {unit}");
            assert_eq!(s.per_acre, per_acre, "{units:?} {unit}");
            assert!(
                s.unit.starts_with(&format!("{}/", s.product)),
                "{units:?} {unit}"
            );
        }
        // 150 kg/ha is 133.83 lb/ac, and back again.
        let there = Units::Us.shown("kg/ha").rate(150.0);
        assert!((there - 133.826_868_2).abs() < 1e-6, "{there}");
        assert!((Units::Metric.shown("lb/ac").rate(there) - 150.0).abs() < 1e-9);
        assert_eq!(Units::Us.mass(KG_PER_LB), (1.0, "lb"));
        assert_eq!(Units::Metric.mass_rate(54.0), (54.0, "kg/ha"));
        for u in Units::ALL {
            assert_eq!(Units::from_name(u.as_str()), Some(u));
        }
    }
}
