//! The pages of issue 30: the products (list, new, edit, delete), the printable
//! application record with the farm's name, and what the report adds: the product, its
//! nutrients and the job's latest notes.

use super::views::Chrome;
use super::{Page, PageError, PageResult, chrome, html};
use crate::db;
use crate::error::AppError;
use crate::i18n::{Words as _, t, t1};
use crate::service::products::{JobProduct, ProductView};
use crate::service::records::{self, Application, RecordsQuery};
use askama::Template;
use axum::extract::{Path, Query};
use wheelgrid_core::nutrients::{Form, Nutrients, Source};
use wheelgrid_core::units::Units;

/// A product in the list, its contents in words.
pub(super) struct ProductItem {
    pub id: i64,
    pub name: String,
    pub contents: String,
    pub form: String,
    pub jobs: i64,
}

impl ProductItem {
    fn of(p: &ProductView) -> ProductItem {
        ProductItem {
            id: p.id,
            name: p.name.clone(),
            contents: contents_words(p.n_percent, p.p2o5_percent, p.k2o_percent, p.s_percent),
            form: match (p.form, p.density_kg_l) {
                (Form::Liquid, Some(d)) => t1("prod-liquid-density", "density", format!("{d}")),
                (Form::Liquid, None) => t("prod-liquid"),
                (Form::Solid, _) => t("prod-solid"),
            },
            jobs: p.jobs,
        }
    }
}

/// `27 N · 0 P2O5 · 0 K2O · 4 S (%)`.
fn contents_words(n: f64, p: f64, k: f64, s: f64) -> String {
    format!("{n} N · {p} P₂O₅ · {k} K₂O · {s} S (%)")
}

/// The product form's starting values.
pub(super) struct ProductForm {
    pub api: String,
    pub then: String,
    pub name: String,
    pub n: String,
    pub p: String,
    pub k: String,
    pub s: String,
    pub liquid: bool,
    pub density: String,
    pub submit: String,
}

impl ProductForm {
    fn new_product() -> ProductForm {
        ProductForm {
            api: "POST /api/v1/products".into(),
            then: "/products".into(),
            name: String::new(),
            n: "0".into(),
            p: "0".into(),
            k: "0".into(),
            s: "0".into(),
            liquid: false,
            density: String::new(),
            submit: t("prod-add"),
        }
    }

    fn edit(p: &ProductView) -> ProductForm {
        ProductForm {
            api: format!("PUT /api/v1/products/{}", p.id),
            then: "/products".into(),
            name: p.name.clone(),
            n: p.n_percent.to_string(),
            p: p.p2o5_percent.to_string(),
            k: p.k2o_percent.to_string(),
            s: p.s_percent.to_string(),
            liquid: p.form == Form::Liquid,
            density: p.density_kg_l.map_or(String::new(), |d| d.to_string()),
            submit: t("prod-save"),
        }
    }
}

#[derive(Template)]
#[template(path = "products.html")]
pub(super) struct ProductsPage {
    pub chrome: Chrome,
    pub products: Vec<ProductItem>,
    pub form: ProductForm,
}

#[derive(Template)]
#[template(path = "product.html")]
pub(super) struct ProductPage {
    pub chrome: Chrome,
    pub product: ProductItem,
    pub form: ProductForm,
}

/// `/products`: the list, and the form for a new one.
pub(super) async fn products_page(Page { state, me }: Page) -> PageResult {
    let rows = db::products::list(&state.db.read).await?;
    html(ProductsPage {
        chrome: chrome(&me, t("nav-products")),
        products: rows
            .iter()
            .map(|r| ProductItem::of(&ProductView::from(r)))
            .collect(),
        form: ProductForm::new_product(),
    })
}

/// `/products/{id}`: one product, its form (operators) and its Delete button.
pub(super) async fn product_page(Page { state, me }: Page, Path(id): Path<i64>) -> PageResult {
    let view = ProductView::from(&crate::service::products::load(&state, id).await?);
    html(ProductPage {
        chrome: chrome(&me, t1("prod-title", "name", &view.name)),
        product: ProductItem::of(&view),
        form: ProductForm::edit(&view),
    })
}

/// Nutrients in words for the pages: per hectare and in all.
pub(super) struct NutrientsView {
    /// `54.0 kg/ha (97.2 kg)` for each of N, P2O5, K2O, S (in pounds an acre and pounds
    /// for a reader of US units).
    pub n: String,
    pub p2o5: String,
    pub k2o: String,
    pub s: String,
    /// Where the amount came from, in words.
    pub from: String,
}

impl NutrientsView {
    pub(super) fn of(n: &Nutrients, units: Units) -> NutrientsView {
        let each = |per_ha: f64, kg: f64| {
            let ((rate, per), (mass, of)) = (units.mass_rate(per_ha), units.mass(kg));
            format!("{rate:.1} {per} ({mass:.1} {of})")
        };
        NutrientsView {
            n: each(n.n_kg_ha, n.n_kg),
            p2o5: each(n.p2o5_kg_ha, n.p2o5_kg),
            k2o: each(n.k2o_kg_ha, n.k2o_kg),
            s: each(n.s_kg_ha, n.s_kg),
            from: t(match n.from {
                Source::Measured => "rec-from-measured",
                Source::Commanded => "rec-from-commanded",
            }),
        }
    }
}

/// The latest notes in words: the text, and who wrote it when.
pub(super) struct NotesLine {
    pub text: String,
    pub by: String,
}

impl NotesLine {
    pub(super) fn of(n: &crate::service::notes::NotesView) -> NotesLine {
        NotesLine {
            text: n.text.clone(),
            by: t1(
                "rec-notes-by",
                "who",
                format!("{}, {}", n.user_name, utc_minute(n.at_ms)),
            ),
        }
    }
}

/// `2026-04-02 10:15 UTC`: a printed record names its times absolutely.
pub(super) fn utc_minute(ms: i64) -> String {
    time::OffsetDateTime::from_unix_timestamp(ms.div_euclid(1000))
        .map(|t| {
            format!(
                "{} {:02}:{:02} UTC",
                records::day_text(t.date()),
                t.hour(),
                t.minute()
            )
        })
        .unwrap_or_default()
}

/// The product as the report names it: its name and contents.
pub(super) fn product_words(p: &JobProduct) -> String {
    format!(
        "{} — {}",
        p.name,
        contents_words(p.n_percent, p.p2o5_percent, p.k2o_percent, p.s_percent)
    )
}

/// One application on the printable record.
pub(super) struct ApplicationBlock {
    pub job_id: i64,
    pub job: String,
    pub day: String,
    pub field: String,
    pub area: String,
    pub product: String,
    pub amount: String,
    pub nutrients: Option<NutrientsView>,
    pub notes: Option<NotesLine>,
    pub archived: bool,
    /// The sealed record's chain head, printed so the paper can be matched to the
    /// database.
    pub chain_head: Option<String>,
}

impl ApplicationBlock {
    /// The application as a reader of `units` reads it: the amount in their product
    /// (with the kilograms beside, which a record in most countries must give), the area
    /// in acres for US units.
    fn of(a: &Application, units: Units) -> ApplicationBlock {
        let shown = units.shown(&format!("{}/ha", a.unit));
        let kg = a
            .amount_kg
            .filter(|_| shown.product != "kg")
            .map_or(String::new(), |kg| format!(" ({kg:.1} kg)"));
        ApplicationBlock {
            job_id: a.job_id,
            job: a.job.clone(),
            day: a.day.clone(),
            field: a.field.clone(),
            area: super::report::area_words(&shown, a.area_ha),
            product: a
                .product
                .as_ref()
                .map_or_else(|| t("rec-no-product"), product_words),
            amount: format!(
                "{:.1} {}{kg} · {}",
                shown.amount(a.amount),
                shown.product,
                t(match a.amount_from {
                    Source::Measured => "rec-from-measured",
                    Source::Commanded => "rec-from-commanded",
                })
            ),
            nutrients: a.nutrients.as_ref().map(|n| NutrientsView::of(n, units)),
            notes: a.notes_by.as_ref().map(NotesLine::of),
            chain_head: a.chain_head.clone(),
            archived: a.archived,
        }
    }
}

/// A field in the record's filter.
pub(super) struct FieldChoice {
    pub id: i64,
    pub name: String,
    pub chosen: bool,
}

#[derive(Template)]
#[template(path = "records.html")]
pub(super) struct RecordsPage {
    pub chrome: Chrome,
    pub farm_name: String,
    pub from: String,
    pub to: String,
    /// `2026-01-01 – 2026-12-31`.
    pub span: String,
    pub field_name: String,
    pub fields: Vec<FieldChoice>,
    pub field_query: String,
    pub applications: Vec<ApplicationBlock>,
    pub printed: String,
}

/// `/records?from=..&to=..[&field_id=]`: the application record to print; this year
/// when no span is given.
pub(super) async fn records_page(
    Page { state, me }: Page,
    Query(mut query): Query<RecordsQuery>,
) -> PageResult {
    let today = records::day_of_ms(db::now_ms())
        .ok_or_else(|| PageError::from(AppError::Internal(anyhow::anyhow!("no clock"))))?;
    if query.from.as_deref().is_none_or(str::is_empty) {
        query.from = Some(format!("{:04}-01-01", today.year()));
    }
    if query.to.as_deref().is_none_or(str::is_empty) {
        query.to = Some(format!("{:04}-12-31", today.year()));
    }
    let span = query.span()?;
    let applications = records::applications(&state, &span).await?;
    let fields = db::fields::list(&state.db.read).await?;
    let field_name = span
        .field_id
        .and_then(|id| fields.iter().find(|f| f.id == id))
        .map_or_else(|| t("rec-all-fields"), |f| f.name.clone());
    html(RecordsPage {
        chrome: chrome(&me, t("rec-title")),
        farm_name: records::farm_name(&state).await?,
        from: records::day_text(span.from),
        to: records::day_text(span.to),
        span: format!(
            "{} – {}",
            records::day_text(span.from),
            records::day_text(span.to)
        ),
        field_name,
        fields: fields
            .iter()
            .map(|f| FieldChoice {
                id: f.id,
                name: f.name.clone(),
                chosen: Some(f.id) == span.field_id,
            })
            .collect(),
        field_query: span
            .field_id
            .map_or(String::new(), |id| format!("&field_id={id}")),
        applications: applications
            .iter()
            .map(|a| ApplicationBlock::of(a, me.units))
            .collect(),
        printed: utc_minute(db::now_ms()),
    })
}

/// The filter as the form shows it again.
pub(super) struct JobsFilter {
    pub field_id: i64,
    pub from: String,
    pub to: String,
    /// Whether anything is filtered.
    pub active: bool,
}

/// The jobs the list's filter asks for, newest first, named; a bad day or field is 422
/// naming it.
pub(super) async fn filtered_jobs(
    state: &crate::state::AppState,
    q: &records::JobsQuery,
) -> Result<(Vec<super::views::JobItem>, JobsFilter), PageError> {
    let (filter, from, to) = q.filter()?;
    let field_id = filter.field_id;
    let rows = db::jobs::list_where(&state.db.read, &filter).await?;
    let fields = db::fields::list(&state.db.read).await?;
    let devices = db::devices::list(&state.db.read).await?;
    let jobs = rows
        .iter()
        .map(|j| super::views::JobItem::of(j).named(&fields, &devices))
        .collect();
    Ok((
        jobs,
        JobsFilter {
            field_id: field_id.unwrap_or(0),
            from: from.map(records::day_text).unwrap_or_default(),
            to: to.map(records::day_text).unwrap_or_default(),
            active: field_id.is_some() || from.is_some() || to.is_some(),
        },
    ))
}

/// The products a new job may name, for the job form's select.
pub(super) async fn product_choices(
    state: &crate::state::AppState,
) -> Result<Vec<ProductItem>, PageError> {
    Ok(db::products::list(&state.db.read)
        .await?
        .iter()
        .map(|r| ProductItem::of(&ProductView::from(r)))
        .collect())
}
