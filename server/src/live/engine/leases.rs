//! Leases: on a database several servers share (docs/deploy.md), each server serves the
//! devices it leases, takes a device up when it gets its lease and gives it up to
//! another server. On SQLite this server serves every device. Which devices it serves is
//! kept once, in the hub's [`crate::live::Served`], which only this writer changes.

use super::Engine;
use crate::db::{self, jobs::JobRow};
use crate::error::{AppError, AppResult};
use crate::live::replay::{self, JobSetup};
use crate::live::{Attached, Served, lock};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::wire::Close;

impl Engine {
    /// Whether this server serves a device: every one on SQLite, the leased ones on a
    /// database several servers share.
    pub(super) fn serves(&self, device_id: i64) -> bool {
        self.hub.served().serves(device_id)
    }

    /// Takes a device's lease; answers whether this server holds it now.
    pub(super) fn lease(&mut self, device_id: i64) -> AppResult<bool> {
        if self.serves(device_id) {
            return Ok(true);
        }
        let taken = db::fleet::try_lease(&self.db, device_id)?;
        if taken {
            // Another server may have stored the device's messages while this one did not
            // hold it: its chunk being written here no longer follows the rows.
            self.db.forget_device(device_id);
        }
        self.hub.served().set_leased(device_id, taken);
        Ok(taken)
    }

    /// Takes up a device whose lease this server just took: its job and run, replayed.
    pub(super) fn adopt(
        &mut self,
        device_id: i64,
        jobs: Vec<(JobRow, JobSetup, Box<replay::Replayed>)>,
        runs: Vec<(db::calibrations::LiveRow, Implement)>,
    ) -> AppResult<()> {
        if !self.serves(device_id) {
            return Err(AppError::Busy(format!(
                "device {device_id} is served by another server; try again"
            )));
        }
        for (row, setup, mut replayed) in jobs {
            // The replay stopped somewhere; what the log gained since is fed here.
            replayed.feed(&self.db, device_id, None)?;
            self.install_job(row, setup, *replayed);
        }
        for (live, implement) in runs {
            self.install_calibration(live.calibration_id, device_id, implement, live.first_log_id)?;
        }
        Ok(())
    }

    /// Gives a device up to another server: its connection closed, its boots' last seqs
    /// kept, its job and run forgotten, its lease ended.
    pub(super) fn release(&mut self, device_id: i64) -> AppResult<()> {
        if !matches!(self.hub.served(), Served::Leased(_)) || !self.serves(device_id) {
            return Ok(());
        }
        if let Some(link) = self.devices.get(&device_id).and_then(|d| d.link.clone()) {
            link.deliver(|inbox| inbox.close = Some(Close::Replaced));
        }
        for (&boot_id, boot) in &self.boots {
            if boot.device_id == device_id
                && let Err(e) = self.db.close_boot(boot_id, boot.last_seq)
            {
                tracing::warn!(error = %e, "keeping a boot's last seq");
            }
        }
        self.boots.retain(|_, b| b.device_id != device_id);
        let jobs: Vec<i64> = self
            .jobs
            .iter()
            .filter(|(_, j)| lock(j).row.device_id == device_id)
            .map(|(id, _)| *id)
            .collect();
        for job_id in jobs {
            if let Some(job) = self.jobs.remove(&job_id) {
                self.hub.publish_job(job_id, None);
                lock(&job).feed.send_modify(|v| *v += 1);
            }
        }
        let runs: Vec<i64> = self
            .calibrations
            .iter()
            .filter(|(_, r)| lock(r).device_id == device_id)
            .map(|(id, _)| *id)
            .collect();
        for calibration_id in runs {
            self.calibrations.remove(&calibration_id);
            self.hub.publish_calibration(calibration_id, None);
        }
        self.devices.remove(&device_id);
        self.hub.publish_attached(device_id, None, None);
        self.hub.served().set_leased(device_id, false);
        db::fleet::end_lease(&self.db, device_id)?;
        self.db.forget_device(device_id);
        Ok(())
    }

    /// Refuses a device another server serves.
    pub(super) fn leased(&self, device_id: i64) -> AppResult<()> {
        match self.serves(device_id) {
            true => Ok(()),
            false => Err(AppError::Busy(format!(
                "device {device_id} is served by another server; try again"
            ))),
        }
    }

    /// Refuses a device that already drives a job or a run.
    pub(super) fn busy(&self, device_id: i64) -> AppResult<()> {
        match self.devices.get(&device_id).and_then(|d| d.attached) {
            Some(Attached::Job(id)) => Err(AppError::Conflict(format!(
                "device {device_id} is driving job {id}; finish it first (its Finish button on the Jobs page, or POST /api/v1/jobs/{id}/finish)"
            ))),
            Some(Attached::Calibration(id)) => Err(AppError::Conflict(format!(
                "device {device_id} is recording calibration {id}; detach it first"
            ))),
            None => Ok(()),
        }
    }
}
