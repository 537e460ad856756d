//! Finished jobs' sealed records (`job_seals`, docs/method.md "The chain"): each job's
//! stays in the record's order and a `close` entry after them, version after version,
//! every entry carrying the SHA-256 of its content and of the hash before it. Entries are
//! only added; nothing here changes or deletes one.

use super::Pool;
use super::log::{LogDb, LogResult, Value};
use sqlx::Row as _;

/// What an entry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SealKind {
    /// One stay of the record.
    Stay,
    /// The end of a version: what it was computed from, and its totals.
    Close,
}

impl SealKind {
    /// As stored.
    pub fn as_str(self) -> &'static str {
        match self {
            SealKind::Stay => "stay",
            SealKind::Close => "close",
        }
    }
}

/// A stay's figures, as stored (`commanded` as 0 or 1).
#[derive(Debug, Clone, PartialEq)]
pub struct SealedStay {
    /// The pass.
    pub pass: i64,
    /// The cell along the rows.
    pub m: i64,
    /// The cell across.
    pub n: i64,
    /// The section, on an implement with sections.
    pub section: Option<i64>,
    /// Where it began along the pass, m.
    pub from_m: f64,
    /// Where it ended, m.
    pub to_m: f64,
    /// Area worked, ha.
    pub area_ha: f64,
    /// The rate, in the prescription's unit.
    pub rate: f64,
    /// The product applied, in the prescription's product.
    pub amount_kg: f64,
    /// 1 where the rate was the one commanded.
    pub commanded: i64,
    /// What the meter measured.
    pub measured_kg: Option<f64>,
    /// Its rate.
    pub measured_rate: Option<f64>,
    /// Where it began, placed after the fact.
    pub placed_from_m: Option<f64>,
    /// Where it ended, placed after the fact.
    pub placed_to_m: Option<f64>,
}

/// One entry of a job's sealed record.
#[derive(Debug, Clone, PartialEq)]
pub struct SealEntry {
    /// The job.
    pub job_id: i64,
    /// Its place in the job's chain, from 1.
    pub entry: i64,
    /// The record's version it belongs to, from 1.
    pub version: i64,
    /// A stay or a close.
    pub kind: SealKind,
    /// A stay's figures.
    pub stay: Option<SealedStay>,
    /// A close's summary (JSON).
    pub summary: Option<String>,
    /// Its hash.
    pub hash: String,
}

impl SealEntry {
    /// The content its hash covers: its columns but the hash, as one JSON array
    /// `[job_id,entry,version,kind,pass,m,n,section,from_m,to_m,area_ha,rate,amount_kg,
    /// commanded,measured_kg,measured_rate,placed_from_m,placed_to_m,summary]`, numbers in
    /// their shortest form that reads back exactly.
    pub fn content(&self) -> String {
        use serde_json::Value;
        let s = self.stay.as_ref();
        let int =
            |f: &dyn Fn(&SealedStay) -> Option<i64>| s.and_then(f).map_or(Value::Null, Value::from);
        let real =
            |f: &dyn Fn(&SealedStay) -> Option<f64>| s.and_then(f).map_or(Value::Null, Value::from);
        let items = vec![
            Value::from(self.job_id),
            Value::from(self.entry),
            Value::from(self.version),
            Value::from(self.kind.as_str()),
            int(&|s| Some(s.pass)),
            int(&|s| Some(s.m)),
            int(&|s| Some(s.n)),
            int(&|s| s.section),
            real(&|s| Some(s.from_m)),
            real(&|s| Some(s.to_m)),
            real(&|s| Some(s.area_ha)),
            real(&|s| Some(s.rate)),
            real(&|s| Some(s.amount_kg)),
            int(&|s| Some(s.commanded)),
            real(&|s| s.measured_kg),
            real(&|s| s.measured_rate),
            real(&|s| s.placed_from_m),
            real(&|s| s.placed_to_m),
            self.summary.clone().map_or(Value::Null, Value::from),
        ];
        Value::Array(items).to_string()
    }
}

/// The columns of an entry, in [`SealEntry::content`]'s order, then its hash.
const COLUMNS: &str = "job_id, entry, version, kind, pass, m, n, section, from_m, to_m, area_ha, \
     rate, amount_kg, commanded, measured_kg, measured_rate, placed_from_m, placed_to_m, summary, hash";
/// How many columns an entry has.
const WIDTH: usize = 20;
/// How many entries one statement inserts.
const PER_STATEMENT: usize = 100;

/// The insert of `rows` entries.
fn insert(rows: usize) -> String {
    let rows: Vec<String> = (0..rows)
        .map(|i| {
            let marks: Vec<String> = (1..=WIDTH).map(|j| format!("${}", i * WIDTH + j)).collect();
            format!("({})", marks.join(", "))
        })
        .collect();
    format!(
        "INSERT INTO job_seals ({COLUMNS}) VALUES {}",
        rows.join(", ")
    )
}

/// An entry's columns as bound.
fn values(e: &SealEntry, out: &mut Vec<Value>) {
    let s = e.stay.as_ref();
    out.extend([
        Value::Int(Some(e.job_id)),
        Value::Int(Some(e.entry)),
        Value::Int(Some(e.version)),
        Value::Text(Some(e.kind.as_str().to_string())),
        Value::Int(s.map(|s| s.pass)),
        Value::Int(s.map(|s| s.m)),
        Value::Int(s.map(|s| s.n)),
        Value::Int(s.and_then(|s| s.section)),
        Value::Real(s.map(|s| s.from_m)),
        Value::Real(s.map(|s| s.to_m)),
        Value::Real(s.map(|s| s.area_ha)),
        Value::Real(s.map(|s| s.rate)),
        Value::Real(s.map(|s| s.amount_kg)),
        Value::Int(s.map(|s| s.commanded)),
        Value::Real(s.and_then(|s| s.measured_kg)),
        Value::Real(s.and_then(|s| s.measured_rate)),
        Value::Real(s.and_then(|s| s.placed_from_m)),
        Value::Real(s.and_then(|s| s.placed_to_m)),
        Value::Text(e.summary.clone()),
        Value::Text(Some(e.hash.clone())),
    ]);
}

/// Stores `entries` (all of one job, following its last) in one transaction, through a
/// connection of their own ([`super::Db::bulk_writer`]): prepared statements of a hundred
/// rows, so a few hundred entries hold SQLite's write lock for a millisecond or two,
/// never long enough to keep the log writer waiting. Answers `false`, storing none, when
/// one of their places is taken (another server sealing the same job).
pub fn append(db: &mut LogDb, entries: &[SealEntry]) -> LogResult<bool> {
    let full = insert(PER_STATEMENT);
    let rest = insert(entries.len() % PER_STATEMENT);
    let statements: Vec<(&str, Vec<Value>)> = entries
        .chunks(PER_STATEMENT)
        .map(|part| {
            let mut bound = Vec::with_capacity(part.len() * WIDTH);
            part.iter().for_each(|e| values(e, &mut bound));
            let sql = if part.len() == PER_STATEMENT {
                &full
            } else {
                &rest
            };
            (sql.as_str(), bound)
        })
        .collect();
    match db.in_transaction(&statements) {
        Ok(()) => Ok(true),
        Err(e) if e.is_unique_violation() => Ok(false),
        Err(e) => Err(e),
    }
}

/// Up to `limit` of a job's entries after entry `after`, in order.
pub async fn page(
    pool: &Pool,
    job_id: i64,
    after: i64,
    limit: i64,
) -> sqlx::Result<Vec<SealEntry>> {
    let rows = sqlx::query(&format!(
        "SELECT {COLUMNS} FROM job_seals WHERE job_id = $1 AND entry > $2 ORDER BY entry LIMIT $3"
    ))
    .bind(job_id)
    .bind(after)
    .bind(limit)
    .fetch_all(pool)
    .await?;
    rows.iter().map(entry).collect()
}

fn entry(r: &sqlx::any::AnyRow) -> sqlx::Result<SealEntry> {
    let kind: String = r.try_get(3)?;
    let kind = match kind.as_str() {
        "stay" => SealKind::Stay,
        _ => SealKind::Close,
    };
    let pass: Option<i64> = r.try_get(4)?;
    let stay = match pass {
        Some(pass) => Some(SealedStay {
            pass,
            m: r.try_get::<Option<i64>, _>(5)?.unwrap_or(0),
            n: r.try_get::<Option<i64>, _>(6)?.unwrap_or(0),
            section: r.try_get(7)?,
            from_m: real(r, 8)?,
            to_m: real(r, 9)?,
            area_ha: real(r, 10)?,
            rate: real(r, 11)?,
            amount_kg: real(r, 12)?,
            commanded: r.try_get::<Option<i64>, _>(13)?.unwrap_or(0),
            measured_kg: r.try_get(14)?,
            measured_rate: r.try_get(15)?,
            placed_from_m: r.try_get(16)?,
            placed_to_m: r.try_get(17)?,
        }),
        None => None,
    };
    Ok(SealEntry {
        job_id: r.try_get(0)?,
        entry: r.try_get(1)?,
        version: r.try_get(2)?,
        kind,
        stay,
        summary: r.try_get(18)?,
        hash: r.try_get(19)?,
    })
}

/// A figure a stay always has; a NULL one reads as NaN, which no content matches.
fn real(r: &sqlx::any::AnyRow, i: usize) -> sqlx::Result<f64> {
    Ok(r.try_get::<Option<f64>, _>(i)?.unwrap_or(f64::NAN))
}

/// A job's last entry, if it has any.
pub async fn last(pool: &Pool, job_id: i64) -> sqlx::Result<Option<SealEntry>> {
    let rows = sqlx::query(&format!(
        "SELECT {COLUMNS} FROM job_seals WHERE job_id = $1 ORDER BY entry DESC LIMIT 1"
    ))
    .bind(job_id)
    .fetch_all(pool)
    .await?;
    rows.first().map(entry).transpose()
}

/// A job's last close: the head of its latest sealed version.
pub async fn last_close(pool: &Pool, job_id: i64) -> sqlx::Result<Option<SealEntry>> {
    let rows = sqlx::query(&format!(
        "SELECT {COLUMNS} FROM job_seals WHERE job_id = $1 AND kind = 'close' \
         ORDER BY entry DESC LIMIT 1"
    ))
    .bind(job_id)
    .fetch_all(pool)
    .await?;
    rows.first().map(entry).transpose()
}

/// Finished jobs without any sealed entry, oldest first.
pub async fn unsealed_jobs(pool: &Pool) -> sqlx::Result<Vec<i64>> {
    sqlx::query_scalar(
        "SELECT id FROM jobs WHERE state = 'finished' AND NOT EXISTS \
         (SELECT 1 FROM job_seals s WHERE s.job_id = jobs.id) ORDER BY id",
    )
    .fetch_all(pool)
    .await
}

/// Jobs whose last entry is a stay: a version whose sealing stopped part way.
pub async fn open_jobs(pool: &Pool) -> sqlx::Result<Vec<i64>> {
    sqlx::query_scalar(
        "SELECT s.job_id FROM job_seals s WHERE s.entry = (SELECT MAX(entry) FROM job_seals t \
         WHERE t.job_id = s.job_id) AND s.kind = 'stay' ORDER BY s.job_id",
    )
    .fetch_all(pool)
    .await
}

/// Every job with sealed entries, and every finished one, in order.
pub async fn jobs_to_verify(pool: &Pool) -> sqlx::Result<Vec<(i64, String)>> {
    sqlx::query_as(
        "SELECT id, state FROM jobs WHERE state = 'finished' OR EXISTS \
         (SELECT 1 FROM job_seals s WHERE s.job_id = jobs.id) ORDER BY id",
    )
    .fetch_all(pool)
    .await
}

/// The hash of device `device_id`'s log entry at `id`, or of the last before it, in hex.
pub async fn log_hash_at(pool: &Pool, device_id: i64, id: i64) -> sqlx::Result<Option<String>> {
    let hash: Option<Option<Vec<u8>>> = sqlx::query_scalar(
        "SELECT hash FROM device_log WHERE device_id = $1 AND id <= $2 ORDER BY id DESC LIMIT 1",
    )
    .bind(device_id)
    .bind(id)
    .fetch_optional(pool)
    .await?;
    Ok(hash.flatten().map(|h| super::log::chain::hex(&h)))
}

/// Every device, in order: each has a chain of its log.
pub async fn devices(pool: &Pool) -> sqlx::Result<Vec<i64>> {
    sqlx::query_scalar("SELECT id FROM devices ORDER BY id")
        .fetch_all(pool)
        .await
}
