//! The spool: every message the bridge has not yet seen acked, kept in a file so a
//! bridge restart or a long network outage loses nothing.
//!
//! Two files in the spool folder. `messages.jsonl` is append-only, one line a message
//! (its boot, seq and frame), written and synced before the message is sent.
//! `state.json` holds the current boot epoch, the next seq, and the highest seq acked
//! per boot; it is replaced atomically (write, sync, rename) on each ack. On start,
//! messages above their boot's acked seq are pending again. When nothing is pending the
//! message file is emptied, so it stays small however long the bridge runs.

use crate::line::Reading;
use rand::RngCore as _;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use wheelgrid_core::wire::{BridgeMessage, KeyFrame, SampleFrame};

/// A message not yet acked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    /// Its boot epoch.
    pub boot: String,
    /// Its seq.
    pub seq: u64,
    /// The frame, as sent.
    pub frame: String,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct State {
    boot: String,
    next_seq: u64,
    acked: BTreeMap<String, u64>,
}

/// The spool. In memory only when made with [`Spool::in_memory`].
#[derive(Debug)]
pub struct Spool {
    dir: Option<PathBuf>,
    file: Option<File>,
    state: State,
    pending: VecDeque<Pending>,
}

/// A new boot epoch's name: 128 random bits as 32 hex characters, so two boots of one
/// device never collide (the protocol asks for at least that).
fn new_boot_name() -> String {
    let mut bytes = [0u8; 16];
    rand::rng().fill_bytes(&mut bytes);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Spool {
    /// A spool that keeps nothing across restarts.
    pub fn in_memory() -> Spool {
        Spool {
            dir: None,
            file: None,
            state: State {
                boot: new_boot_name(),
                next_seq: 1,
                acked: BTreeMap::new(),
            },
            pending: VecDeque::new(),
        }
    }

    /// Opens (or creates) the spool in `dir`, with its pending messages.
    pub fn open(dir: &Path) -> anyhow::Result<Spool> {
        std::fs::create_dir_all(dir)?;
        let state_path = dir.join("state.json");
        let state: State = match std::fs::read_to_string(&state_path) {
            Ok(text) => serde_json::from_str(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}: {e}; move it away to start a new spool",
                    state_path.display()
                )
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => State {
                boot: new_boot_name(),
                next_seq: 1,
                acked: BTreeMap::new(),
            },
            Err(e) => return Err(e.into()),
        };
        let messages = dir.join("messages.jsonl");
        let mut pending = VecDeque::new();
        if let Ok(file) = File::open(&messages) {
            for line in BufReader::new(file).lines() {
                let line = line?;
                // A line cut short by a crash mid-write was never sent; skip it.
                let Ok(p) = serde_json::from_str::<Pending>(&line) else {
                    continue;
                };
                if p.seq > state.acked.get(&p.boot).copied().unwrap_or(0) {
                    pending.push_back(p);
                }
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&messages)?;
        let mut spool = Spool {
            dir: Some(dir.to_path_buf()),
            file: Some(file),
            state,
            pending,
        };
        spool.save_state()?;
        Ok(spool)
    }

    /// The boot epoch new messages get.
    pub fn boot(&self) -> &str {
        &self.state.boot
    }

    /// Starts a new boot epoch: the counters restarted.
    pub fn new_boot(&mut self) -> anyhow::Result<()> {
        self.state.boot = new_boot_name();
        self.state.next_seq = 1;
        self.save_state()
    }

    /// Turns a reading into the next message, stores it, and answers it.
    pub fn push(&mut self, reading: &Reading) -> anyhow::Result<Option<Pending>> {
        let seq = self.state.next_seq;
        let message = match reading {
            Reading::Reset => {
                self.new_boot()?;
                return Ok(None);
            }
            Reading::Sample { t_ms, counts } => BridgeMessage::Sample(SampleFrame {
                seq,
                t_ms: *t_ms,
                counts: counts.clone(),
            }),
            Reading::Key { t_ms, key } => BridgeMessage::Key(KeyFrame {
                seq,
                t_ms: *t_ms,
                key: *key,
            }),
        };
        let pending = Pending {
            boot: self.state.boot.clone(),
            seq,
            frame: message.to_json(),
        };
        if let Some(file) = &mut self.file {
            let mut line = serde_json::to_string(&pending)?;
            line.push('\n');
            file.write_all(line.as_bytes())?;
            file.sync_data()?;
        }
        self.state.next_seq += 1;
        self.pending.push_back(pending.clone());
        // The next seq is only in memory until the next ack writes the state; after a
        // crash it is recovered from the messages themselves (see `open`).
        Ok(Some(pending))
    }

    /// Everything up to `seq` of `boot` is stored by the server.
    pub fn ack(&mut self, boot: &str, seq: u64) -> anyhow::Result<()> {
        let acked = self.state.acked.entry(boot.to_string()).or_insert(0);
        if seq <= *acked {
            return Ok(());
        }
        *acked = seq;
        self.pending.retain(|p| !(p.boot == boot && p.seq <= seq));
        // Old boots with nothing pending need no entry any more.
        let current = self.state.boot.clone();
        let pending = &self.pending;
        self.state
            .acked
            .retain(|b, _| *b == current || pending.iter().any(|p| p.boot == *b));
        self.save_state()?;
        if self.pending.is_empty()
            && let Some(file) = &self.file
        {
            file.set_len(0)?;
        }
        Ok(())
    }

    /// How many messages wait for an ack.
    pub fn pending_len(&self) -> usize {
        self.pending.len()
    }

    /// The boot whose messages must go first: the oldest one with something pending, or
    /// the current one.
    pub fn next_boot(&self) -> String {
        self.pending
            .front()
            .map(|p| p.boot.clone())
            .unwrap_or_else(|| self.state.boot.clone())
    }

    /// The pending messages of `boot` above `after`, in order.
    pub fn pending_of<'a>(
        &'a self,
        boot: &'a str,
        after: u64,
    ) -> impl Iterator<Item = &'a Pending> + 'a {
        self.pending
            .iter()
            .filter(move |p| p.boot == boot && p.seq > after)
    }

    fn save_state(&mut self) -> anyhow::Result<()> {
        // The next seq must never go back below a message already written.
        let highest = self
            .pending
            .iter()
            .filter(|p| p.boot == self.state.boot)
            .map(|p| p.seq)
            .max()
            .unwrap_or(0);
        let acked = self.state.acked.get(&self.state.boot).copied().unwrap_or(0);
        self.state.next_seq = self.state.next_seq.max(highest.max(acked) + 1);
        let Some(dir) = &self.dir else { return Ok(()) };
        let tmp = dir.join("state.json.tmp");
        {
            let mut f = File::create(&tmp)?;
            f.write_all(serde_json::to_string(&self.state)?.as_bytes())?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, dir.join("state.json"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wheelgrid_core::units::Key;

    fn sample(t_ms: u64, c: u32) -> Reading {
        Reading::Sample {
            t_ms,
            counts: [("encoder".to_string(), c)].into(),
        }
    }

    #[test]
    fn unacked_messages_survive_a_restart_and_acked_ones_do_not() {
        let dir = tempfile::tempdir().expect("dir");
        let boot = {
            let mut spool = Spool::open(dir.path()).expect("open");
            for i in 0..5 {
                spool.push(&sample(i * 100, i as u32)).expect("push");
            }
            let boot = spool.boot().to_owned();
            spool.ack(&boot, 3).expect("ack");
            assert_eq!(spool.pending_len(), 2);
            boot
        };
        let mut spool = Spool::open(dir.path()).expect("reopen");
        assert_eq!(spool.boot(), boot, "the boot epoch is kept across restarts");
        let seqs: Vec<u64> = spool.pending_of(&boot, 0).map(|p| p.seq).collect();
        assert_eq!(seqs, [4, 5]);
        // New messages carry on the sequence.
        let next = spool
            .push(&Reading::Key {
                t_ms: 600,
                key: Key::Marker,
            })
            .expect("push")
            .expect("a message");
        assert_eq!(next.seq, 6);
        spool.ack(&boot, 6).expect("ack");
        assert_eq!(spool.pending_len(), 0);
        assert_eq!(
            std::fs::metadata(dir.path().join("messages.jsonl"))
                .expect("file")
                .len(),
            0
        );
    }

    #[test]
    fn a_reset_starts_a_new_boot_and_the_old_one_goes_first() {
        let mut spool = Spool::in_memory();
        let first = spool.boot().to_string();
        spool.push(&sample(0, 1)).expect("push");
        spool.push(&Reading::Reset).expect("reset");
        let second = spool.boot().to_string();
        assert_ne!(first, second);
        let p = spool.push(&sample(0, 0)).expect("push").expect("message");
        assert_eq!((p.boot.as_str(), p.seq), (second.as_str(), 1));
        assert_eq!(spool.next_boot(), first);
        spool.ack(&first, 1).expect("ack");
        assert_eq!(spool.next_boot(), second);
    }
}
