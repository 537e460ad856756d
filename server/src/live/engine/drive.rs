//! Driving jobs and runs: each stored entry fed to whatever its device drives, a job or
//! a calibration run installed on its device, and the boots connections open and leave.

use super::batch::Touched;
use super::{Engine, LiveBoot, Throttle};
use crate::db;
use crate::db::jobs::JobRow;
use crate::db::log::{BootError, Entry, SLOTS};
use crate::live::replay::{self, JobSetup};
use crate::live::session::{BootLeft, BootOpened, BootRefused};
use crate::live::{Attached, Link, LiveCalibration, LiveJob, Press, lock};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio::sync::watch;
use wheelgrid_core::job::{Event, Input, Warning};
use wheelgrid_core::odometry::Implement;
use wheelgrid_core::wire::{ErrorCode, FrameError, PROTOCOL_EDGE, ServerMessage};

impl Engine {
    /// Feeds one stored entry to whatever its device drives; answers what became of a
    /// key, when it was one a job took (and answers the pages waiting for it).
    pub(super) fn apply(
        &mut self,
        entry: &Entry,
        device_id: i64,
        fresh: bool,
        touched: &mut Touched,
        errors: &mut Vec<ServerMessage>,
    ) -> Option<Press> {
        let device = self.devices.entry(device_id).or_default();
        // The bridge's clock now: its newest message's, never a key's that was pressed
        // earlier and entered late.
        if entry.seq.is_some() {
            device.clock = match device.clock {
                Some((boot, t)) if boot == entry.boot_id => Some((boot, t.max(entry.t_ms))),
                _ => Some((entry.boot_id, entry.t_ms)),
            };
        }
        match device.attached {
            Some(Attached::Job(job_id)) => {
                let job = self.jobs.get(&job_id)?;
                let mut live = lock(job);
                let live = &mut *live;
                if let Some(boot) = entry.boot_id
                    && !live.reader.knows(boot)
                    && let Some(b) = self.boots.get(&boot)
                {
                    let implement = live.job.config().implement.clone();
                    live.reader.learn(boot, &b.sensors, &implement);
                }
                let (job_state, reader) = (&mut live.job, &mut live.reader);
                let mut press = None;
                reader.read(entry, |input, control| {
                    let events = job_state.feed_with(input, control);
                    if let Input::Key(k) = input {
                        press = Some(Press::of(entry.press_id.clone(), k.key, &events));
                    }
                    for event in events {
                        if let Event::Warned(Warning::ImplausibleCount {
                            sensor,
                            seq,
                            speed_m_s,
                            pulses_per_s,
                        }) = event
                            && errors.len() < 64
                        {
                            let implied = match pulses_per_s {
                                Some(per_s) => format!("{per_s:.0} pulses a second"),
                                None => format!("{speed_m_s:.0} m/s"),
                            };
                            errors.push(ServerMessage::Error(FrameError::new(
                                Some(seq),
                                ErrorCode::ImplausibleCount,
                                format!("{sensor}: the count implies {implied}; that reading was rejected"),
                            )));
                        }
                    }
                });
                if let Some(seq) = entry.seq {
                    live.last_seq = seq;
                }
                if let Some(id) = &entry.press_id {
                    live.press_ids.insert(id.clone());
                }
                live.last_id = entry.id;
                touched.touch(job_id, fresh);
                if let Some(press) = &press
                    && let Some(id) = &press.id
                    && let Some(waiting) = self.waiting.remove(id)
                {
                    for reply in waiting {
                        let _ = reply.send(Ok(press.clone()));
                    }
                }
                press
            }
            Some(Attached::Calibration(calibration_id)) => {
                let run = self.calibrations.get(&calibration_id)?;
                let mut live = lock(run);
                let live = &mut *live;
                if let Some(boot) = entry.boot_id
                    && !live.reader.knows(boot)
                    && let Some(b) = self.boots.get(&boot)
                {
                    live.reader.learn(boot, &b.sensors, &live.implement);
                }
                let (run, reader) = (&mut live.run, &mut live.reader);
                reader.read(entry, |input, _| {
                    run.feed(input);
                });
                None
            }
            None => None,
        }
    }

    /// Opens (or takes up again) the boot a connection's hello names, at `now`; the
    /// connection becomes the device's.
    pub(super) fn open_boot(
        &mut self,
        now: Instant,
        link: Arc<Link>,
        name: &str,
        sensors: &[String],
        protocol: u32,
    ) -> Result<BootOpened, BootRefused> {
        let device_id = link.device_id;
        if !self.serves(device_id) {
            return Err(BootRefused::Failed);
        }
        let revoked = self.revoked.contains(&device_id)
            || db::devices::is_revoked(&self.db, device_id).unwrap_or(true);
        if revoked {
            self.revoked.insert(device_id);
            return Err(BootRefused::Revoked);
        }
        if self.check_storage(now) {
            return Err(BootRefused::StorageFull);
        }
        let boot = match self.db.open_boot(device_id, name, sensors) {
            Ok(boot) => boot,
            Err(BootError::TooManySensors(n)) => {
                return Err(BootRefused::Bad(format!(
                    "sensors: this boot would name {n} sensors in all, and a boot names at most {SLOTS}; \
                     start a new boot to change the sensors"
                )));
            }
            Err(BootError::Db(e)) => {
                tracing::error!(error = %e, "opening a boot");
                return Err(BootRefused::Failed);
            }
        };
        let sensors: Arc<[String]> = boot.sensors.into();
        let min_offset_ms = self.boots.get(&boot.id).and_then(|b| b.min_offset_ms);
        self.boots.insert(
            boot.id,
            LiveBoot {
                device_id,
                sensors: sensors.clone(),
                last_seq: boot.last_seq,
                min_offset_ms,
            },
        );
        if let Err(e) = self.catch_up(device_id) {
            tracing::error!(error = %e, device_id, "reading the device's log back");
            return Err(BootRefused::Failed);
        }
        link.set_protocol(protocol);
        let device = self.devices.entry(device_id).or_default();
        device.link = Some(link);
        device.protocol = protocol;
        Ok(BootOpened {
            boot_id: boot.id,
            sensors,
            last_seq: boot.last_seq,
            min_offset_ms,
        })
    }

    /// Feeds the device's running job whatever its log holds past what the job was fed.
    /// Nothing, normally; but a batch whose commit was reported failed may still have
    /// been stored (PostgreSQL's connection lost as it answered), and the bridge, told
    /// its `last_seq` by this hello, will not send those messages again. Done before the
    /// hello is answered, so before anything new reaches the job.
    fn catch_up(&mut self, device_id: i64) -> crate::db::log::LogResult<()> {
        let Some(Attached::Job(job_id)) = self.devices.get(&device_id).and_then(|d| d.attached)
        else {
            return Ok(());
        };
        let Some(job) = self.jobs.get(&job_id).cloned() else {
            return Ok(());
        };
        let after = lock(&job).last_id;
        let mut missed = Vec::new();
        self.db
            .scan(device_id, after + 1, None, |e| missed.push(e.clone()))?;
        if missed.is_empty() {
            return Ok(());
        }
        tracing::warn!(
            job_id,
            entries = missed.len(),
            "the log holds messages the job was not fed (a commit reported failed): feeding them"
        );
        {
            let mut live = lock(&job);
            let implement = live.job.config().implement.clone();
            live.reader
                .learn_all(&self.db.boots(device_id)?, &implement);
        }
        let (mut touched, mut errors) = (Touched::default(), Vec::new());
        for entry in &missed {
            self.apply(entry, device_id, false, &mut touched, &mut errors);
        }
        Ok(())
    }

    /// A connection ended: what its boot's next connection starts from is kept.
    pub(super) fn left(&mut self, link: &Arc<Link>, left: Option<BootLeft>) {
        if let Some(device) = self.devices.get_mut(&link.device_id)
            && device.link.as_ref().is_some_and(|l| Arc::ptr_eq(l, link))
        {
            device.link = None;
        }
        if let Some(left) = left
            && self.serves(link.device_id)
            && let Some(boot) = self.boots.get_mut(&left.boot_id)
        {
            boot.min_offset_ms = left.min_offset_ms;
            if let Err(e) = self.db.close_boot(left.boot_id, boot.last_seq) {
                tracing::warn!(error = %e, "keeping a boot's last seq");
            }
            // A boot no connection uses is read back from the database when it returns.
            let device_id = boot.device_id;
            if self
                .devices
                .get(&device_id)
                .is_none_or(|d| d.link.is_none())
            {
                self.boots
                    .retain(|_, b| b.device_id != device_id || b.min_offset_ms.is_some());
            }
        }
    }

    /// Says what a device's messages drive now, here and to the hub.
    pub(super) fn attach(
        &mut self,
        device_id: i64,
        attached: Option<Attached>,
        sensors: Option<Arc<[String]>>,
    ) {
        self.devices.entry(device_id).or_default().attached = attached;
        self.hub.publish_attached(device_id, attached, sensors);
    }

    /// Makes a replayed job the running job of its device.
    pub(super) fn install_job(&mut self, row: JobRow, setup: JobSetup, replayed: replay::Replayed) {
        let (job_id, device_id) = (row.id, row.device_id);
        let sensors: Arc<[String]> = replayed
            .job
            .config()
            .implement
            .sensors()
            .iter()
            .map(|s| s.name.clone())
            .collect();
        let revision = row.revision(replayed.job.config().max_rate);
        // A protocol-2 bridge not heard since this server started still runs the job: a
        // key pressed meanwhile waits for it rather than going into the log behind its
        // back, where its own copy would never see it.
        let device = self.devices.entry(device_id).or_default();
        if device.protocol == 0 && replayed.edge {
            device.protocol = PROTOCOL_EDGE;
        }
        let live = Arc::new(Mutex::new(LiveJob {
            revision,
            row,
            setup,
            job: replayed.job,
            reader: replayed.reader,
            last_seq: replayed.last_seq,
            last_id: replayed.last_id,
            throttle: Throttle::default(),
            press_ids: replayed.press_ids.into_iter().collect(),
            feed: watch::channel(0).0,
        }));
        self.jobs.insert(job_id, live.clone());
        self.hub.publish_job(job_id, Some(live));
        self.attach(device_id, Some(Attached::Job(job_id)), Some(sensors));
        self.job_changed(device_id);
    }

    /// Tells a protocol-2 bridge's connection that its device's job changed (started,
    /// finished, recomputed): the connection sends it the job, or says there is none.
    pub(super) fn job_changed(&self, device_id: i64) {
        if let Some(link) = self.devices.get(&device_id).and_then(|d| d.link.clone())
            && link.protocol() == PROTOCOL_EDGE
        {
            link.deliver(|inbox| inbox.job_changed = true);
        }
    }

    /// Makes a calibration run, replayed from `first` on, the live run of its device.
    pub(super) fn install_calibration(
        &mut self,
        calibration_id: i64,
        device_id: i64,
        implement: Implement,
        first: i64,
    ) -> anyhow::Result<()> {
        let (run, reader) = replay::replay_run(&self.db, device_id, &implement, first)?;
        let sensors: Arc<[String]> = implement.sensors().iter().map(|s| s.name.clone()).collect();
        let live = Arc::new(Mutex::new(LiveCalibration {
            device_id,
            implement,
            run,
            reader,
        }));
        self.calibrations.insert(calibration_id, live.clone());
        self.hub.publish_calibration(calibration_id, Some(live));
        self.attach(
            device_id,
            Some(Attached::Calibration(calibration_id)),
            Some(sensors),
        );
        Ok(())
    }
}
