//! Products: what a job spreads, with its nutrient contents.

use super::Pool;
use super::{Corrupt, now_ms};
use sqlx::FromRow;
use wheelgrid_core::nutrients::{Contents, Form};

/// A product row.
#[derive(Debug, Clone, FromRow)]
pub struct ProductRow {
    /// Id.
    pub id: i64,
    /// What the farm calls it.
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
    pub form: String,
    /// A liquid's density, kg a litre.
    pub density_kg_l: Option<f64>,
    /// How many jobs name it.
    pub jobs: i64,
    /// Created, ms since the epoch.
    pub created_ms: i64,
    /// Last changed, ms since the epoch.
    pub updated_ms: i64,
}

/// A product as written: its trimmed name and checked contents.
#[derive(Debug, Clone)]
pub struct NewProduct {
    /// Name.
    pub name: String,
    /// Contents and form.
    pub contents: Contents,
}

const SELECT: &str = "SELECT p.id, p.name, p.n_percent, p.p2o5_percent, p.k2o_percent, p.s_percent, p.form, \
     p.density_kg_l, (SELECT COUNT(*) FROM jobs j WHERE j.product_id = p.id) AS jobs, p.created_ms, p.updated_ms \
     FROM products p";

/// Adds a product; answers its id.
pub async fn insert(pool: &Pool, p: &NewProduct) -> sqlx::Result<i64> {
    let c = &p.contents;
    sqlx::query_scalar(
        "INSERT INTO products (name, n_percent, p2o5_percent, k2o_percent, s_percent, form, density_kg_l, \
         created_ms, updated_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $8) RETURNING id",
    )
    .bind(&p.name)
    .bind(c.n_percent)
    .bind(c.p2o5_percent)
    .bind(c.k2o_percent)
    .bind(c.s_percent)
    .bind(c.form.as_str())
    .bind(c.density_kg_l)
    .bind(now_ms())
    // Not kept prepared, as `fields::update`: sqlx's Any driver binds a solid's NULL
    // density as a float4, and a statement kept prepared from it would refuse a liquid's.
    .persistent(false)
    .fetch_one(pool)
    .await
}

/// Every product, by name.
pub async fn list(pool: &Pool) -> sqlx::Result<Vec<ProductRow>> {
    sqlx::query_as(&format!("{SELECT} ORDER BY p.name, p.id"))
        .fetch_all(pool)
        .await
}

/// One product.
pub async fn get(pool: &Pool, id: i64) -> sqlx::Result<Option<ProductRow>> {
    sqlx::query_as(&format!("{SELECT} WHERE p.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// Replaces a product; answers whether it existed.
pub async fn update(pool: &Pool, id: i64, p: &NewProduct) -> sqlx::Result<bool> {
    let c = &p.contents;
    let done = sqlx::query(
        "UPDATE products SET name = $1, n_percent = $2, p2o5_percent = $3, k2o_percent = $4, s_percent = $5, \
         form = $6, density_kg_l = $7, updated_ms = $8 WHERE id = $9",
    )
    .bind(&p.name)
    .bind(c.n_percent)
    .bind(c.p2o5_percent)
    .bind(c.k2o_percent)
    .bind(c.s_percent)
    .bind(c.form.as_str())
    .bind(c.density_kg_l)
    .bind(now_ms())
    .bind(id)
    // Not kept prepared: a NULL density's type would stick (see `insert`).
    .persistent(false)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Removes a product; answers whether it existed. Fails on a foreign key while a job
/// names it.
pub async fn delete(pool: &Pool, id: i64) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM products WHERE id = $1")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// The newest job that names product `id`, if any: the one a refusal to delete names.
pub async fn a_job_of(pool: &Pool, id: i64) -> sqlx::Result<Option<(i64, String)>> {
    sqlx::query_as("SELECT id, name FROM jobs WHERE product_id = $1 ORDER BY id DESC LIMIT 1")
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// The product job `job_id` spreads, if it names one.
pub async fn of_job(pool: &Pool, job_id: i64) -> sqlx::Result<Option<ProductRow>> {
    sqlx::query_as(&format!(
        "{SELECT} WHERE p.id = (SELECT product_id FROM jobs WHERE id = $1)"
    ))
    .bind(job_id)
    .fetch_optional(pool)
    .await
}

impl ProductRow {
    /// Its contents, as the core computes with them.
    pub fn contents(&self) -> Result<Contents, Corrupt> {
        let form = Form::of_name(&self.form)
            .ok_or_else(|| Corrupt::new("product", self.id, format!("form '{}'", self.form)))?;
        Ok(Contents {
            n_percent: self.n_percent,
            p2o5_percent: self.p2o5_percent,
            k2o_percent: self.k2o_percent,
            s_percent: self.s_percent,
            form,
            density_kg_l: self.density_kg_l,
        })
    }
}
