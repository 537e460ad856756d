//! `wheelgrid verify`: checks every chain in the database (docs/method.md, "The chain"):
//! each device's log, and each finished job's sealed record with what its close entries
//! name (the job's row, its prescription, its log). Every break is named: which device
//! or job, which entry, and what does not hold.

use crate::db::log::chain::{self, Stored};
use crate::db::seals::{self, SealEntry, SealKind};
use crate::db::{self, Db};
use crate::service::seal::{Summary, sha256_hex};
use std::fmt;

/// What a check found.
#[derive(Debug, Default)]
pub struct Report {
    /// Log entries checked.
    pub log_entries: u64,
    /// Of them, stored before the chain began (no hash, none before them with one).
    pub unchained: u64,
    /// Devices.
    pub devices: u64,
    /// Sealed entries checked.
    pub sealed_entries: u64,
    /// Jobs whose records were checked.
    pub jobs: u64,
    /// Each break, as a sentence naming where.
    pub breaks: Vec<String>,
}

impl Report {
    /// Every entry checked.
    pub fn entries(&self) -> u64 {
        self.log_entries + self.sealed_entries
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} entries checked: {} of the log of {} devices",
            self.entries(),
            self.log_entries,
            self.devices
        )?;
        if self.unchained > 0 {
            write!(f, " ({} stored before the chain began)", self.unchained)?;
        }
        write!(
            f,
            ", {} of the sealed records of {} jobs; ",
            self.sealed_entries, self.jobs
        )?;
        match self.breaks.len() {
            0 => write!(f, "every chain holds"),
            1 => write!(f, "1 break"),
            n => write!(f, "{n} breaks"),
        }
    }
}

/// Checks every chain of `db`.
pub async fn verify(db: &Db) -> anyhow::Result<Report> {
    let mut report = Report::default();
    let devices = seals::devices(&db.read).await?;
    let reader = db.log_reader(None)?;
    let log = tokio::task::spawn_blocking(move || -> anyhow::Result<Report> {
        let mut report = Report::default();
        for device_id in devices {
            check_device(&reader, device_id, &mut report)?;
        }
        Ok(report)
    })
    .await??;
    report.log_entries = log.log_entries;
    report.unchained = log.unchained;
    report.devices = log.devices;
    report.breaks = log.breaks;
    for (job_id, state) in seals::jobs_to_verify(&db.read).await? {
        check_job(db, job_id, &state, &mut report).await?;
    }
    Ok(report)
}

/// Checks device `device_id`'s log.
fn check_device(
    reader: &db::log::LogDb,
    device_id: i64,
    report: &mut Report,
) -> anyhow::Result<()> {
    // The hash of the row before, as stored, and whether the chain has begun.
    let mut prev: Option<String> = None;
    let mut began = false;
    let breaks = &mut report.breaks;
    let mut unchained = 0;
    let n = chain::walk(reader, device_id, |id, stored, hash| {
        let at = format!("device {device_id}, log entry {id}");
        match (stored, hash) {
            (_, None) if !began => unchained += 1,
            (_, None) => breaks.push(format!(
                "{at}: it has no hash, though entries of the device before it have"
            )),
            (None, Some(_)) => {
                began = true;
                breaks.push(format!("{at}: a column does not hold a value of its type"));
            }
            (Some(stored), Some(hash)) => {
                began = true;
                if stored.device_id != device_id
                    || chain::link(prev.as_deref(), &stored.content()) != hash
                {
                    breaks.push(format!("{at}{}: {}", described(stored), MISMATCH));
                }
            }
        }
        prev = hash.map(str::to_string);
    })?;
    report.log_entries += n;
    report.unchained += unchained;
    report.devices += 1;
    Ok(())
}

/// What a break of a hash says.
const MISMATCH: &str = "its hash does not match its content and the hash of the entry \
     before it: this entry or the one before it was changed, or one between them removed";

/// A log row in a few words, for a break.
fn described(s: &Stored) -> String {
    let what = match s.kind {
        1 => "a sample".to_string(),
        2 => format!("key {}", s.key.as_deref().unwrap_or("?")),
        _ => "a refused frame".to_string(),
    };
    match s.seq {
        Some(seq) => format!(" ({what}, seq {seq})"),
        None => format!(" ({what})"),
    }
}

/// Checks job `job_id`'s sealed record, and what its close entries name.
async fn check_job(db: &Db, job_id: i64, state: &str, report: &mut Report) -> anyhow::Result<()> {
    report.jobs += 1;
    let row = db::jobs::get(&db.read, job_id).await?;
    let product = db::products::of_job(&db.read, job_id).await?.map(|p| p.id);
    let mut prev: Option<String> = None;
    let (mut expected, mut stays, mut last): (i64, u64, Option<SealEntry>) = (1, 0, None);
    let mut last_close: Option<Summary> = None;
    loop {
        let page = seals::page(&db.read, job_id, expected - 1, 5_000).await?;
        let Some(end) = page.last().map(|e| e.entry) else {
            break;
        };
        for e in page {
            report.sealed_entries += 1;
            let at = format!(
                "job {job_id}, sealed record version {}, entry {}",
                e.version, e.entry
            );
            if e.entry != expected {
                report.breaks.push(format!(
                    "{at}: entries {expected} to {} are missing",
                    e.entry - 1
                ));
            }
            let what = match &e.stay {
                Some(s) => format!(
                    " (stay {}: pass {}, cell {},{})",
                    stays + 1,
                    s.pass + 1,
                    s.m,
                    s.n
                ),
                None => " (its close)".to_string(),
            };
            if chain::link(prev.as_deref(), &e.content()) != e.hash {
                report.breaks.push(format!("{at}{what}: {MISMATCH}"));
            }
            match e.kind {
                SealKind::Stay => stays += 1,
                SealKind::Close => {
                    match e.summary.as_deref().map(serde_json::from_str::<Summary>) {
                        Some(Ok(summary)) => {
                            if summary.stays != stays {
                                report.breaks.push(format!(
                                    "{at}: the close counts {} stays, the version holds {stays}",
                                    summary.stays
                                ));
                            }
                            check_close(db, job_id, &at, &summary, report).await?;
                            last_close = Some(summary);
                        }
                        _ => report
                            .breaks
                            .push(format!("{at}: its close does not read as one")),
                    }
                    stays = 0;
                }
            }
            prev = Some(e.hash.clone());
            expected = e.entry + 1;
            last = Some(e);
        }
        expected = end + 1;
    }
    let at = format!("job {job_id}");
    match (&last, &row) {
        (None, _) if state == "finished" => report.breaks.push(format!(
            "{at}: it is finished but has no sealed record (the server seals one when a job \
             finishes, and at its start)"
        )),
        (Some(e), _) if e.kind == SealKind::Stay => report.breaks.push(format!(
            "{at}: its sealed record version {} has no close after entry {} (a server seals \
             the rest at its next start)",
            e.version, e.entry
        )),
        _ => {}
    }
    if let (Some(summary), Some(row)) = (&last_close, &row)
        && (summary.setup_sha256 != sha256_hex(&row.setup)
            || summary.calibration_id != row.calibration_id
            || summary.coefficient != row.coefficient
            || summary.field_id != row.field_id
            || summary.implement_id != row.implement_id
            || summary.device_id != row.device_id
            || summary.first_log_id != row.first_log_id
            || summary.last_log_id != row.last_log_id
            || summary.prescription_version_id != row.prescription_version_id
            || summary.product_id != product)
    {
        report.breaks.push(format!(
            "{at}: its row in jobs (setup, coefficients, field, implement, device, log range, \
             prescription or product) is not the one its latest sealed record names"
        ));
    }
    Ok(())
}

/// Checks what a close names that the database holds elsewhere: the prescription's
/// document and the log's hash where the job ended.
async fn check_close(
    db: &Db,
    job_id: i64,
    at: &str,
    summary: &Summary,
    report: &mut Report,
) -> anyhow::Result<()> {
    if summary.job_id != job_id {
        report
            .breaks
            .push(format!("{at}: its close names job {}", summary.job_id));
    }
    if let Some(version) = summary.prescription_version_id {
        let document = db::prescriptions::version(&db.read, version).await?;
        if document.map(|v| sha256_hex(&v.document)) != summary.prescription_sha256 {
            report.breaks.push(format!(
                "{at}: prescription version {version} is not the document the record was \
                 computed with (its rates or zones were changed)"
            ));
        }
    }
    if let Some(product) = summary.product_id {
        let row = db::products::get(&db.read, product).await?;
        if row.as_ref().map(crate::service::seal::product_sha256) != summary.product_sha256 {
            report.breaks.push(format!(
                "{at}: product {product}'s contents are not the ones the record's nutrients \
                 were computed with"
            ));
        }
    }
    if let Some(last) = summary.last_log_id {
        let hash = seals::log_hash_at(&db.read, summary.device_id, last).await?;
        if hash != summary.log_head {
            report.breaks.push(format!(
                "{at}: device {}'s log at entry {last} is not the one the record was computed \
                 from (its hash differs)",
                summary.device_id
            ));
        }
    }
    Ok(())
}
