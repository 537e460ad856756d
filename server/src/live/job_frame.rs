//! What a protocol-2 bridge is told of its job (docs/bridge-protocol.md, version 2):
//! the whole job as a [`JobFrame`] in binary frames, or that the job it holds is the
//! running one, or that there is none.
//!
//! The frame carries the inputs the running job was fed, read from the log by the same
//! [`replay::LogReader`] that fed them, with what the controller got for each, up to the
//! entry the live job has reached; the bridge feeds its own messages after that. It is
//! built on an office thread: a ten-hour job is 360,000 rows to read and a prescription
//! may be megabytes to write.

use super::replay::LogReader;
use super::{Attached, Hub, RunningHead};
use crate::db::Db;
use crate::db::jobs::JobRow;
use crate::db::log::LogDb;
use crate::error::{AppError, AppResult};
use crate::offload::Offload;
use axum::body::Bytes;
use std::collections::HashMap;
use wheelgrid_core::edge::{JOB_CHUNK_BYTES, JOB_FORMAT, JobFrame, Position};
use wheelgrid_core::job::recorded::{self, Recorded};
use wheelgrid_core::wire::{HeldJob, JobNotice};

/// What to send a bridge about its job.
#[derive(Debug, Clone)]
pub(crate) enum Offer {
    /// A notice: the job it holds is current, or it has none.
    Notice(JobNotice),
    /// The job, in binary frames, then the notice that names their length.
    Job {
        /// The binary frames.
        chunks: Vec<Bytes>,
        /// The notice after them.
        notice: JobNotice,
    },
}

impl Offer {
    /// The job this offer leaves the bridge holding.
    pub(crate) fn holds(&self) -> Option<HeldJob> {
        let notice = match self {
            Offer::Notice(n) | Offer::Job { notice: n, .. } => n,
        };
        Some(HeldJob {
            id: notice.job_id?,
            revision: notice.revision.clone()?,
        })
    }
}

/// What the job frames are built with.
#[derive(Debug, Clone)]
pub(crate) struct Framer {
    /// Where the running jobs are.
    pub hub: std::sync::Arc<Hub>,
    /// The log they are read from.
    pub db: Db,
    /// The office threads that read it.
    pub offload: Offload,
}

/// What to tell a device's bridge, which says it holds `holds`.
pub(crate) async fn offer(
    framer: &Framer,
    device_id: i64,
    holds: Option<&HeldJob>,
) -> AppResult<Offer> {
    let none = |reason: String| {
        Offer::Notice(JobNotice {
            job_id: None,
            revision: None,
            bytes: None,
            reason: Some(reason),
        })
    };
    let Some(Attached::Job(job_id)) = framer.hub.attached(device_id) else {
        let reason = match holds {
            Some(held) => format!(
                "job {} is not running any more: it was finished or detached in the office",
                held.id
            ),
            None => "no job is running on this device".to_string(),
        };
        return Ok(none(reason));
    };
    let Some(RunningHead {
        row,
        revision,
        last_id,
        prescription,
        max_rate,
    }) = framer.hub.running_head(job_id)
    else {
        return Ok(none(format!(
            "job {job_id} is served by another server; reconnect"
        )));
    };
    if holds.is_some_and(|h| h.id == job_id && h.revision == revision) {
        return Ok(Offer::Notice(JobNotice {
            job_id: Some(job_id),
            revision: Some(revision),
            bytes: None,
            reason: None,
        }));
    }
    let setup = row.setup()?;
    let db = framer.db.clone();
    let bytes = framer
        .offload
        .run(move || {
            let db = db.log_reader(Some(crate::offload::BUDGET))?;
            let inputs = inputs_of(&db, &row, &revision, last_id)?;
            let frame = JobFrame {
                format: JOB_FORMAT,
                job_id: row.id,
                revision,
                name: row.name.clone(),
                setup,
                prescription: prescription.to_stored(),
                max_rate,
                inputs: recorded::encode(&inputs.recorded),
                after: inputs.after,
                epoch: inputs.epoch,
            };
            AppResult::Ok((frame.revision.clone(), frame.encode()))
        })
        .await??;
    let (revision, bytes) = bytes;
    let notice = JobNotice {
        job_id: Some(job_id),
        revision: Some(revision),
        bytes: Some(bytes.len() as u64),
        reason: None,
    };
    let bytes = Bytes::from(bytes);
    let chunks = (0..bytes.len())
        .step_by(JOB_CHUNK_BYTES)
        .map(|at| bytes.slice(at..(at + JOB_CHUNK_BYTES).min(bytes.len())))
        .collect();
    Ok(Offer::Job { chunks, notice })
}

/// A running job's inputs as the log holds them, up to `last_id`.
struct Inputs {
    recorded: Vec<Recorded>,
    after: Option<Position>,
    epoch: Option<String>,
}

/// Reads a job's inputs from the log as the live job was fed them: the same reader,
/// the same controls.
fn inputs_of(db: &LogDb, row: &JobRow, revision: &str, last_id: i64) -> AppResult<Inputs> {
    let boots: HashMap<i64, String> = db
        .boots(row.device_id)?
        .into_iter()
        .map(|b| (b.id, b.name))
        .collect();
    let implement = row.setup()?.implement;
    let implement = wheelgrid_core::odometry::Implement::new(&implement)
        .map_err(|e| AppError::Internal(anyhow::anyhow!("job implement: {e}")))?;
    let mut reader = LogReader::for_job(row.id, revision.to_string());
    reader.learn_all(&db.boots(row.device_id)?, &implement);
    let mut recorded = Vec::new();
    let mut last: Option<(i64, u64)> = None;
    db.scan(row.device_id, row.first_log_id, Some(last_id), |entry| {
        reader.read(entry, |input, control| {
            recorded.push(Recorded {
                input,
                control: control.clone(),
            });
        });
        if let (Some(seq), Some(boot)) = (entry.seq, entry.boot_id) {
            last = Some((boot, seq));
        }
    })?;
    let last = match last {
        Some(last) => Some(last),
        None => crate::db::log::last_message_before(db, row.device_id, row.first_log_id)?,
    };
    let name = |boot: i64| boots.get(&boot).cloned().unwrap_or_default();
    Ok(Inputs {
        recorded,
        after: last.map(|(boot, seq)| Position {
            boot: name(boot),
            seq,
        }),
        epoch: reader.epoch().map(name),
    })
}
