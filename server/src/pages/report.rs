//! What the as-applied report shows, formatted: the agronomic summary, the meter's
//! figures, the off-rate stretches, the cells and the totals, in the reader's units
//! (docs/pages.md, "Units"): the prescription's own unless they chose metric or US.

use super::views::pass_number;
use crate::db;
use crate::i18n::{t, t1, t2, ta};
use crate::service::job_view::JobView;
use wheelgrid_core::units::{HECTARES_PER_ACRE, Shown, Units};

/// The agronomic summary on a report, formatted.
pub(super) struct AgronomyView {
    pub unit: String,
    pub product_unit: String,
    /// What a nutrient's rate is given in: `kg/ha`, or `lb/ac` in US units.
    pub nutrient_unit: &'static str,
    pub prescribed_field: String,
    pub prescribed_worked: String,
    pub applied: String,
    /// Applied against prescribed on the area worked, signed percent.
    pub difference: String,
    pub worked_area: String,
    pub coverage: String,
    pub cells: String,
    pub missed_count: usize,
    /// The first missed cells, "(m, n)".
    pub missed: String,
    pub rows: Vec<CellRow>,
    /// Rows left out of the table (a big field).
    pub more_rows: usize,
    /// Stays not commanded: how many.
    pub not_commanded_count: usize,
    /// Their area and product, in words.
    pub not_commanded: String,
    /// What the meter measured, when the job's stays were measured: the product, and it
    /// against the commanded (applied) and the prescribed.
    pub measured: Option<MeasuredView>,
}

/// The meter's figures on a report.
pub(super) struct MeasuredView {
    pub product: String,
    pub against_commanded: String,
    pub against_prescribed: String,
}

/// One off-rate stretch on a report.
pub(super) struct OffRateRow {
    pub pass: u32,
    pub section: String,
    pub from_m: String,
    pub to_m: String,
    pub cells: String,
    pub cause: String,
    pub rate: String,
    pub measured_rate: String,
}

impl OffRateRow {
    pub(super) fn of(o: &wheelgrid_core::job::OffRate, shown: &Shown) -> OffRateRow {
        use wheelgrid_core::job::OffRateCause;
        OffRateRow {
            pass: pass_number(o.pass),
            // Sections are counted from the left, from 1, as on the live map.
            section: o.section.map_or("–".into(), |k| (k + 1).to_string()),
            from_m: format!("{:.1}", o.from_m),
            to_m: format!("{:.1}", o.to_m),
            cells: o
                .cells
                .iter()
                .map(|[m, n]| format!("({m}, {n})"))
                .collect::<Vec<_>>()
                .join(" "),
            cause: t(match o.cause {
                OffRateCause::MeterStopped => "srv-off-stopped",
                OffRateCause::MeterLag => "srv-off-lag",
                OffRateCause::MeterLow => "srv-off-low",
                OffRateCause::MeterHigh => "srv-off-high",
            }),
            rate: format!("{:.1}", shown.rate(o.rate)),
            measured_rate: format!("{:.1}", shown.rate(o.measured_rate)),
        }
    }
}

/// One worked cell in the report's table.
pub(super) struct CellRow {
    pub m: u32,
    pub n: u32,
    pub prescribed: String,
    pub applied_rate: String,
    pub difference: String,
    pub off: bool,
    pub worked: String,
    pub applied: String,
    /// The measured rate, or a dash.
    pub measured_rate: String,
}

/// How many worked cells the report lists, and missed cells it names.
const REPORT_ROWS: usize = 500;
const REPORT_MISSED: usize = 30;

/// An area as a reader of rates `shown` counts it: in acres, the hectares beside, for a
/// rate per acre; in hectares otherwise.
pub(super) fn area_words(shown: &Shown, ha: f64) -> String {
    part_words(shown, ha, None)
}

/// `part_ha` of `whole_ha` (or `part_ha` alone) as a reader of rates `shown` counts
/// areas: `0.123 of 0.202 ha`, or in acres with the hectares beside.
fn part_words(shown: &Shown, part_ha: f64, whole_ha: Option<f64>) -> String {
    let say = |ha_each: f64, name: &str| match whole_ha {
        Some(whole) => ta(
            "srv-area-of",
            &[
                ("part", &format!("{:.3}", part_ha / ha_each)),
                ("whole", &format!("{:.3}", whole / ha_each)),
                ("unit", &name),
            ],
        ),
        None => format!("{:.3} {name}", part_ha / ha_each),
    };
    if shown.per_acre {
        format!("{} ({})", say(HECTARES_PER_ACRE, "ac"), say(1.0, "ha"))
    } else {
        say(1.0, "ha")
    }
}

/// `(a - b) / b` as a signed percent, or a dash with nothing to compare with.
fn percent_off(a: f64, b: f64) -> String {
    if b > 0.0 {
        format!("{:+.1} %", (a - b) / b * 100.0)
    } else {
        "–".into()
    }
}

impl AgronomyView {
    pub(super) fn of(a: &wheelgrid_core::agronomy::Agronomy, units: Units) -> AgronomyView {
        let s = units.shown(&a.unit);
        let p = &s.product;
        AgronomyView {
            unit: s.unit.clone(),
            product_unit: p.clone(),
            nutrient_unit: units.mass_rate(0.0).1,
            prescribed_field: format!("{:.1} {p}", s.amount(a.prescribed_field)),
            prescribed_worked: format!("{:.1} {p}", s.amount(a.prescribed_worked)),
            applied: format!("{:.1} {p}", s.amount(a.applied)),
            difference: percent_off(a.applied, a.prescribed_worked),
            worked_area: part_words(&s, a.worked_ha, Some(a.field_ha)),
            coverage: format!("{:.1} %", a.coverage() * 100.0),
            cells: format!("{} of {}", a.cells_worked, a.cells),
            missed_count: a.missed.len(),
            missed: a
                .missed
                .iter()
                .take(REPORT_MISSED)
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            rows: a
                .worked
                .iter()
                .take(REPORT_ROWS)
                .map(|c| CellRow {
                    m: c.m,
                    n: c.n,
                    prescribed: format!("{:.1}", s.rate(c.prescribed_rate)),
                    applied_rate: format!("{:.1}", s.rate(c.applied_rate)),
                    difference: percent_off(c.applied_rate, c.prescribed_rate),
                    off: c.prescribed_rate > 0.0
                        && ((c.applied_rate - c.prescribed_rate) / c.prescribed_rate).abs() > 0.1,
                    worked: format!("{:.4}", c.worked_ha),
                    applied: format!("{:.2}", s.amount(c.applied)),
                    measured_rate: c
                        .measured_rate
                        .map_or("–".into(), |r| format!("{:.1}", s.rate(r))),
                })
                .collect(),
            more_rows: a.worked.len().saturating_sub(REPORT_ROWS),
            not_commanded_count: a.not_commanded.0,
            not_commanded: format!(
                "{:.4} ha, {:.1} {p}",
                a.not_commanded.1,
                s.amount(a.not_commanded.2)
            ),
            measured: a.measured.map(|kg| MeasuredView {
                product: format!("{:.1} {p}", s.amount(kg)),
                against_commanded: percent_off(kg, a.applied),
                against_prescribed: percent_off(kg, a.prescribed_worked),
            }),
        }
    }
}

/// A job's totals for its report.
pub(super) struct Totals {
    pub area: String,
    pub stays: usize,
    pub state: String,
    /// Whether the job is finished (its record is then sealed).
    pub finished: bool,
}

impl Totals {
    pub(super) fn of(v: &JobView, units: Units) -> Totals {
        Totals {
            area: area_words(&units.shown(&v.work.unit), v.work.area_ha),
            stays: v.stays,
            state: t(&format!("jobs-state-{}", v.job.state.as_str())),
            finished: v.job.state == crate::db::jobs::JobStatus::Finished,
        }
    }
}

/// The coefficient a job's primary sensor was started with, which the report draws
/// beside the slip profile the job learned: the calibration's, one given by hand, or none.
pub(super) fn slip_reference(
    row: &db::jobs::JobRow,
    view: &crate::service::job_view::JobView,
    setup: &db::jobs::JobSetup,
) -> super::slip::Reference {
    let u = view
        .coefficients
        .get(&setup.implement.primary_sensor)
        .copied()
        .unwrap_or(0.0);
    let (name, words) = match (row.calibration_id, row.coefficient) {
        (Some(_), _) => ("calibration", "srv-reference-calibration"),
        (None, Some(u)) if u != 0.0 => ("given", "srv-reference-given"),
        _ => ("none", "srv-reference-none"),
    };
    super::slip::Reference {
        u,
        name,
        words: t(words),
    }
}

/// The slip correction a job ran with, in words: the calibration by name, or the
/// coefficient given, or none.
pub(super) fn correction_words(
    row: &db::jobs::JobRow,
    view: &crate::service::job_view::JobView,
    calibrations: &[db::calibrations::CalibrationRow],
) -> String {
    let each = view
        .coefficients
        .iter()
        .map(|(s, u)| format!("{s} u = {:.2} %", u * 100.0))
        .collect::<Vec<_>>()
        .join(", ");
    match (row.calibration_id, row.coefficient) {
        (Some(id), _) => match calibrations.iter().find(|c| c.id == id) {
            Some(c) => t2("srv-correction-calibration", "name", &c.name, "each", &each),
            None => t2("srv-correction-calibration-id", "id", id, "each", &each),
        },
        (None, Some(u)) if u != 0.0 => t1("srv-correction-given", "each", &each),
        _ => t("srv-correction-none"),
    }
}
