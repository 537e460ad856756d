//! Products and the nutrients a job's record gives: the body and view of a product, the
//! checks a job's `product_id` passes, and the nutrients of a job, a stay or a record
//! (the arithmetic is the core's, `wheelgrid_core::nutrients`).

use crate::db::{self, jobs::JobRow, jobs::JobStatus, products::NewProduct, products::ProductRow};
use crate::error::{AppError, AppResult};
use crate::service::{check_name, check_unique_name};
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use wheelgrid_core::job::{JobState, Stay};
use wheelgrid_core::nutrients::{self, Contents, Form, Nutrients, Source, Totals};
use wheelgrid_core::validate::{Checker, Invalid};

/// A product as clients send it.
///
/// A liquid needs its density and a solid has none; the schema says so.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[schemars(rename = "ProductInput", extend(
    "if" = {"required": ["form"], "properties": {"form": {"const": "liquid"}}},
    "then" = {"required": ["density_kg_l"], "properties": {"density_kg_l": {"type": "number"}}},
    "else" = {"properties": {"density_kg_l": {"type": "null"}}}
))]
pub(crate) struct ProductBody {
    /// What the farm calls it (`CAN 27`).
    #[schemars(length(min = 1, max = crate::service::MAX_NAME_CHARS))]
    pub name: String,
    /// Nitrogen, percent of mass (0 to 100).
    #[schemars(range(min = 0.0, max = 100.0))]
    pub n_percent: f64,
    /// Phosphate (P2O5), percent of mass (0 to 100).
    #[schemars(range(min = 0.0, max = 100.0))]
    pub p2o5_percent: f64,
    /// Potash (K2O), percent of mass (0 to 100).
    #[schemars(range(min = 0.0, max = 100.0))]
    pub k2o_percent: f64,
    /// Sulphur (S), percent of mass (0 to 100). The four add up to at most 100.
    #[schemars(range(min = 0.0, max = 100.0))]
    pub s_percent: f64,
    /// `solid` (default) or `liquid`.
    #[serde(default)]
    pub form: Form,
    /// A liquid's density, kg a litre (more than 0, at most 5): required for a liquid,
    /// refused for a solid.
    #[serde(default)]
    #[schemars(range(max = nutrients::MAX_DENSITY_KG_L), extend("exclusiveMinimum" = 0))]
    pub density_kg_l: Option<f64>,
}

/// A product as the API answers it.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "Product")]
pub(crate) struct ProductView {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Nitrogen, percent of mass.
    pub n_percent: f64,
    /// Phosphate (P2O5), percent of mass.
    pub p2o5_percent: f64,
    /// Potash (K2O), percent of mass.
    pub k2o_percent: f64,
    /// Sulphur, percent of mass.
    pub s_percent: f64,
    /// `solid` or `liquid`.
    pub form: Form,
    /// A liquid's density, kg a litre (`null` for a solid).
    pub density_kg_l: Option<f64>,
    /// How many jobs name it: a product a job used is kept, and its contents stay.
    pub jobs: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Last changed, ms since the epoch.
    pub updated_ms: i64,
}

impl From<&ProductRow> for ProductView {
    fn from(r: &ProductRow) -> ProductView {
        ProductView {
            id: r.id,
            name: r.name.clone(),
            n_percent: r.n_percent,
            p2o5_percent: r.p2o5_percent,
            k2o_percent: r.k2o_percent,
            s_percent: r.s_percent,
            form: Form::of_name(&r.form).unwrap_or_default(),
            density_kg_l: r.density_kg_l,
            jobs: r.jobs,
            created_ms: r.created_ms,
            updated_ms: r.updated_ms,
        }
    }
}

impl ProductBody {
    fn contents(&self) -> Contents {
        Contents {
            n_percent: self.n_percent,
            p2o5_percent: self.p2o5_percent,
            k2o_percent: self.k2o_percent,
            s_percent: self.s_percent,
            form: self.form,
            density_kg_l: self.density_kg_l,
        }
    }

    /// Checks the body, every problem at once, on a checker that may already hold the
    /// problem of a taken name.
    pub(crate) fn check(&self, mut c: Checker) -> Result<NewProduct, Invalid> {
        check_name(&mut c, "name", &self.name);
        let contents = self.contents();
        contents.check(&mut c);
        c.finish(NewProduct {
            name: self.name.trim().to_string(),
            contents,
        })
    }
}

/// One product, or 404.
pub(crate) async fn load(state: &AppState, id: i64) -> AppResult<ProductRow> {
    db::products::get(&state.db.read, id)
        .await?
        .ok_or_else(|| AppError::not_found("product", id))
}

/// One product read on the write pool, so that one just written is seen.
async fn reload(state: &AppState, id: i64) -> AppResult<ProductRow> {
    db::products::get(&state.db.write, id)
        .await?
        .ok_or_else(|| AppError::not_found("product", id))
}

/// A checker that already holds the problem of a name another product has.
pub(crate) async fn unique_name(
    state: &AppState,
    name: &str,
    except: Option<i64>,
) -> AppResult<Checker> {
    let mut c = Checker::new();
    check_unique_name(state, &mut c, db::Named::Products, name, except).await?;
    Ok(c)
}

/// Adds a product.
pub(crate) async fn create(state: &AppState, body: &ProductBody) -> AppResult<ProductView> {
    let new = body.check(unique_name(state, &body.name, None).await?)?;
    let id = db::products::insert(&state.db.write, &new).await?;
    Ok(ProductView::from(&reload(state, id).await?))
}

/// Replaces a product. Its name may always change; its contents and form only while no
/// job names it, since a job's record is computed with them (add a new product instead).
pub(crate) async fn update(
    state: &AppState,
    id: i64,
    body: &ProductBody,
) -> AppResult<ProductView> {
    let existing = load(state, id).await?;
    let new = body.check(unique_name(state, &body.name, Some(id)).await?)?;
    if existing.jobs > 0 && existing.contents()? != new.contents {
        let job = db::products::a_job_of(&state.db.write, id).await?;
        let named = job.map_or(String::new(), |(job_id, name)| {
            format!(" (job {job_id}, “{name}”)")
        });
        return Err(AppError::Conflict(format!(
            "product {id} is in {} job record(s){named}, which are computed with its contents; \
             its name may change, but for other contents add a new product",
            existing.jobs
        )));
    }
    if !db::products::update(&state.db.write, id, &new).await? {
        return Err(AppError::not_found("product", id));
    }
    Ok(ProductView::from(&reload(state, id).await?))
}

/// Removes a product no job names; one a job used is kept (409 naming the job).
pub(crate) async fn delete(state: &AppState, id: i64) -> AppResult<()> {
    load(state, id).await?;
    let refused = |job: Option<(i64, String)>| {
        let named = job.map_or("a job".to_string(), |(job_id, name)| {
            format!("job {job_id} (“{name}”)")
        });
        AppError::Conflict(format!(
            "product {id} is in the record of {named}, and a job's record is kept whole, so the product stays"
        ))
    };
    if let Some(job) = db::products::a_job_of(&state.db.write, id).await? {
        return Err(refused(Some(job)));
    }
    match db::products::delete(&state.db.write, id).await {
        Ok(true) => Ok(()),
        Ok(false) => Err(AppError::not_found("product", id)),
        Err(e) if db::is_foreign_key_violation(&e) => {
            Err(refused(db::products::a_job_of(&state.db.write, id).await?))
        }
        Err(e) => Err(e.into()),
    }
}

/// A product as a job's view and record name it: its name and contents.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
#[schemars(rename = "JobProduct")]
pub(crate) struct JobProduct {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Nitrogen, percent of mass.
    pub n_percent: f64,
    /// Phosphate (P2O5), percent of mass.
    pub p2o5_percent: f64,
    /// Potash (K2O), percent of mass.
    pub k2o_percent: f64,
    /// Sulphur, percent of mass.
    pub s_percent: f64,
    /// `solid` or `liquid`.
    pub form: Form,
    /// A liquid's density, kg a litre.
    pub density_kg_l: Option<f64>,
}

impl From<&ProductRow> for JobProduct {
    fn from(r: &ProductRow) -> JobProduct {
        JobProduct {
            id: r.id,
            name: r.name.clone(),
            n_percent: r.n_percent,
            p2o5_percent: r.p2o5_percent,
            k2o_percent: r.k2o_percent,
            s_percent: r.s_percent,
            form: Form::of_name(&r.form).unwrap_or_default(),
            density_kg_l: r.density_kg_l,
        }
    }
}

/// Checks a new job's `product_id`: stored (409 when not), as a problem on `c`.
pub(crate) async fn check_for_job(
    state: &AppState,
    c: &mut Checker,
    product_id: Option<i64>,
) -> AppResult<Option<ProductRow>> {
    let Some(id) = product_id else {
        return Ok(None);
    };
    let row = db::products::get(&state.db.read, id).await?;
    if row.is_none() {
        c.conflict("product_id", format!("no product with id {id}"));
    }
    Ok(row)
}

/// Whether `product` can be spread by a prescription in `unit`: a prescription per
/// volume needs a liquid with a density, and a unit that is no amount of product (`kg
/// N/ha`) takes none. Refused with 409 naming `product_id`.
pub(crate) fn check_unit(product: &ProductRow, unit: &str) -> AppResult<()> {
    let mut c = Checker::new();
    if let Err(mismatch) = nutrients::product_kg_factor(unit, &product.contents()?) {
        c.conflict("product_id", mismatch.to_string());
    }
    Ok(c.finish(())?)
}

/// The product a job spreads and how its nutrients are told from its amounts.
#[derive(Debug, Clone)]
pub(crate) struct Spread {
    /// The product.
    pub product: ProductRow,
    /// Its contents.
    pub contents: Contents,
    /// The prescription's unit, whose product the amounts are in.
    pub unit: String,
}

impl Spread {
    /// The nutrients of `amount` (in the unit's product) over `area_ha`; `None` where
    /// unit and product do not go together (refused when the job started, so only for a
    /// product changed since, which the server refuses too).
    pub(crate) fn of(&self, amount: f64, area_ha: f64, from: Source) -> Option<Nutrients> {
        nutrients::of_amount(&self.unit, &self.contents, amount, area_ha, from).ok()
    }

    /// A stay's nutrients: from what its meter measured where it has a measurement, else
    /// from what was commanded.
    pub(crate) fn of_stay(&self, s: &Stay) -> Option<Nutrients> {
        match s.measured_kg {
            Some(kg) => self.of(kg, s.area_ha, Source::Measured),
            None => self.of(s.amount_kg, s.area_ha, Source::Commanded),
        }
    }

    /// A record's nutrients from its totals.
    pub(crate) fn of_totals(&self, t: &Totals) -> Option<Nutrients> {
        self.of(t.amount, t.area_ha, t.source())
    }

    /// Kilograms of product in one product unit (1 for kg, 0.45359237 for lb, a liquid's
    /// density for a litre).
    pub(crate) fn kg_factor(&self) -> Option<f64> {
        nutrients::product_kg_factor(&self.unit, &self.contents).ok()
    }
}

/// The product job `row` spreads, if it names one, with the unit its amounts are in.
pub(crate) async fn spread_of(state: &AppState, row: &JobRow) -> AppResult<Option<Spread>> {
    let Some(product) = db::products::of_job(&state.db.read, row.id).await? else {
        return Ok(None);
    };
    Ok(Some(Spread {
        contents: product.contents()?,
        product,
        unit: unit_of(state, row).await?,
    }))
}

/// The product job `row` spreads, its amounts in the product of `unit`.
pub(crate) async fn spread_with(
    state: &AppState,
    row: &JobRow,
    unit: &str,
) -> AppResult<Option<Spread>> {
    let Some(product) = db::products::of_job(&state.db.read, row.id).await? else {
        return Ok(None);
    };
    Ok(Some(Spread {
        contents: product.contents()?,
        product,
        unit: unit.to_string(),
    }))
}

/// The unit of the prescription version job `row` runs with.
async fn unit_of(state: &AppState, row: &JobRow) -> AppResult<String> {
    let setup = row.setup()?;
    Ok(crate::cache::job_prescription(state, row, &setup)
        .await?
        .unit()
        .to_string())
}

/// A record's totals from its stays: the area worked and the product, measured where a
/// stay has a measurement.
pub(crate) fn totals_of(stays: &[Stay]) -> Totals {
    let mut t = Totals::default();
    for s in stays {
        t.add(s.area_ha, s.amount_kg, s.measured_kg);
    }
    t
}

/// A running job's totals from its live state: its area, and what the meter measured
/// when it measures, else what was commanded.
pub(crate) fn totals_of_state(s: &JobState) -> Totals {
    Totals {
        area_ha: s.area_ha,
        amount: s.measured_kg.unwrap_or(s.amount_kg),
        measured: s.measured_kg.is_some(),
    }
}

/// A finished job's totals and its prescription's unit: from its record's stays, kept
/// in the database once added up (by the job's revision, so a recompute adds them up
/// again), so that a year's application record neither replays every job nor reads
/// every prescription on every request.
pub(crate) async fn record_totals(state: &AppState, row: &JobRow) -> AppResult<(Totals, String)> {
    let revision = row.revision(state.config.max_rate);
    let finished = row.state == JobStatus::Finished;
    if finished && let Some(kept) = db::records::totals(&state.db.read, row.id, &revision).await? {
        return Ok(kept);
    }
    let unit = unit_of(state, row).await?;
    let stays = crate::service::job_view::stays(state, row).await?;
    let t = state.offload.run(move || totals_of(&stays)).await?;
    if finished {
        db::records::keep_totals(&state.db.write, row.id, &revision, &t, &unit).await?;
    }
    Ok((t, unit))
}
