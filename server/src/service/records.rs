//! The application record (DüV §10 and its kin): each finished job whose finish day is in
//! a span, with its field, day, area worked, product, amount of product, nutrients and
//! notes, as JSON, CSV and a printable page. Archived jobs are in it too: archiving
//! hides a job from lists, and a record must still show every application.
//!
//! A finished job's totals come from its record's stays, added up once and kept by the
//! job's revision (`db::records`), so reading a year's record replays only the jobs
//! never added up before (on the office threads, as every replay).

use crate::db::{self, jobs::JobFilter, jobs::JobRow};
use crate::error::{AppError, AppResult};
use crate::service::notes::NotesView;
use crate::service::products::{self, JobProduct};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use wheelgrid_core::nutrients::{Nutrients, Source};
use wheelgrid_core::units::RateUnit;
use wheelgrid_core::validate::Checker;

/// The longest span one record may cover, days (ten years and their leap days).
pub(crate) const MAX_SPAN_DAYS: i64 = 3653;

/// The farm's name when an administrator has not given one.
pub(crate) const DEFAULT_FARM_NAME: &str = "wheelgrid";

/// The query of the application record, each parameter read as text so that a bad one
/// is 422 naming it.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[schemars(extend("required" = ["from", "to"]))]
pub(crate) struct RecordsQuery {
    /// The first day, `YYYY-MM-DD` (UTC), required.
    #[schemars(extend("format" = "date"))]
    pub from: Option<String>,
    /// The last day, `YYYY-MM-DD` (UTC), required: at or after `from`, at most ten years on.
    #[schemars(extend("format" = "date"))]
    pub to: Option<String>,
    /// Only the jobs on this field.
    #[schemars(extend("pattern" = ID_PATTERN))]
    pub field_id: Option<String>,
    /// `json` (default) or `csv` (or ask with `Accept: text/csv`).
    #[schemars(extend("enum" = ["json", "csv"]))]
    pub format: Option<String>,
}

/// What a record's query asks for, checked.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Span {
    /// The first day.
    pub from: time::Date,
    /// The last day.
    pub to: time::Date,
    /// The field, when one.
    pub field_id: Option<i64>,
}

/// A day written `YYYY-MM-DD`.
pub(crate) fn parse_day(text: &str) -> Option<time::Date> {
    let mut parts = text.trim().splitn(3, '-');
    let (y, m, d) = (parts.next()?, parts.next()?, parts.next()?);
    if y.len() != 4 || m.len() != 2 || d.len() != 2 {
        return None;
    }
    let month = time::Month::try_from(m.parse::<u8>().ok()?).ok()?;
    time::Date::from_calendar_date(y.parse().ok()?, month, d.parse().ok()?).ok()
}

/// `day` as written in the record.
pub(crate) fn day_text(day: time::Date) -> String {
    format!(
        "{:04}-{:02}-{:02}",
        day.year(),
        u8::from(day.month()),
        day.day()
    )
}

/// Midnight UTC at the start of `day`, ms since the epoch.
fn start_ms(day: time::Date) -> i64 {
    day.midnight().assume_utc().unix_timestamp() * 1000
}

/// The UTC day of a time, ms since the epoch.
pub(crate) fn day_of_ms(ms: i64) -> Option<time::Date> {
    time::OffsetDateTime::from_unix_timestamp(ms.div_euclid(1000))
        .ok()
        .map(|t| t.date())
}

impl RecordsQuery {
    /// The span asked for; 422 naming each bad parameter.
    pub(crate) fn span(&self) -> AppResult<Span> {
        let mut c = Checker::new();
        let mut day = |name: &str, text: &Option<String>| match text.as_deref() {
            None | Some("") => {
                c.problem(name, "is required: a day written YYYY-MM-DD");
                None
            }
            Some(t) => {
                let day = parse_day(t);
                if day.is_none() {
                    c.problem(name, format!("must be a day written YYYY-MM-DD, not '{t}'"));
                }
                day
            }
        };
        let (from, to) = (day("from", &self.from), day("to", &self.to));
        if let (Some(from), Some(to)) = (from, to) {
            if to < from {
                c.problem("to", "must be on or after from");
            } else if (to - from).whole_days() > MAX_SPAN_DAYS {
                c.problem("to", "must be at most ten years after from");
            }
        }
        let field_id = match self.field_id.as_deref() {
            None | Some("") => None,
            Some(t) => match t.trim().parse::<i64>() {
                Ok(id) if id > 0 => Some(id),
                _ => {
                    c.problem("field_id", format!("must be a field's id, not '{t}'"));
                    None
                }
            },
        };
        c.finish(())?;
        match (from, to) {
            (Some(from), Some(to)) => Ok(Span { from, to, field_id }),
            _ => Err(AppError::Internal(anyhow::anyhow!("checked above"))),
        }
    }
}

/// The jobs list's filter (`GET /api/v1/jobs`, the jobs page): a field, and the days
/// the jobs started in (UTC), each optional.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
pub(crate) struct JobsQuery {
    /// Only the jobs on this field (empty: every field, as the jobs page's form sends it).
    #[schemars(extend("pattern" = ID_PATTERN))]
    pub field_id: Option<String>,
    /// Only jobs started on or after this day, `YYYY-MM-DD` (UTC); empty for any.
    #[schemars(extend("anyOf" = [{"format": "date"}, {"maxLength": 0}]))]
    pub from: Option<String>,
    /// Only jobs started on or before this day, `YYYY-MM-DD` (UTC); empty for any.
    #[schemars(extend("anyOf" = [{"format": "date"}, {"maxLength": 0}]))]
    pub to: Option<String>,
}

/// A field's id in a query as the document states it: a whole number from 1, up to 18
/// digits, or empty for none.
const ID_PATTERN: &str = "^(0*[1-9][0-9]{0,17})?$";

impl JobsQuery {
    /// The filter asked for, with its days as given back; 422 naming each bad parameter.
    pub(crate) fn filter(&self) -> AppResult<(JobFilter, Option<time::Date>, Option<time::Date>)> {
        let mut c = Checker::new();
        let mut day = |name: &str, text: &Option<String>| match text.as_deref().map(str::trim) {
            None | Some("") => None,
            Some(t) => {
                let day = parse_day(t);
                if day.is_none() {
                    c.problem(name, format!("must be a day written YYYY-MM-DD, not '{t}'"));
                }
                day
            }
        };
        let (from, to) = (day("from", &self.from), day("to", &self.to));
        let field_id = match self.field_id.as_deref().map(str::trim) {
            None | Some("") => None,
            Some(t) => match t.parse::<i64>() {
                Ok(id) if id > 0 => Some(id),
                _ => {
                    c.problem("field_id", format!("must be a field's id, not '{t}'"));
                    None
                }
            },
        };
        c.finish(())?;
        let filter = JobFilter {
            field_id,
            from_ms: from.map(start_ms),
            until_ms: to.map(|d| start_ms(d.next_day().unwrap_or(d))),
            finished: false,
        };
        Ok((filter, from, to))
    }
}

/// One application: a finished job as the record lists it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Application")]
pub(crate) struct Application {
    /// The job.
    pub job_id: i64,
    /// The job's name.
    pub job: String,
    /// The day it finished, `YYYY-MM-DD` (UTC).
    pub day: String,
    /// The field.
    pub field_id: i64,
    /// The field's name.
    pub field: String,
    /// The area worked, hectares.
    pub area_ha: f64,
    /// The product spread, with its contents (`null`: the job names none).
    pub product: Option<JobProduct>,
    /// The product spread, kg: for a product of known form, or a prescription by mass;
    /// `null` for a volume without a liquid product's density.
    pub amount_kg: Option<f64>,
    /// The product spread, in the prescription's product unit (`unit`).
    pub amount: f64,
    /// The product unit: the prescription's unit before its `/` (`kg`, `lb`, `L`, `gal`).
    pub unit: String,
    /// Whether the amount is what the meter measured or what was commanded.
    pub amount_from: Source,
    /// The nutrients, in all and per hectare worked (`null` without a product).
    pub nutrients: Option<Nutrients>,
    /// The latest text of the job's notes (`null`: none written).
    pub notes: Option<String>,
    /// Who wrote them, and when (with `notes`).
    pub notes_by: Option<NotesView>,
    /// Archived: kept whole, out of the jobs list's way, still in the record.
    pub archived: bool,
    /// Finished, ms since the epoch.
    pub finished_ms: i64,
    /// The chain head of the job's sealed record (docs/method.md section 15), by which a
    /// printed record is matched to the database; `null` while it is being sealed.
    pub chain_head: Option<String>,
    /// The version of the sealed record that head is of.
    pub record_version: Option<i64>,
}

/// The record of `span`: each finished job whose finish day is in it, oldest first.
pub(crate) async fn applications(state: &AppState, span: &Span) -> AppResult<Vec<Application>> {
    let filter = JobFilter {
        field_id: span.field_id,
        from_ms: Some(start_ms(span.from)),
        until_ms: Some(start_ms(span.to.next_day().unwrap_or(span.to))),
        finished: true,
    };
    let rows = db::jobs::list_where(&state.db.read, &filter).await?;
    let fields: BTreeMap<i64, String> = db::fields::list(&state.db.read)
        .await?
        .into_iter()
        .map(|f| (f.id, f.name))
        .collect();
    let mut out = Vec::with_capacity(rows.len());
    for row in &rows {
        let field = fields.get(&row.field_id).cloned().unwrap_or_default();
        out.push(application(state, row, field).await?);
    }
    Ok(out)
}

/// One finished job's entry.
async fn application(state: &AppState, row: &JobRow, field: String) -> AppResult<Application> {
    let (totals, unit) = products::record_totals(state, row).await?;
    let spread = products::spread_with(state, row, &unit).await?;
    let product_unit = unit.rsplit_once('/').map_or(unit.as_str(), |(p, _)| p);
    let amount_kg = match &spread {
        Some(s) => s.kg_factor().map(|f| totals.amount * f),
        None => (wheelgrid_core::nutrients::Measure::of_unit(&unit)
            == wheelgrid_core::nutrients::Measure::Mass)
            .then(|| RateUnit::of(&unit).metric_amount(totals.amount)),
    };
    let notes = crate::service::notes::latest(state, row.id).await?;
    let seal = crate::service::seal::view(state, row)
        .await?
        .filter(|s| s.current);
    let finished_ms = row.finished_ms.unwrap_or(row.created_ms);
    Ok(Application {
        job_id: row.id,
        job: row.name.clone(),
        day: day_of_ms(finished_ms).map(day_text).unwrap_or_default(),
        field_id: row.field_id,
        field,
        area_ha: totals.area_ha,
        product: spread.as_ref().map(|s| JobProduct::from(&s.product)),
        amount_kg,
        amount: totals.amount,
        unit: product_unit.trim().to_string(),
        amount_from: totals.source(),
        nutrients: spread.as_ref().and_then(|s| s.of_totals(&totals)),
        notes: notes.as_ref().map(|n| n.text.clone()),
        notes_by: notes,
        archived: row.archived_ms.is_some(),
        finished_ms,
        record_version: seal.as_ref().map(|s| s.version),
        chain_head: seal.map(|s| s.head),
    })
}

/// The record as CSV: one line an application, the nutrients in kg and kg/ha; empty
/// cells where there is no product (or no kg of it).
pub(crate) fn csv(applications: &[Application]) -> anyhow::Result<Vec<u8>> {
    let mut out = csv::Writer::from_writer(Vec::new());
    out.write_record([
        "job_id",
        "day",
        "field_id",
        "field",
        "area_ha",
        "product",
        "amount",
        "unit",
        "amount_kg",
        "from",
        "n_kg",
        "n_kg_ha",
        "p2o5_kg",
        "p2o5_kg_ha",
        "k2o_kg",
        "k2o_kg_ha",
        "s_kg",
        "s_kg_ha",
        "notes",
        "archived",
        "chain_head",
    ])?;
    for a in applications {
        let n = a.nutrients.as_ref();
        let figure = |f: fn(&Nutrients) -> f64| n.map_or(String::new(), |n| format!("{:.3}", f(n)));
        out.write_record([
            a.job_id.to_string(),
            a.day.clone(),
            a.field_id.to_string(),
            spreadsheet_safe(&a.field),
            format!("{:.4}", a.area_ha),
            a.product
                .as_ref()
                .map_or(String::new(), |p| spreadsheet_safe(&p.name)),
            format!("{:.3}", a.amount),
            a.unit.clone(),
            a.amount_kg.map_or(String::new(), |kg| format!("{kg:.3}")),
            a.amount_from.as_str().to_string(),
            figure(|n| n.n_kg),
            figure(|n| n.n_kg_ha),
            figure(|n| n.p2o5_kg),
            figure(|n| n.p2o5_kg_ha),
            figure(|n| n.k2o_kg),
            figure(|n| n.k2o_kg_ha),
            figure(|n| n.s_kg),
            figure(|n| n.s_kg_ha),
            a.notes.as_deref().map_or(String::new(), spreadsheet_safe),
            a.archived.to_string(),
            a.chain_head.clone().unwrap_or_default(),
        ])?;
    }
    Ok(out.into_inner()?)
}

/// Text a spreadsheet will not run as a formula: one starting with `=`, `+`, `-` or `@`
/// gets a `'` before it (OWASP's advice on CSV injection).
fn spreadsheet_safe(text: &str) -> String {
    match text.chars().next() {
        Some('=' | '+' | '-' | '@') => format!("'{text}"),
        _ => text.to_string(),
    }
}

/// The farm's name, as an administrator set it, or [`DEFAULT_FARM_NAME`].
pub(crate) async fn farm_name(state: &AppState) -> AppResult<String> {
    Ok(db::settings::get(&state.db.read, db::settings::FARM_NAME)
        .await?
        .filter(|n| !n.trim().is_empty())
        .unwrap_or_else(|| DEFAULT_FARM_NAME.to_string()))
}

#[cfg(test)]
mod tests {
    use super::{RecordsQuery, parse_day};

    fn q(from: &str, to: &str, field: Option<&str>) -> RecordsQuery {
        RecordsQuery {
            from: Some(from.into()),
            to: Some(to.into()),
            field_id: field.map(str::to_string),
            format: None,
        }
    }

    #[test]
    fn days_are_iso_dates_and_spans_are_checked_naming_the_parameter() {
        assert!(parse_day("2026-02-28").is_some());
        for bad in [
            "2026-02-30",
            "2026-2-01",
            "26-02-01",
            "2026-02-01T00:00",
            "",
        ] {
            assert!(parse_day(bad).is_none(), "{bad}");
        }
        assert!(q("2026-01-01", "2026-12-31", Some("3")).span().is_ok());
        assert!(q("2026-01-01", "2026-01-01", None).span().is_ok());
        let fields = |query: RecordsQuery| match query.span() {
            Err(crate::error::AppError::Invalid { details, .. }) => details
                .iter()
                .map(|d| d["field"].as_str().unwrap_or("").to_string())
                .collect::<Vec<_>>(),
            other => panic!("{other:?}"),
        };
        assert_eq!(fields(q("2026-12-31", "2026-01-01", None)), ["to"]);
        assert_eq!(fields(q("2010-01-01", "2026-01-01", None)), ["to"]);
        assert_eq!(
            fields(q("yesterday", "2026-01-01", Some("x"))),
            ["from", "field_id"]
        );
        assert_eq!(fields(RecordsQuery::default()), ["from", "to"]);
    }
}
