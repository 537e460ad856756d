//! The log writer: the one task that stores device messages and changes what is live.
//!
//! Messages from every connection queue here. The engine takes everything waiting (up to
//! [`MAX_BATCH`]), stores it in one transaction — one fsync for the lot, so a busy
//! server commits more per second, not fewer — and then, in commit order, feeds each new
//! entry to the job or run its device drives. Only then does it answer the connections,
//! which ack. Attaching, finishing and recomputing are queued here too, between batches,
//! so the live state is at every moment the log replayed in order.

use super::replay::{self, JobSetup, LogReader};
use super::{Attached, FinishedJob, Hub, LiveCalibration, LiveJob, Outbound, apply};
use crate::db::{self, jobs::JobRow, jobs::NewJob, log::NewEntry};
use crate::error::{AppError, AppResult};
use std::sync::Arc;
use tokio::sync::{mpsc, oneshot, watch};
use wheelgrid_core::calibration_live::LiveRun;
use wheelgrid_core::units::Key;
use wheelgrid_core::wire::ServerMessage;

/// How many requests may wait for the engine.
pub const QUEUE: usize = 8192;
/// The most messages stored in one transaction.
pub const MAX_BATCH: usize = 1024;

/// What a connection learns about one message it queued.
#[derive(Debug, Clone)]
pub struct Stored {
    /// False when the message's seq was already stored (a resend): it is acked again.
    pub new: bool,
    /// What to send the bridge because of it (commands, implausible-count errors).
    pub out: Vec<ServerMessage>,
}

/// A request to the engine.
#[derive(Debug)]
pub enum Request {
    /// Store one bridge message and feed it on.
    Log {
        /// The entry.
        entry: NewEntry,
        /// Whether it arrived in time to command the controller (not from a backlog).
        fresh: bool,
        /// The answer, after the commit.
        reply: oneshot::Sender<AppResult<Stored>>,
    },
    /// A key pressed from the office or a page for a running job.
    OfficeKey {
        /// The job.
        job_id: i64,
        /// The key.
        key: Key,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Start a job on its device.
    StartJob {
        /// The job to store.
        job: NewJob,
        /// Its setup.
        setup: JobSetup,
        /// The answer: the stored job.
        reply: oneshot::Sender<AppResult<JobRow>>,
    },
    /// Finish a running job and detach its device.
    FinishJob {
        /// The job.
        job_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Recompute a job from its log with other corrections.
    Recompute {
        /// The job.
        job_id: i64,
        /// The new setup.
        setup: JobSetup,
        /// The calibration the corrections came from.
        calibration_id: Option<i64>,
        /// The coefficient given instead.
        coefficient: Option<f64>,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Start recording a calibration run live from a device.
    AttachCalibration {
        /// The calibration.
        calibration_id: i64,
        /// The device.
        device_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Stop recording and store the run.
    DetachCalibration {
        /// The calibration.
        calibration_id: i64,
        /// The answer.
        reply: oneshot::Sender<AppResult<()>>,
    },
    /// Answer everything queued before this, then stop (graceful shutdown).
    Stop {
        /// Answered once the engine has stopped taking requests.
        reply: oneshot::Sender<AppResult<()>>,
    },
}

/// Runs until every sender is gone, then answers what is queued and ends.
pub async fn run(hub: Arc<Hub>, mut rx: mpsc::Receiver<Request>) {
    let mut pending: Option<Request> = None;
    loop {
        let first = match pending.take() {
            Some(r) => r,
            None => match rx.recv().await {
                Some(r) => r,
                None => break,
            },
        };
        if let Request::Stop { reply } = first {
            let _ = reply.send(Ok(()));
            break;
        }
        let Request::Log { .. } = first else {
            control(&hub, first).await;
            continue;
        };
        let mut batch = vec![first];
        while batch.len() < MAX_BATCH {
            match rx.try_recv() {
                Ok(r @ Request::Log { .. }) => batch.push(r),
                Ok(other) => {
                    pending = Some(other);
                    break;
                }
                Err(_) => break,
            }
        }
        store(&hub, batch).await;
    }
    tracing::info!("log writer stopped");
}

async fn store(hub: &Hub, batch: Vec<Request>) {
    let entries: Vec<NewEntry> = batch
        .iter()
        .filter_map(|r| match r {
            Request::Log { entry, .. } => Some(entry.clone()),
            _ => None,
        })
        .collect();
    match db::log::insert_batch(&hub.db.write, &entries).await {
        Ok(stored) => {
            let mut answers = Vec::with_capacity(stored.len());
            {
                let mut state = hub.lock();
                for (request, row) in batch.iter().zip(&stored) {
                    let fresh = matches!(request, Request::Log { fresh: true, .. });
                    answers.push(match row {
                        Some(entry) => Stored {
                            new: true,
                            out: apply(&mut state, entry, fresh),
                        },
                        None => Stored {
                            new: false,
                            out: Vec::new(),
                        },
                    });
                }
            }
            for (request, answer) in batch.into_iter().zip(answers) {
                if let Request::Log { reply, .. } = request {
                    let _ = reply.send(Ok(answer));
                }
            }
        }
        Err(e) => {
            tracing::error!(error = %e, entries = entries.len(), "storing log entries failed");
            for request in batch {
                if let Request::Log { reply, .. } = request {
                    let _ = reply.send(Err(AppError::Internal(anyhow::anyhow!(
                        "storing the message failed"
                    ))));
                }
            }
        }
    }
}

async fn control(hub: &Hub, request: Request) {
    match request {
        Request::Log { .. } | Request::Stop { .. } => {}
        Request::OfficeKey { job_id, key, reply } => {
            let _ = reply.send(office_key(hub, job_id, key).await);
        }
        Request::StartJob { job, setup, reply } => {
            let _ = reply.send(start_job(hub, job, setup).await);
        }
        Request::FinishJob { job_id, reply } => {
            let _ = reply.send(finish_job(hub, job_id).await);
        }
        Request::Recompute {
            job_id,
            setup,
            calibration_id,
            coefficient,
            reply,
        } => {
            let _ = reply.send(recompute(hub, job_id, setup, calibration_id, coefficient).await);
        }
        Request::AttachCalibration {
            calibration_id,
            device_id,
            reply,
        } => {
            let _ = reply.send(attach_calibration(hub, calibration_id, device_id).await);
        }
        Request::DetachCalibration {
            calibration_id,
            reply,
        } => {
            let _ = reply.send(detach_calibration(hub, calibration_id).await);
        }
    }
}

fn busy(hub: &Hub, device_id: i64) -> AppResult<()> {
    match hub.lock().attached.get(&device_id) {
        Some(Attached::Job(id)) => Err(AppError::Conflict(format!(
            "device {device_id} is driving job {id}; finish it first"
        ))),
        Some(Attached::Calibration(id)) => Err(AppError::Conflict(format!(
            "device {device_id} is recording calibration {id}; detach it first"
        ))),
        None => Ok(()),
    }
}

async fn start_job(hub: &Hub, mut job: NewJob, setup: JobSetup) -> AppResult<JobRow> {
    busy(hub, job.device_id)?;
    let config = setup.config()?;
    job.first_log_id = db::log::attach_point(&hub.db.write, job.device_id).await?;
    let row = db::jobs::insert(&hub.db.write, &job).await?;
    let entries = db::log::range(&hub.db.write, row.device_id, row.first_log_id, None).await?;
    let (core_job, reader) = replay::replay(config, &entries);
    let last_seq = entries.iter().rev().find_map(|e| e.seq).unwrap_or(0) as u64;
    let mut state = hub.lock();
    state.attached.insert(row.device_id, Attached::Job(row.id));
    state.jobs.insert(
        row.id,
        LiveJob {
            row: row.clone(),
            setup,
            job: core_job,
            reader,
            last_command: None,
            last_command_at: None,
            last_seq,
            feed: watch::channel(0).0,
        },
    );
    Ok(row)
}

async fn office_key(hub: &Hub, job_id: i64, key: Key) -> AppResult<()> {
    let device_id = match hub.lock().jobs.get(&job_id) {
        Some(live) => live.row.device_id,
        None => return Err(AppError::Conflict(format!("job {job_id} is not running"))),
    };
    let (boot, t_ms) = db::log::latest_bridge_clock(&hub.db.write, device_id)
        .await?
        .unwrap_or_default();
    let entry = NewEntry {
        device_id,
        boot,
        seq: None,
        t_ms,
        kind: "key",
        body: key.as_str().to_string(),
    };
    let stored = db::log::insert_batch(&hub.db.write, &[entry]).await?;
    let mut state = hub.lock();
    let out = stored
        .first()
        .and_then(Option::as_ref)
        .map(|e| apply(&mut state, e, true))
        .unwrap_or_default();
    if let Some(conn) = state.connections.get(&device_id) {
        for message in out {
            let _ = conn.outbound.try_send(Outbound::Message(message));
        }
    }
    Ok(())
}

async fn finish_job(hub: &Hub, job_id: i64) -> AppResult<()> {
    let device_id = match hub.lock().jobs.get(&job_id) {
        Some(live) => live.row.device_id,
        None => return Err(AppError::Conflict(format!("job {job_id} is not running"))),
    };
    let last = db::log::last_id(&hub.db.write, device_id).await?;
    db::jobs::finish(&hub.db.write, job_id, last).await?;
    let row = db::jobs::get(&hub.db.write, job_id)
        .await?
        .ok_or_else(|| AppError::not_found("job", job_id))?;
    let mut state = hub.lock();
    if let Some(mut live) = state.jobs.remove(&job_id) {
        live.job.finish();
        let done = FinishedJob {
            row,
            setup: live.setup,
            state: live.job.state(),
            stays: live.job.stays().to_vec(),
        };
        state.finished.insert(job_id, Arc::new(done));
        live.feed.send_modify(|v| *v += 1);
    }
    state.attached.remove(&device_id);
    // Tell the controller to stop: nothing is attached any more.
    if let Some(conn) = state.connections.get(&device_id) {
        let stop = wheelgrid_core::wire::Command {
            seq: 0,
            job_id,
            applying: false,
            m: None,
            n: None,
            rate: 0.0,
            unit: String::new(),
            speed_m_s: 0.0,
            flow_kg_min: 0.0,
        };
        let _ = conn
            .outbound
            .try_send(Outbound::Message(ServerMessage::Command(stop)));
    }
    Ok(())
}

async fn recompute(
    hub: &Hub,
    job_id: i64,
    setup: JobSetup,
    calibration_id: Option<i64>,
    coefficient: Option<f64>,
) -> AppResult<()> {
    let row = db::jobs::get(&hub.db.write, job_id)
        .await?
        .ok_or_else(|| AppError::not_found("job", job_id))?;
    let config = setup.config()?;
    let text = serde_json::to_string(&setup).map_err(anyhow::Error::from)?;
    db::jobs::set_setup(&hub.db.write, job_id, &text, calibration_id, coefficient).await?;
    let row = JobRow {
        setup: text,
        calibration_id,
        coefficient,
        ..row
    };
    let entries = db::log::range(
        &hub.db.write,
        row.device_id,
        row.first_log_id,
        row.last_log_id,
    )
    .await?;
    let (job, reader) = replay::replay(config, &entries);
    let mut state = hub.lock();
    state.finished.remove(&job_id);
    if let Some(live) = state.jobs.get_mut(&job_id) {
        live.job = job;
        live.reader = reader;
        live.setup = setup;
        live.row = row;
        live.feed.send_modify(|v| *v += 1);
    }
    Ok(())
}

async fn attach_calibration(hub: &Hub, calibration_id: i64, device_id: i64) -> AppResult<()> {
    busy(hub, device_id)?;
    if hub.lock().calibrations.contains_key(&calibration_id) {
        return Err(AppError::Conflict(format!(
            "calibration {calibration_id} is already recording; detach it first"
        )));
    }
    let implement = hub.calibration_implement(calibration_id).await?;
    let first = db::log::attach_point(&hub.db.write, device_id).await?;
    db::calibrations::start_live(&hub.db.write, calibration_id, device_id, first).await?;
    let entries = db::log::range(&hub.db.write, device_id, first, None).await?;
    let mut run = LiveRun::new(implement.clone());
    let mut reader = LogReader::new();
    for entry in &entries {
        for input in reader.inputs(entry, &implement) {
            run.feed(input);
        }
    }
    let mut state = hub.lock();
    state
        .attached
        .insert(device_id, Attached::Calibration(calibration_id));
    state.calibrations.insert(
        calibration_id,
        LiveCalibration {
            calibration_id,
            device_id,
            implement,
            run,
            reader,
            feed: watch::channel(0).0,
        },
    );
    Ok(())
}

async fn detach_calibration(hub: &Hub, calibration_id: i64) -> AppResult<()> {
    let run = match hub.lock().calibrations.get(&calibration_id) {
        Some(live) => live.run.run(),
        None => {
            return Err(AppError::Conflict(format!(
                "calibration {calibration_id} is not recording"
            )));
        }
    };
    let readings = if run.readings.is_empty() {
        None
    } else {
        Some(serde_json::to_string(&run).map_err(anyhow::Error::from)?)
    };
    db::calibrations::finish_live(&hub.db.write, calibration_id, readings.as_deref()).await?;
    let mut state = hub.lock();
    if let Some(live) = state.calibrations.remove(&calibration_id) {
        state.attached.remove(&live.device_id);
        live.feed.send_modify(|v| *v += 1);
    }
    Ok(())
}
