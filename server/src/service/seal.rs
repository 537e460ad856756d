//! Sealing a finished job's record (docs/method.md, "The chain"): its stays and a close
//! entry stored in `job_seals`, each entry hashed with the one before it, so that the
//! record as it was when the job finished (or was recomputed) can be matched to the
//! database and any change made there since shows (`wheelgrid verify`).
//!
//! Finishing a job seals version 1; a recompute of a finished job seals the next version
//! after the last; nothing is removed. Sealing is office work, done after the request
//! that finished the job has answered (a 400 ha job is a million stays); at start the
//! server seals every finished job that has no sealed record yet (one finished just
//! before a crash, or before the chain existed) and finishes any version whose sealing
//! stopped part way.

use crate::db::log::chain;
use crate::db::seals::{self, SealEntry, SealKind, SealedStay};
use crate::db::{self, jobs::JobRow, jobs::JobStatus};
use crate::error::AppResult;
use crate::service::job_view;
use crate::state::AppState;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use wheelgrid_core::job::Stay;

/// How many entries are stored in one transaction: short, so the log writer never waits
/// long for the write lock behind one (SQLite has one writer at a time).
const PER_TRANSACTION: usize = 500;

/// What a close entry says of its version: what the record was computed from, so the
/// job's row, its prescription and its log can be matched to it, and its totals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Summary {
    /// The job.
    pub job_id: i64,
    /// Its field.
    pub field_id: i64,
    /// Its implement.
    pub implement_id: i64,
    /// Its device.
    pub device_id: i64,
    /// The calibration its coefficients came from.
    pub calibration_id: Option<i64>,
    /// The coefficient given instead.
    pub coefficient: Option<f64>,
    /// Its first pass's direction.
    pub start_direction: String,
    /// SHA-256 of the job's setup as stored (`jobs.setup`).
    pub setup_sha256: String,
    /// The prescription version it ran with.
    pub prescription_version_id: Option<i64>,
    /// SHA-256 of that version's document as stored.
    pub prescription_sha256: Option<String>,
    /// The product the job spread, whose contents its nutrients are computed from.
    #[serde(default)]
    pub product_id: Option<i64>,
    /// SHA-256 of that product's contents ([`product_sha256`]).
    #[serde(default)]
    pub product_sha256: Option<String>,
    /// The first log entry of the job.
    pub first_log_id: i64,
    /// The last.
    pub last_log_id: Option<i64>,
    /// The hash of the device's log entry at `last_log_id` (or the last before it): the
    /// log's chain head when the job finished.
    pub log_head: Option<String>,
    /// When the job started, ms since the epoch.
    pub created_ms: i64,
    /// When it finished.
    pub finished_ms: Option<i64>,
    /// How many stays this version holds.
    pub stays: u64,
    /// Their area, ha.
    pub area_ha: f64,
    /// Their product, in the prescription's product unit.
    pub amount_kg: f64,
}

/// Why a job is sealed now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Occasion {
    /// It finished, or was recomputed: its record is sealed as a new version when it
    /// differs from the last sealed one.
    Changed,
    /// The start's sweep: only a job with no sealed record, or a version left part way.
    Sweep,
}

/// What sealing did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Sealed {
    /// A version was sealed: its close entry's hash.
    Version(i64, String),
    /// The job's last sealed version is its record as it stands.
    Already,
    /// Nothing: the job is running, or (at the sweep) its record was computed with
    /// another setup than the one its last version names, which `verify` reports.
    Left,
    /// Another server stored the same entries first.
    Raced,
}

/// SHA-256 of `text`, in lowercase hex.
pub(crate) fn sha256_hex(text: &str) -> String {
    chain::hex(&Sha256::digest(text.as_bytes()))
}

/// SHA-256 of a product's contents (not its name, which may change): the JSON
/// `{"n_percent":..,"p2o5_percent":..,"k2o_percent":..,"s_percent":..,"form":..,
/// "density_kg_l":..}`. The server refuses to change the contents of a product a job
/// used, so a change shows as a break.
pub(crate) fn product_sha256(p: &db::products::ProductRow) -> String {
    let contents = serde_json::json!({
        "n_percent": p.n_percent,
        "p2o5_percent": p.p2o5_percent,
        "k2o_percent": p.k2o_percent,
        "s_percent": p.s_percent,
        "form": p.form,
        "density_kg_l": p.density_kg_l,
    });
    sha256_hex(&contents.to_string())
}

/// A stay's figures as sealed.
pub(crate) fn sealed_stay(s: &Stay) -> SealedStay {
    SealedStay {
        pass: i64::from(s.pass),
        m: i64::from(s.m),
        n: i64::from(s.n),
        section: s.section.map(i64::from),
        from_m: s.from_m,
        to_m: s.to_m,
        area_ha: s.area_ha,
        rate: s.rate,
        amount_kg: s.amount_kg,
        commanded: i64::from(s.commanded),
        measured_kg: s.measured_kg,
        measured_rate: s.measured_rate,
        placed_from_m: s.placed_from_m,
        placed_to_m: s.placed_to_m,
    }
}

/// What a close of `row`'s record of `stays` says, with the database's prescription and
/// log as they are now.
pub(crate) async fn summary(state: &AppState, row: &JobRow, stays: &[Stay]) -> AppResult<Summary> {
    let prescription_sha256 = match row.prescription_version_id {
        Some(id) => db::prescriptions::version(&state.db.read, id)
            .await?
            .map(|v| sha256_hex(&v.document)),
        None => None,
    };
    let product = db::products::of_job(&state.db.read, row.id).await?;
    let log_head = match row.last_log_id {
        Some(last) => seals::log_hash_at(&state.db.read, row.device_id, last).await?,
        None => None,
    };
    Ok(Summary {
        job_id: row.id,
        field_id: row.field_id,
        implement_id: row.implement_id,
        device_id: row.device_id,
        calibration_id: row.calibration_id,
        coefficient: row.coefficient,
        start_direction: row.start_direction.clone(),
        setup_sha256: sha256_hex(&row.setup),
        prescription_version_id: row.prescription_version_id,
        prescription_sha256,
        product_id: product.as_ref().map(|p| p.id),
        product_sha256: product.as_ref().map(product_sha256),
        first_log_id: row.first_log_id,
        last_log_id: row.last_log_id,
        log_head,
        created_ms: row.created_ms,
        finished_ms: row.finished_ms,
        stays: stays.len() as u64,
        area_ha: stays.iter().map(|s| s.area_ha).sum(),
        amount_kg: stays.iter().map(|s| s.amount_kg).sum(),
    })
}

/// Whether `close` names the setup and coefficients `row` has now: the record it seals is
/// the one the job's row gives.
fn names(close: &SealEntry, row: &JobRow) -> bool {
    let named: Option<Summary> = close
        .summary
        .as_deref()
        .and_then(|s| serde_json::from_str(s).ok());
    named.is_some_and(|s| {
        s.setup_sha256 == sha256_hex(&row.setup)
            && s.calibration_id == row.calibration_id
            && s.coefficient == row.coefficient
    })
}

/// Seals job `job_id`'s record if `occasion` calls for it.
pub(crate) async fn seal(state: &AppState, job_id: i64, occasion: Occasion) -> AppResult<Sealed> {
    let row = crate::service::jobs::load(state, job_id).await?;
    if row.state != JobStatus::Finished {
        return Ok(Sealed::Left);
    }
    let last = seals::last(&state.db.write, job_id).await?;
    // Where the next entry goes: its number, version, the hash before it, and how many of
    // the version's stays are stored already.
    let (entry, version, mut prev, stored) = match &last {
        None => (1, 1, None, 0),
        Some(close) if close.kind == SealKind::Close => {
            if names(close, &row) {
                return Ok(Sealed::Already);
            }
            if occasion == Occasion::Sweep {
                return Ok(Sealed::Left);
            }
            (
                close.entry + 1,
                close.version + 1,
                Some(close.hash.clone()),
                0,
            )
        }
        Some(stay) => {
            let opened = seals::last_close(&state.db.write, job_id)
                .await?
                .map_or(0, |c| c.entry);
            let stored = usize::try_from(stay.entry - opened).unwrap_or(0);
            (
                stay.entry + 1,
                stay.version,
                Some(stay.hash.clone()),
                stored,
            )
        }
    };
    let done = job_view::finished(state, &row).await?;
    let stays = &done.stays;
    let summary = summary(state, &row, stays).await?;
    let text = serde_json::to_string(&summary).map_err(anyhow::Error::from)?;
    let mut writer = Some(state.db.bulk_writer()?);
    let mut next = entry;
    let mut batch = Vec::with_capacity(PER_TRANSACTION);
    let mut push = |batch: &mut Vec<SealEntry>, kind, stay, summary| {
        let mut e = SealEntry {
            job_id,
            entry: next,
            version,
            kind,
            stay,
            summary,
            hash: String::new(),
        };
        e.hash = chain::link(prev.as_deref(), &e.content());
        prev = Some(e.hash.clone());
        next += 1;
        batch.push(e);
    };
    let pending = stays.len().saturating_sub(stored);
    for (i, s) in stays.iter().skip(stored).enumerate() {
        push(&mut batch, SealKind::Stay, Some(sealed_stay(s)), None);
        if i + 1 == pending {
            push(&mut batch, SealKind::Close, None, Some(text.clone()));
        }
        let full = batch.len() >= PER_TRANSACTION || i + 1 == pending;
        if full && !store(state, &mut writer, std::mem::take(&mut batch)).await? {
            return Ok(Sealed::Raced);
        }
    }
    if pending == 0 {
        push(&mut batch, SealKind::Close, None, Some(text));
        if !store(state, &mut writer, std::mem::take(&mut batch)).await? {
            return Ok(Sealed::Raced);
        }
    }
    let head = prev.unwrap_or_default();
    tracing::info!(job_id, version, stays = stays.len(), head = %head, "a job's record sealed");
    Ok(Sealed::Version(version, head))
}

/// Stores `batch` through `writer` on an office thread (the connection goes there and
/// back); answers whether it was stored (`false`: another server stored its places).
async fn store(
    state: &AppState,
    writer: &mut Option<crate::db::log::LogDb>,
    batch: Vec<SealEntry>,
) -> AppResult<bool> {
    let Some(mut db) = writer.take() else {
        return Err(anyhow::anyhow!("the sealing connection was lost").into());
    };
    let (db, stored) = state
        .offload
        .run(move || {
            let stored = seals::append(&mut db, &batch);
            (db, stored)
        })
        .await?;
    *writer = Some(db);
    Ok(stored?)
}

/// Seals `job_id` after the request that changed it, as office work of its own: a
/// failure is logged, and the next start's sweep tries again.
pub(crate) fn seal_soon(state: &AppState, job_id: i64) {
    let state = state.clone();
    tokio::spawn(async move {
        if let Err(e) = seal(&state, job_id, Occasion::Changed).await {
            tracing::warn!(job_id, error = %e, "sealing a job's record failed; the next start tries again");
        }
    });
}

/// The start's sweep, on the office runtime: every finished job without a sealed record,
/// and every version whose sealing stopped part way.
pub(crate) fn sweep(state: &AppState) {
    let Some(office) = state.office.handle().cloned() else {
        return;
    };
    let state = state.clone();
    office.spawn(async move {
        let jobs = async {
            let mut jobs = seals::unsealed_jobs(&state.db.read).await?;
            jobs.extend(seals::open_jobs(&state.db.read).await?);
            Ok::<_, sqlx::Error>(jobs)
        };
        let jobs = match jobs.await {
            Ok(jobs) => jobs,
            Err(e) => {
                tracing::warn!(error = %e, "finding the jobs to seal failed");
                return;
            }
        };
        for job_id in jobs {
            match seal(&state, job_id, Occasion::Sweep).await {
                Ok(_) => {}
                Err(e) => tracing::warn!(job_id, error = %e, "sealing a job's record failed"),
            }
        }
    });
}

/// A job's seal as its view and report show it.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub(crate) struct SealView {
    /// The sealed version the record is (1 at finish, one more for each recompute).
    pub version: i64,
    /// The hash of its close entry: the job's chain head, which a printed record carries.
    pub head: String,
    /// Whether it is the record as the job stands: false while a new version is being
    /// sealed (just after a finish or a recompute), or when the job's row no longer
    /// matches it (`wheelgrid verify` tells).
    pub current: bool,
}

/// Job `row`'s latest sealed version, if it has one.
pub(crate) async fn view(state: &AppState, row: &JobRow) -> AppResult<Option<SealView>> {
    let Some(close) = seals::last_close(&state.db.read, row.id).await? else {
        return Ok(None);
    };
    Ok(Some(SealView {
        version: close.version,
        current: names(&close, row),
        head: close.hash,
    }))
}
