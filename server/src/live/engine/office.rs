//! What the office asks of live jobs and runs: starting a job, a key pressed from the
//! office or a cab page, finishing, recomputing, recording a calibration run, revoking a
//! device. Each is a request queued between batches, so it lands at one place in the log.

use super::Engine;
use super::batch::Touched;
use super::commands::Occasion;
use crate::db;
use crate::db::jobs::{JobRow, NewJob};
use crate::db::log::{Entry, Kind, NewEntry, SLOTS};
use crate::error::{AppError, AppResult};
use crate::live::replay::{self, JobSetup};
use crate::live::{FinishedJob, Inbox, Press, lock};
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::oneshot;
use wheelgrid_core::job::JobConfig;
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::units::Key;
use wheelgrid_core::wire::{Close, PROTOCOL_EDGE, PressRequest};

impl Engine {
    /// Stores a new running job and starts feeding it from its device's next message.
    pub(super) fn start_job(
        &mut self,
        now: Instant,
        mut job: NewJob,
        setup: JobSetup,
        config: JobConfig,
    ) -> AppResult<JobRow> {
        self.leased(job.device_id)?;
        self.busy(job.device_id)?;
        if self.revoked.contains(&job.device_id) {
            return Err(AppError::conflict_field(
                "device_id",
                format!("device {} is revoked", job.device_id),
            ));
        }
        job.first_log_id = self.db.attach_point(job.device_id)?;
        let row = db::jobs::insert(&self.db, &job)?;
        let replayed = replay::replay(&self.db, config, &row, None)?;
        self.install_job(row.clone(), setup, replayed);
        self.command(now, row.id, true);
        Ok(row)
    }

    /// A key pressed from the office or a cab page. For a protocol-2 bridge it is sent
    /// to the bridge, which enters it into its stream; the press is answered once that
    /// message is stored (and fed here). Otherwise it goes into the log now, at the moment
    /// it was pressed, and is answered at once. Either way a press is placed where the
    /// implement was when it was pressed, however late it comes.
    pub(super) fn office_key(
        &mut self,
        now: Instant,
        job_id: i64,
        key: Key,
        press_id: Option<String>,
        pressed_at_ms: Option<i64>,
        reply: oneshot::Sender<AppResult<Press>>,
    ) {
        let Some(job) = self.jobs.get(&job_id) else {
            let _ = reply.send(Err(AppError::Conflict(format!(
                "job {job_id} is not running"
            ))));
            return;
        };
        let device_id = {
            let live = lock(job);
            if let Some(id) = &press_id
                && live.press_ids.contains(id)
            {
                let _ = reply.send(Ok(Press::repeat(id.clone(), key)));
                return;
            }
            live.row.device_id
        };
        if self.storage_full {
            let _ = reply.send(Err(AppError::Busy(
                "the server's disk is below its free-space floor; nothing can be stored".into(),
            )));
            return;
        }
        let t_ms = match self.press_clock(device_id, pressed_at_ms) {
            Ok(t) => t,
            Err(e) => {
                let _ = reply.send(Err(e));
                return;
            }
        };
        let device = self.devices.get(&device_id);
        if device.is_some_and(|d| d.protocol == PROTOCOL_EDGE) {
            let Some(link) = device.and_then(|d| d.link.clone()) else {
                let _ = reply.send(Err(AppError::Busy(
                    "the bridge is not connected: the press waits until it is (the bridge's own keys work meanwhile)".into(),
                )));
                return;
            };
            let id = press_id.unwrap_or_else(|| format!("office-{}", rand_id()));
            let press = PressRequest {
                press: id.clone(),
                key,
                t_ms: t_ms.1,
            };
            link.deliver(|inbox| inbox.presses.push(press));
            self.waiting.entry(id).or_default().push(reply);
            return;
        }
        let _ = reply.send(self.office_entry(now, device_id, key, press_id, t_ms));
    }

    /// A key stored as an office entry of the device's log (a protocol-1 bridge, or none
    /// connected), fed to the job at once.
    fn office_entry(
        &mut self,
        now: Instant,
        device_id: i64,
        key: Key,
        press_id: Option<String>,
        (boot_id, t_ms): (Option<i64>, u64),
    ) -> AppResult<Press> {
        let entry = NewEntry {
            device_id,
            boot_id,
            seq: None,
            t_ms,
            kind: Kind::Key,
            key: Some(key),
            counts: [None; SLOTS],
            note: press_id.clone(),
            controller: None,
        };
        let ids = self.db.append(std::slice::from_ref(&entry), &[])?;
        let stored = Entry::stored(ids[0], &entry);
        let mut touched = Touched::default();
        let mut errors = Vec::new();
        // An office key has no seq, so it carries no boot: it must not start an epoch.
        let stored = Entry {
            boot_id: None,
            ..stored
        };
        let press = self.apply(&stored, device_id, true, &mut touched, &mut errors);
        self.commands(now, &touched);
        press.ok_or_else(|| AppError::Conflict("the device's job is not running here".into()))
    }

    /// Where a key pressed at `pressed_at_ms` (the server's clock) falls in the device's
    /// stream: its latest boot, and that boot's clock then (as best the offset between
    /// the clocks is known; no later than its latest message, no earlier than its start).
    /// Without a time, the latest message's.
    fn press_clock(
        &self,
        device_id: i64,
        pressed_at_ms: Option<i64>,
    ) -> AppResult<(Option<i64>, u64)> {
        let clock = match self.devices.get(&device_id).and_then(|d| d.clock) {
            Some(clock) => Some(clock),
            None => self
                .db
                .latest_clock(device_id)?
                .map(|(boot, t_ms)| (Some(boot), t_ms)),
        };
        let (boot_id, latest) = clock.unwrap_or((None, 0));
        let Some(at) = pressed_at_ms else {
            return Ok((boot_id, latest));
        };
        let link_offset = self
            .devices
            .get(&device_id)
            .and_then(|d| d.link.as_ref())
            .and_then(|l| l.clock_offset_ms());
        let offset = link_offset.or_else(|| {
            boot_id
                .and_then(|b| self.boots.get(&b))
                .and_then(|b| b.min_offset_ms)
        });
        let Some(offset) = offset else {
            return Ok((boot_id, latest));
        };
        let bridge_ms = (at - self.hub.epoch_wall_ms()) - offset;
        Ok((boot_id, bridge_ms.clamp(0, latest as i64) as u64))
    }

    /// Finishes a running job: it is stored as finished, its device drives nothing, and
    /// its controller is told to stop (a protocol-2 bridge hears that its job ended, and
    /// stops itself).
    pub(super) fn finish_job(&mut self, now: Instant, job_id: i64) -> AppResult<()> {
        let Some(job) = self.jobs.get(&job_id).cloned() else {
            return Err(AppError::Conflict(format!("job {job_id} is not running")));
        };
        let device_id = lock(&job).row.device_id;
        let last = self.db.last_id(device_id)?;
        db::jobs::finish(&self.db, job_id, last)?;
        let row = db::jobs::get_now(&self.db, job_id)?
            .ok_or_else(|| AppError::not_found("job", job_id))?;
        self.jobs.remove(&job_id);
        self.hub.publish_job(job_id, None);
        self.attach(device_id, None, None);
        let mut live = lock(&job);
        live.job.finish();
        let done = FinishedJob {
            row,
            setup: live.setup.clone(),
            state: live.job.state(),
            stays: live.job.stays().to_vec(),
        };
        self.hub.keep_finished(job_id, Some(Arc::new(done)));
        live.feed.send_modify(|v| *v += 1);
        self.job_changed(device_id);
        self.send_command(now, job_id, &mut live, Occasion::Stop);
        Ok(())
    }

    /// Makes a job computed with another setup: a running one takes the replay done
    /// off this thread, fed what the log gained since.
    pub(super) fn recompute(
        &mut self,
        now: Instant,
        job_id: i64,
        setup: JobSetup,
        replayed: Option<Box<replay::Replayed>>,
        calibration_id: Option<i64>,
        coefficient: Option<f64>,
    ) -> AppResult<()> {
        let text = serde_json::to_string(&setup).map_err(anyhow::Error::from)?;
        db::jobs::set_setup(&self.db, job_id, &text, calibration_id, coefficient)?;
        let row = db::jobs::get_now(&self.db, job_id)?
            .ok_or_else(|| AppError::not_found("job", job_id))?;
        self.hub.keep_finished(job_id, None);
        let (Some(job), Some(mut replayed)) = (self.jobs.get(&job_id).cloned(), replayed) else {
            return Ok(());
        };
        // The replay stopped somewhere; what the log gained since is fed here.
        replayed.feed(&self.db, row.device_id, None)?;
        let mut live = lock(&job);
        live.revision = row.revision(replayed.job.config().max_rate);
        live.job = replayed.job;
        live.reader = replayed.reader;
        live.last_seq = replayed.last_seq;
        live.last_id = replayed.last_id;
        live.press_ids = replayed.press_ids.into_iter().collect();
        live.setup = setup;
        let device_id = row.device_id;
        live.row = row;
        live.feed.send_modify(|v| *v += 1);
        drop(live);
        self.command(now, job_id, true);
        self.job_changed(device_id);
        Ok(())
    }

    /// Starts recording a calibration run live from a device.
    pub(super) fn attach_calibration(
        &mut self,
        calibration_id: i64,
        device_id: i64,
        implement: Implement,
    ) -> AppResult<()> {
        self.leased(device_id)?;
        self.busy(device_id)?;
        if self.calibrations.contains_key(&calibration_id) {
            return Err(AppError::Conflict(format!(
                "calibration {calibration_id} is already recording; detach it first"
            )));
        }
        let first = self.db.attach_point(device_id)?;
        db::calibrations::start_live(&self.db, calibration_id, device_id, first)?;
        self.install_calibration(calibration_id, device_id, implement, first)?;
        Ok(())
    }

    /// Stops recording a calibration run and stores it.
    pub(super) fn detach_calibration(&mut self, calibration_id: i64) -> AppResult<()> {
        let Some(live) = self.calibrations.get(&calibration_id).cloned() else {
            return Err(AppError::Conflict(format!(
                "calibration {calibration_id} is not recording"
            )));
        };
        let (run, device_id) = {
            let live = lock(&live);
            (live.run.run(), live.device_id)
        };
        let readings = if run.readings.is_empty() {
            None
        } else {
            Some(serde_json::to_string(&run).map_err(anyhow::Error::from)?)
        };
        db::calibrations::finish_live(&mut self.db, calibration_id, readings.as_deref())?;
        self.calibrations.remove(&calibration_id);
        self.hub.publish_calibration(calibration_id, None);
        self.attach(device_id, None, None);
        Ok(())
    }

    /// Revokes a device: from this request on nothing of its is stored, and its
    /// connection is closed. Answers whether it existed.
    pub(super) fn revoke(&mut self, device_id: i64) -> AppResult<bool> {
        let existed = db::devices::exists(&self.db, device_id)?;
        if !existed {
            return Ok(false);
        }
        // Marked first, then written: from this request on, nothing of the device's is
        // stored, whatever its connection is doing.
        self.revoked.insert(device_id);
        self.hub.revoke(device_id);
        if let Some(link) = self.devices.get_mut(&device_id).and_then(|d| d.link.take()) {
            link.deliver(|inbox: &mut Inbox| inbox.close = Some(Close::Revoked));
        }
        db::devices::revoke(&self.db, device_id)?;
        Ok(true)
    }
}

/// A random id for a press made without one.
fn rand_id() -> String {
    use rand::RngCore as _;
    let mut bytes = [0u8; 8];
    rand::rng().fill_bytes(&mut bytes);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
