//! Storing a batch: each boot's messages stored once, the rest in one transaction, then
//! fed in commit order and answered with one ack per connection.
//!
//! A message whose seq is at or below the highest its boot has stored is a resend: it is
//! acked (the connection's `committed` rises to the boot's highest) and not stored again.

use super::{Engine, Request};
use crate::db::log::{Entry, NewEntry, NewWarning};
use crate::live::Link;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use wheelgrid_core::wire::{Close, ServerMessage};

/// A commit slower than this is logged: every bridge's acks wait for it.
const SLOW_COMMIT: Duration = Duration::from_millis(100);

/// What one batch means for one connection.
#[derive(Default)]
struct Answer {
    committed: u64,
    errors: Vec<ServerMessage>,
    close: Option<Close>,
}

/// What one batch means for each connection it touched, in the order first touched.
#[derive(Default)]
struct Answers {
    list: Vec<(Arc<Link>, Answer)>,
    at: HashMap<u64, usize>,
}

impl Answers {
    fn of(&mut self, link: &Arc<Link>) -> &mut Answer {
        let i = *self.at.entry(link.conn_id).or_insert_with(|| {
            self.list.push((link.clone(), Answer::default()));
            self.list.len() - 1
        });
        &mut self.list[i].1
    }
}

/// The jobs a batch changed, each with whether a fresh message changed it.
#[derive(Default)]
pub(super) struct Touched {
    pub(super) list: Vec<(i64, bool)>,
    at: HashMap<i64, usize>,
}

impl Touched {
    pub(super) fn touch(&mut self, job_id: i64, fresh: bool) {
        match self.at.get(&job_id) {
            Some(&i) => self.list[i].1 |= fresh,
            None => {
                self.at.insert(job_id, self.list.len());
                self.list.push((job_id, fresh));
            }
        }
    }
}

impl Engine {
    /// Stores a batch of [`Request::Log`] and [`Request::Warn`] (anything else in it is
    /// ignored) at `now`, feeds what is new and answers every connection it touched.
    pub(super) fn store(&mut self, now: Instant, batch: Vec<Request>) {
        let full = self.check_storage(now);
        let mut answers = Answers::default();
        let mut entries: Vec<NewEntry> = Vec::with_capacity(batch.len());
        let mut sources: Vec<(Arc<Link>, bool)> = Vec::with_capacity(batch.len());
        let mut queued: Vec<Instant> = Vec::with_capacity(batch.len());
        for request in batch {
            match request {
                Request::Warn {
                    device_id,
                    code,
                    message,
                } => self.warnings.push(NewWarning {
                    device_id,
                    code,
                    message,
                }),
                Request::Log {
                    link,
                    entry,
                    fresh,
                    queued: at,
                } => {
                    queued.push(at);
                    if !self.serves(entry.device_id) {
                        // Given up to another server: the bridge resends there.
                        answers.of(&link).close = Some(Close::Replaced);
                        continue;
                    }
                    if self.revoked.contains(&entry.device_id) {
                        answers.of(&link).close = Some(Close::Revoked);
                        continue;
                    }
                    if full {
                        answers.of(&link).close = Some(Close::StorageFull);
                        continue;
                    }
                    if let (Some(seq), Some(boot_id)) = (entry.seq, entry.boot_id) {
                        let Some(boot) = self.boots.get_mut(&boot_id) else {
                            // A boot this writer never opened: its connection outlived a
                            // failed batch. It must reconnect and start from welcome.
                            answers.of(&link).close = Some(Close::StoreFailed);
                            continue;
                        };
                        if seq <= boot.last_seq {
                            self.hub.metrics.resent.inc();
                            let answer = answers.of(&link);
                            answer.committed = answer.committed.max(boot.last_seq);
                            continue;
                        }
                        boot.last_seq = seq;
                    }
                    entries.push(entry);
                    sources.push((link, fresh));
                }
                _ => {}
            }
        }
        if entries.is_empty() && self.warnings.is_empty() {
            self.deliver(answers, &queued);
            return;
        }
        let storing = Instant::now();
        let stored = self.db.append(&entries, &self.warnings);
        let took = storing.elapsed();
        self.hub.metrics.commit.observe(took);
        if took > SLOW_COMMIT {
            tracing::warn!(
                entries = entries.len(),
                ms = took.as_millis() as u64,
                "a slow commit of the device log"
            );
        }
        match stored {
            Ok(ids) => {
                self.hub.metrics.stored.inc_by(entries.len() as u64);
                self.warnings.clear();
                let mut touched = Touched::default();
                for ((entry, id), (link, fresh)) in entries.iter().zip(ids).zip(&sources) {
                    let answer = answers.of(link);
                    if let Some(seq) = entry.seq {
                        answer.committed = answer.committed.max(seq);
                    }
                    let stored = Entry::stored(id, entry);
                    self.apply(
                        &stored,
                        entry.device_id,
                        *fresh,
                        &mut touched,
                        &mut answer.errors,
                    );
                }
                self.commands(now, &touched);
            }
            Err(e) => {
                tracing::error!(error = %e, entries = entries.len(), "storing log entries failed");
                self.hub.metrics.failed_commits.inc();
                self.warnings.clear();
                for (entry, (link, _)) in entries.iter().zip(&sources) {
                    // What the boots remember of this batch is not stored: forget them, so
                    // the next hello reads the truth back from the database.
                    if let Some(boot) = entry.boot_id {
                        self.boots.remove(&boot);
                    }
                    answers.of(link).close = Some(Close::StoreFailed);
                }
            }
        }
        self.deliver(answers, &queued);
    }

    /// Leaves each connection its part of a batch's answer and wakes it; counts how long
    /// each message, `queued` at those instants, waited for it.
    fn deliver(&self, answers: Answers, queued: &[Instant]) {
        deliver(answers);
        let now = Instant::now();
        for at in queued {
            self.hub
                .metrics
                .ack_latency
                .observe(now.saturating_duration_since(*at));
        }
    }
}

/// Leaves each connection its part of a batch's answer, and wakes it.
fn deliver(answers: Answers) {
    for (link, answer) in answers.list {
        link.deliver(|inbox| {
            inbox.committed = inbox.committed.max(answer.committed);
            for e in answer.errors {
                Link::error(inbox, e);
            }
            if answer.close.is_some() {
                inbox.close = answer.close;
            }
        });
    }
}
