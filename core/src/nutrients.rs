//! The nutrients a job put on: a product's contents (percent of mass of N, P2O5, K2O and
//! S) times the kilograms of product, per stay and for the field (docs/method.md
//! section 14).
//!
//! Amounts arrive in the prescription's product unit (kg, lb, litres, US gallons: see
//! [`RateUnit`]); nutrients are always kilograms and kilograms a hectare. A mass converts
//! by its exact factor (1 lb = 0.45359237 kg); a volume (litres, gallons) needs a liquid
//! product's density to become a mass, so a prescription per volume with a solid product
//! (or a liquid without a density) is refused before a job starts ([`product_kg_factor`]).
//! A unit that is not an amount of product at all (`kg N/ha`, `seeds/ha`) cannot carry
//! a product either: its rates are not kilograms of it.

use crate::units::RateUnit;
use crate::validate::Checker;
use serde::{Deserialize, Serialize};

/// The highest density a liquid product may have, kg a litre (the densest fertiliser
/// solutions are about 1.5; mercury is 13.5).
pub const MAX_DENSITY_KG_L: f64 = 5.0;

/// Whether a product is spread as granules or sprayed as a liquid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "lowercase")]
pub enum Form {
    /// Granules or powder: metered by mass.
    #[default]
    Solid,
    /// A solution or suspension: metered by volume or mass, with a density.
    Liquid,
}

impl Form {
    /// The stored and wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            Form::Solid => "solid",
            Form::Liquid => "liquid",
        }
    }

    /// The form of a stored name.
    pub fn of_name(name: &str) -> Option<Form> {
        match name {
            "solid" => Some(Form::Solid),
            "liquid" => Some(Form::Liquid),
            _ => None,
        }
    }
}

/// A product's nutrient contents and form: what turns an amount of it into nutrients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Contents {
    /// Nitrogen, percent of mass.
    pub n_percent: f64,
    /// Phosphate (P2O5), percent of mass.
    pub p2o5_percent: f64,
    /// Potash (K2O), percent of mass.
    pub k2o_percent: f64,
    /// Sulphur (S), percent of mass.
    pub s_percent: f64,
    /// Solid or liquid.
    pub form: Form,
    /// A liquid's density, kg a litre (absent for a solid).
    pub density_kg_l: Option<f64>,
}

impl Contents {
    /// Checks the contents as a body gives them, naming each bad field: each percent 0
    /// to 100 and their sum at most 100; a liquid's density above 0 and at most
    /// [`MAX_DENSITY_KG_L`]; none for a solid.
    pub fn check(&self, c: &mut Checker) {
        let percents = [
            ("n_percent", self.n_percent),
            ("p2o5_percent", self.p2o5_percent),
            ("k2o_percent", self.k2o_percent),
            ("s_percent", self.s_percent),
        ];
        let mut all_good = true;
        for (field, value) in percents {
            if !value.is_finite() || !(0.0..=100.0).contains(&value) {
                c.problem(field, "must be a percent of mass from 0 to 100");
                all_good = false;
            }
        }
        let sum: f64 = percents.iter().map(|(_, v)| v).sum();
        if all_good && sum > 100.0 + 1e-9 {
            c.problem(
                "n_percent",
                format!(
                    "the contents add up to {} %, more than the whole product: N, P2O5, K2O and S together are at most 100 %",
                    crate::validate::number(sum)
                ),
            );
        }
        match (self.form, self.density_kg_l) {
            (Form::Solid, Some(_)) => c.problem(
                "density_kg_l",
                "a solid product has no density here: give one only with \"form\":\"liquid\"",
            ),
            (Form::Liquid, None) => c.problem(
                "density_kg_l",
                "a liquid product needs its density, kg a litre (1.32 for UAN 28)",
            ),
            (Form::Liquid, Some(d)) if !d.is_finite() || d <= 0.0 || d > MAX_DENSITY_KG_L => c
                .problem(
                    "density_kg_l",
                    format!("must be more than 0 and at most {MAX_DENSITY_KG_L} kg a litre"),
                ),
            _ => {}
        }
    }
}

/// What the product unit of a prescription is: a mass, a volume, or neither.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Kilograms or pounds.
    Mass,
    /// Litres or US gallons.
    Volume,
    /// Anything else (`kg N/ha`, `seeds/ha`): not an amount of a product.
    Other,
}

impl Measure {
    /// What the product of `unit` (`kg/ha`, `lb/ac`, `L/ha`, `gal/ac`) is.
    pub fn of_unit(unit: &str) -> Measure {
        let product = unit.rsplit_once('/').map_or(unit, |(p, _)| p);
        match product.trim().to_ascii_lowercase().as_str() {
            "kg" | "lb" | "lbs" => Measure::Mass,
            "l" | "litre" | "litres" | "liter" | "liters" | "gal" => Measure::Volume,
            _ => Measure::Other,
        }
    }
}

/// Why a product cannot be spread by a prescription's unit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Mismatch {
    /// A prescription per volume and a solid product (or a liquid without a density).
    #[error(
        "the prescription is in {unit}, a volume, and this product is a solid (or has no density): \
         choose a liquid product with its density, or a prescription per mass"
    )]
    VolumeOfSolid {
        /// The prescription's unit.
        unit: String,
    },
    /// A unit that is not an amount of product.
    #[error(
        "the prescription is in {unit}, which is not an amount of product (kg, lb, L or gal a hectare or acre), \
         so its nutrients cannot be told from a product"
    )]
    NotAProduct {
        /// The prescription's unit.
        unit: String,
    },
}

/// Kilograms of product in one product unit of `unit`: the exact mass factor (1 for kg,
/// 0.45359237 for lb), or for a volume the litres in it (1 or 3.785411784) times the
/// liquid's density. Refused where the unit and the product do not go together.
pub fn product_kg_factor(unit: &str, contents: &Contents) -> Result<f64, Mismatch> {
    let metric = RateUnit::of(unit).metric_amount(1.0);
    match Measure::of_unit(unit) {
        Measure::Mass => Ok(metric),
        Measure::Volume => match (contents.form, contents.density_kg_l) {
            (Form::Liquid, Some(d)) => Ok(metric * d),
            _ => Err(Mismatch::VolumeOfSolid { unit: unit.into() }),
        },
        Measure::Other => Err(Mismatch::NotAProduct { unit: unit.into() }),
    }
}

/// Where a record's amount of product came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// What the meter measured (a meter and a catch test).
    Measured,
    /// What the rate controller was commanded.
    Commanded,
}

impl Source {
    /// The wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Measured => "measured",
            Source::Commanded => "commanded",
        }
    }
}

/// The nutrients an amount of product put on an area: kilograms in all and per hectare
/// of the area worked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Nutrients {
    /// Nitrogen, kg.
    pub n_kg: f64,
    /// Nitrogen, kg a hectare.
    pub n_kg_ha: f64,
    /// Phosphate (P2O5), kg.
    pub p2o5_kg: f64,
    /// Phosphate, kg a hectare.
    pub p2o5_kg_ha: f64,
    /// Potash (K2O), kg.
    pub k2o_kg: f64,
    /// Potash, kg a hectare.
    pub k2o_kg_ha: f64,
    /// Sulphur, kg.
    pub s_kg: f64,
    /// Sulphur, kg a hectare.
    pub s_kg_ha: f64,
    /// Whether the amount is what the meter measured or what was commanded.
    pub from: Source,
}

impl Nutrients {
    /// The nutrients in `product_kg` kilograms of a product of `contents` spread over
    /// `area_ha` (per hectare 0 on no area).
    pub fn of(contents: &Contents, product_kg: f64, area_ha: f64, from: Source) -> Nutrients {
        let kg = |percent: f64| product_kg * percent / 100.0;
        let per_ha = |kg: f64| if area_ha > 0.0 { kg / area_ha } else { 0.0 };
        let (n, p, k, s) = (
            kg(contents.n_percent),
            kg(contents.p2o5_percent),
            kg(contents.k2o_percent),
            kg(contents.s_percent),
        );
        Nutrients {
            n_kg: n,
            n_kg_ha: per_ha(n),
            p2o5_kg: p,
            p2o5_kg_ha: per_ha(p),
            k2o_kg: k,
            k2o_kg_ha: per_ha(k),
            s_kg: s,
            s_kg_ha: per_ha(s),
            from,
        }
    }
}

/// What a job's record adds up to, for its nutrients: the area worked and the product in
/// the prescription's unit, commanded and (where the meter measured) measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Totals {
    /// Hectares worked (the stays' areas added up).
    pub area_ha: f64,
    /// The product, in the prescription's product unit: each stay's measured amount
    /// where it has one, its commanded one where not.
    pub amount: f64,
    /// Whether any stay's amount was measured.
    pub measured: bool,
}

impl Totals {
    /// Adds one stay: its area, its commanded amount and what its meter measured.
    pub fn add(&mut self, area_ha: f64, commanded: f64, measured: Option<f64>) {
        self.area_ha += area_ha;
        match measured {
            Some(kg) => {
                self.amount += kg;
                self.measured = true;
            }
            None => self.amount += commanded,
        }
    }

    /// Where the amount came from: measured once any stay was.
    pub fn source(&self) -> Source {
        if self.measured {
            Source::Measured
        } else {
            Source::Commanded
        }
    }
}

/// The amount of one stay (or a total) as a record gives it: the nutrients of `amount`
/// (in the product unit of `unit`) of a product of `contents` over `area_ha`, or the
/// mismatch of unit and product.
pub fn of_amount(
    unit: &str,
    contents: &Contents,
    amount: f64,
    area_ha: f64,
    from: Source,
) -> Result<Nutrients, Mismatch> {
    let factor = product_kg_factor(unit, contents)?;
    Ok(Nutrients::of(contents, amount * factor, area_ha, from))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn can27() -> Contents {
        Contents {
            n_percent: 27.0,
            p2o5_percent: 0.0,
            k2o_percent: 0.0,
            s_percent: 4.0,
            form: Form::Solid,
            density_kg_l: None,
        }
    }

    fn uan28() -> Contents {
        Contents {
            n_percent: 28.0,
            p2o5_percent: 0.0,
            k2o_percent: 0.0,
            s_percent: 0.0,
            form: Form::Liquid,
            density_kg_l: Some(1.28),
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
    }

    #[test]
    fn two_hundred_kg_of_can_27_on_one_hectare_is_54_kg_of_nitrogen() {
        let n = of_amount("kg/ha", &can27(), 200.0, 1.0, Source::Commanded).expect("mass");
        assert!(close(n.n_kg, 54.0) && close(n.n_kg_ha, 54.0), "{n:?}");
        assert!(close(n.s_kg, 8.0));
        assert_eq!((n.p2o5_kg, n.k2o_kg), (0.0, 0.0));
        // Over half a hectare the same product is twice the rate.
        let half = of_amount("kg/ha", &can27(), 200.0, 0.5, Source::Measured).expect("mass");
        assert!(close(half.n_kg_ha, 108.0));
        assert_eq!(half.from, Source::Measured);
    }

    #[test]
    fn units_convert_by_their_exact_factors() {
        // 100 lb is 45.359237 kg: 12.24699399 kg of N at 27 %.
        let lb = of_amount("lb/ac", &can27(), 100.0, 1.0, Source::Commanded).expect("mass");
        assert!(close(lb.n_kg, 45.359_237 * 0.27));
        // 100 L of UAN 28 at 1.28 kg/L is 128 kg, 35.84 kg of N.
        let l = of_amount("L/ha", &uan28(), 100.0, 2.0, Source::Commanded).expect("liquid");
        assert!(close(l.n_kg, 35.84) && close(l.n_kg_ha, 17.92));
        // 10 US gal is 37.85411784 L.
        let gal = of_amount("gal/ac", &uan28(), 10.0, 1.0, Source::Commanded).expect("liquid");
        assert!(close(gal.n_kg, 37.854_117_84 * 1.28 * 0.28));
        // A liquid prescribed by mass is its mass.
        let kg = of_amount("kg/ha", &uan28(), 100.0, 1.0, Source::Commanded).expect("mass");
        assert!(close(kg.n_kg, 28.0));
    }

    #[test]
    fn a_volume_needs_a_liquid_and_a_nutrient_rate_no_product() {
        for unit in ["L/ha", "l/ha", "gal/ac", "litres/ha"] {
            assert!(matches!(
                product_kg_factor(unit, &can27()),
                Err(Mismatch::VolumeOfSolid { .. })
            ));
        }
        for unit in ["kg N/ha", "seeds/ha"] {
            assert!(matches!(
                product_kg_factor(unit, &can27()),
                Err(Mismatch::NotAProduct { .. })
            ));
        }
    }

    #[test]
    fn contents_are_checked_field_by_field() {
        let check = |c: Contents| -> Vec<String> {
            let mut checker = Checker::new();
            c.check(&mut checker);
            match checker.finish(()) {
                Ok(()) => vec![],
                Err(e) => e.0.into_iter().map(|p| p.field).collect(),
            }
        };
        assert!(check(can27()).is_empty());
        assert!(check(uan28()).is_empty());
        let mut too_much = can27();
        too_much.p2o5_percent = 80.0;
        assert_eq!(check(too_much), ["n_percent"]);
        let mut negative = can27();
        negative.k2o_percent = -1.0;
        assert_eq!(check(negative), ["k2o_percent"]);
        let mut solid_density = can27();
        solid_density.density_kg_l = Some(1.0);
        assert_eq!(check(solid_density), ["density_kg_l"]);
        let mut no_density = uan28();
        no_density.density_kg_l = None;
        assert_eq!(check(no_density), ["density_kg_l"]);
    }

    #[test]
    fn totals_take_the_measured_amount_where_there_is_one() {
        let mut t = Totals::default();
        t.add(0.5, 100.0, None);
        assert_eq!(t.source(), Source::Commanded);
        t.add(0.5, 100.0, Some(90.0));
        assert_eq!(
            (t.area_ha, t.amount, t.source()),
            (1.0, 190.0, Source::Measured)
        );
    }

    proptest! {
        /// Nutrients are linear in the product and never more than it: the four together
        /// are at most the product's mass, and per hectare times the area is the total.
        #[test]
        fn nutrients_never_exceed_the_product(
            n in 0.0..40.0f64, p in 0.0..30.0f64, k in 0.0..30.0f64,
            amount in 0.0..1.0e6f64, area in 0.001..1.0e4f64,
        ) {
            let contents = Contents { n_percent: n, p2o5_percent: p, k2o_percent: k,
                s_percent: 0.0, form: Form::Solid, density_kg_l: None };
            let x = of_amount("lb/ac", &contents, amount, area, Source::Commanded).expect("mass");
            let kg = amount * crate::units::KG_PER_LB;
            prop_assert!(x.n_kg + x.p2o5_kg + x.k2o_kg + x.s_kg <= kg * (1.0 + 1e-12));
            prop_assert!(close(x.n_kg_ha * area, x.n_kg));
            let twice = of_amount("lb/ac", &contents, 2.0 * amount, area, Source::Commanded).expect("mass");
            prop_assert!(close(twice.n_kg, 2.0 * x.n_kg));
        }
    }
}
