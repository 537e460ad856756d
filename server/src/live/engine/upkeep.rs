//! Upkeep: what the writer does on its tick besides commands, the free space of the
//! database's disk, and the WAL's checkpoints on a thread of their own.

use super::Engine;
use crate::db::log::LogDb;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often the free space of the database's disk is measured.
const STORAGE_EVERY: Duration = Duration::from_secs(1);
/// A WAL of this many frames or more is started again by the writer ([`WalRestart`];
/// 64 MiB and a little more of 1 KiB pages): about every 4 s at 1,000 bridges at 10 Hz.
const RESTART_WAL_AT: i64 = 65_536;

impl Engine {
    /// Once every [`TICK`](super::TICK): commands that are due, warnings that wait, the
    /// disk's free space.
    pub(super) fn tick(&mut self, now: Instant) {
        self.due_commands(now);
        // Warnings wait for a batch; on a quiet server they go without one.
        if !self.warnings.is_empty() {
            self.store(now, Vec::new());
        }
        // Presses whose page stopped waiting need no answer.
        self.waiting.retain(|_, waiting| {
            waiting.retain(|w| !w.is_closed());
            !waiting.is_empty()
        });
        self.check_storage(now);
    }

    /// Whether the disk is below its free-space floor, measured at most once a second.
    pub(super) fn check_storage(&mut self, now: Instant) -> bool {
        if self
            .storage_checked
            .is_none_or(|at| now.duration_since(at) >= STORAGE_EVERY)
        {
            self.storage_checked = Some(now);
            // On PostgreSQL the database's disk is its server's, watched by its own tools.
            let Some(file) = self.config.db.file() else {
                return false;
            };
            let dir = file.parent().unwrap_or(Path::new("."));
            let full = match fs4::available_space(dir) {
                Ok(free) => free < self.config.min_free_bytes,
                Err(e) => {
                    tracing::warn!(error = %e, "measuring free disk space");
                    false
                }
            };
            if full != self.storage_full {
                if full {
                    tracing::error!(
                        floor = self.config.min_free_bytes,
                        "the database's disk is below its free-space floor: bridge messages are no longer stored"
                    );
                } else {
                    tracing::info!("free disk space is back above the floor: storing again");
                }
                self.storage_full = full;
                self.hub.set_storage_full(full);
            }
        }
        self.storage_full
    }
}

/// Lets a long WAL file start again from its beginning: the checkpointer says when,
/// the log writer does it.
///
/// SQLite starts the WAL again only when a write transaction begins with every frame
/// already copied into the database. The checkpointer copies while the writer goes on
/// committing, so under a steady stream of batches (from some 100 bridges at 10 Hz)
/// there are always new frames when it ends, and the WAL file would grow by every byte
/// stored: 7 MB a second at 100 bridges, 16 MB at 1,000, hundreds of GB over a day.
/// So once the checkpointer has copied a WAL of [`RESTART_WAL_AT`] frames or more
/// whole, the writer copies the few frames it added meanwhile itself, between batches,
/// and its next commit starts the WAL over: the file's blocks are written again in
/// place. The writer's copy ends with an fsync of the database (5 to 12 ms under that
/// load), which is why it waits for a long WAL rather than coming every second. It
/// never waits for a reader: one still reading old frames makes the copy partial, and
/// a later checkpoint tries again.
#[derive(Debug, Clone)]
pub(crate) struct WalRestart {
    due: Arc<AtomicBool>,
    at_frames: i64,
}

impl Default for WalRestart {
    fn default() -> WalRestart {
        WalRestart::at(RESTART_WAL_AT)
    }
}

impl WalRestart {
    /// Restarts once the WAL has reached `at_frames` frames.
    fn at(at_frames: i64) -> WalRestart {
        WalRestart {
            due: Arc::default(),
            at_frames,
        }
    }

    /// The checkpointer's side: what its checkpoint answered ([`LogDb::checkpoint`]).
    fn checkpointed(&self, copied_whole: Option<i64>) {
        if copied_whole.is_some_and(|frames| frames >= self.at_frames) {
            self.due.store(true, Ordering::Release);
        }
    }

    /// The writer's side, between batches, on its own connection.
    pub(super) fn between_batches(&self, writer: &LogDb) {
        if !self.due.swap(false, Ordering::AcqRel) {
            return;
        }
        if let Err(e) = writer.checkpoint() {
            tracing::warn!(error = %e, "checkpointing the WAL's last frames");
        }
    }
}

/// Copies the WAL back into the database once a second, off the live path: the log
/// writer's commits never do it themselves; tells `wal` what it copied.
pub(crate) fn checkpoints(
    db: &crate::db::Db,
    stop: tokio_util::sync::CancellationToken,
    wal: WalRestart,
) -> anyhow::Result<()> {
    let Some(file) = db.file() else {
        return Ok(());
    };
    let db = LogDb::checkpointer(file)?;
    std::thread::Builder::new()
        .name("checkpoint".into())
        .spawn(move || {
            while !stop.is_cancelled() {
                std::thread::sleep(Duration::from_secs(1));
                match db.checkpoint() {
                    Ok(copied_whole) => wal.checkpointed(copied_whole),
                    Err(e) => tracing::warn!(error = %e, "checkpointing the WAL"),
                }
            }
        })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::WalRestart;
    use crate::db::Db;
    use crate::db::log::{LogDb, NewEntry, SLOTS};
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::time::{Duration, Instant};

    /// Batch `b` of twenty samples of one boot.
    fn batch(device_id: i64, boot_id: i64, b: u64) -> Vec<NewEntry> {
        (b * 20 + 1..=b * 20 + 20)
            .map(|seq| {
                let mut counts = [None; SLOTS];
                counts[0] = Some((seq * 183) as u32);
                NewEntry::sample(device_id, boot_id, seq, seq * 100, counts)
            })
            .collect()
    }

    /// A writer committing without a pause beside the checkpointer: the WAL starts again
    /// each time it has reached its length, so its file stops growing.
    #[tokio::test]
    async fn beside_a_writer_that_never_pauses_the_wal_starts_again_and_stops_growing() {
        const AT: i64 = 2_000;
        let dir = tempfile::tempdir().expect("a temporary folder");
        let path = dir.path().join("wal.db");
        let db = Db::open(&format!("sqlite://{}", path.display()))
            .await
            .expect("the database opens");
        let device = crate::db::devices::insert(&db.write, "Tractor", "hash")
            .await
            .expect("a device")
            .id;
        let wal_path = dir.path().join("wal.db-wal");
        let (restarts, most, wal_bytes) = tokio::task::spawn_blocking(move || {
            let mut writer = db.log_writer().expect("the writer");
            let boot = writer
                .open_boot(device, "boot", &["encoder".to_string()])
                .expect("a boot")
                .id;
            let checkpointer = LogDb::checkpointer(db.file().expect("a file")).expect("opens");
            let wal = WalRestart::at(AT);
            let (done, restarts) = (AtomicBool::new(false), AtomicUsize::new(0));
            std::thread::scope(|s| {
                let (told, done, restarts) = (wal.clone(), &done, &restarts);
                let watcher = s.spawn(move || {
                    // The most frames the WAL held.
                    let (mut most, mut last) = (0, 0);
                    while !done.load(Ordering::Acquire) {
                        std::thread::sleep(Duration::from_millis(20));
                        let copied = checkpointer.checkpoint().expect("a checkpoint");
                        told.checkpointed(copied);
                        if let Some(frames) = copied {
                            if frames < last {
                                restarts.fetch_add(1, Ordering::AcqRel);
                            }
                            (most, last) = (most.max(frames), frames);
                        }
                    }
                    most
                });
                let until = Instant::now() + Duration::from_secs(30);
                let mut b = 0;
                while Instant::now() < until && restarts.load(Ordering::Acquire) < 5 {
                    writer.append(&batch(device, boot, b), &[]).expect("stored");
                    wal.between_batches(&writer);
                    b += 1;
                }
                done.store(true, Ordering::Release);
                let most = watcher.join().expect("the checkpointer");
                // Measured while the connections are open: the last one to close
                // checkpoints and deletes the file.
                let wal_bytes = std::fs::metadata(&wal_path).expect("the WAL").len();
                (restarts.load(Ordering::Acquire), most, wal_bytes)
            })
        })
        .await
        .expect("the test runs");
        assert!(restarts >= 5, "the WAL started again {restarts} times");
        // A start-over can miss (a reader holds an old frame just then), and then waits
        // for the next checkpoint: a few lengths, never without end.
        assert!(most < 8 * AT, "the WAL held up to {most} frames");
        assert!(
            wal_bytes < 8 * AT as u64 * (1024 + 24),
            "the WAL file is {wal_bytes} bytes"
        );
    }
}
