//! Upkeep: what the writer does on its tick besides commands, the free space of the
//! database's disk, and the WAL's checkpoints on a thread of their own.

use super::Engine;
use crate::db::log::LogDb;
use std::path::Path;
use std::time::{Duration, Instant};

/// How often the free space of the database's disk is measured.
const STORAGE_EVERY: Duration = Duration::from_secs(1);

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

/// Copies the WAL back into the database once a second, off the live path: the log
/// writer's commits never do it themselves.
pub(crate) fn checkpoints(
    db: &crate::db::Db,
    stop: tokio_util::sync::CancellationToken,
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
                if let Err(e) = db.checkpoint() {
                    tracing::warn!(error = %e, "checkpointing the WAL");
                }
            }
        })?;
    Ok(())
}
