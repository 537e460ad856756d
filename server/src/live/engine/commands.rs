//! Commands to the rate controllers: every command that leaves for a bridge leaves
//! through [`Engine::send_command`] and the job's one [`Throttle`].
//!
//! A command goes out on three occasions ([`Occasion`]): a batch, a key or the office
//! changed the job; the tick found a second passed without one; the job finished and
//! its controller must stop. The throttle decides for all three, so what it remembers
//! as sent is what the bridge was sent.

use super::batch::Touched;
use super::{COMMAND_EVERY, Engine};
use crate::live::{LiveJob, command_of, lock, stop_command};
use std::time::Instant;
use wheelgrid_core::wire::{Command, PROTOCOL_EDGE};

/// Why a job's command would go to its bridge now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Occasion {
    /// Something changed the job; `fresh` when a message that arrived in time to command
    /// the controller did (not one from a backlog: the controller hears of the present
    /// only).
    Changed {
        /// Whether the change came in time.
        fresh: bool,
    },
    /// The tick: the same command again, once [`COMMAND_EVERY`] passed without one.
    Due,
    /// The job finished: the controller stops metering, at once.
    Stop,
}

/// What a job's rate controller is sent, and when: after a message that changes the
/// command (unless the message is from a backlog), the same again at least once a
/// second, and a stop as soon as the job finishes.
#[derive(Debug, Default)]
pub(crate) struct Throttle {
    last: Option<Command>,
    at: Option<Instant>,
}

impl Throttle {
    /// The command to send on `occasion`, if it goes out; if so it is remembered as sent.
    pub(crate) fn pass(
        &mut self,
        now: Instant,
        command: Command,
        occasion: Occasion,
    ) -> Option<Command> {
        let send = match occasion {
            Occasion::Changed { fresh } => fresh && self.differs(&command),
            Occasion::Due => self
                .at
                .is_none_or(|at| now.duration_since(at) >= COMMAND_EVERY),
            // A finished job's controller must stop now, not at the next second.
            Occasion::Stop => true,
        };
        send.then(|| {
            self.last = Some(command.clone());
            self.at = Some(now);
            command
        })
    }

    /// Whether `command` says something the last one sent did not (its seq aside).
    fn differs(&self, command: &Command) -> bool {
        self.last.as_ref().is_none_or(|last| {
            &Command {
                seq: command.seq,
                ..last.clone()
            } != command
        })
    }
}

impl Engine {
    /// After a batch, the one command each touched job's controller needs now.
    pub(super) fn commands(&self, now: Instant, touched: &Touched) {
        for &(job_id, fresh) in &touched.list {
            self.command(now, job_id, fresh);
        }
    }

    /// A running job changed: its viewers hear of it, and its controller gets the
    /// command if the command changed.
    pub(super) fn command(&self, now: Instant, job_id: i64, fresh: bool) {
        let Some(job) = self.jobs.get(&job_id) else {
            return;
        };
        let mut live = lock(job);
        live.feed.send_modify(|v| *v += 1);
        self.send_command(now, job_id, &mut live, Occasion::Changed { fresh });
    }

    /// The tick's commands: each running job's, again, where one is due.
    pub(super) fn due_commands(&self, now: Instant) {
        for (&job_id, job) in &self.jobs {
            self.send_command(now, job_id, &mut lock(job), Occasion::Due);
        }
    }

    /// The one way a command reaches a bridge: the job's command for `occasion`, through
    /// its throttle, to its device's connection. `live` is passed in rather than looked
    /// up, as a finishing job is no longer among the running ones.
    pub(super) fn send_command(
        &self,
        now: Instant,
        job_id: i64,
        live: &mut LiveJob,
        occasion: Occasion,
    ) {
        // A protocol-2 bridge commands its controller itself.
        let Some(link) = self
            .devices
            .get(&live.row.device_id)
            .and_then(|d| d.link.clone())
            .filter(|l| l.protocol() != PROTOCOL_EDGE)
        else {
            return;
        };
        let state = live.job.state();
        let command = match occasion {
            Occasion::Stop => {
                stop_command(job_id, live.last_seq, &state.unit, state.sections.len())
            }
            Occasion::Changed { .. } | Occasion::Due => command_of(job_id, live.last_seq, &state),
        };
        if let Some(command) = live.throttle.pass(now, command, occasion) {
            link.deliver(|inbox| inbox.command = Some(command));
        }
    }
}
