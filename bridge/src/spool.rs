//! The spool: every message the bridge has not yet seen acked, kept in a file so a
//! bridge restart or a long network outage loses nothing, and, while the bridge holds a
//! job, every message since the job frame's last one, which a restarted bridge feeds its
//! job again.
//!
//! Two files in the spool folder. `messages.jsonl` is append-only, one line a message
//! (its boot, seq and frame), written and synced before the message is sent.
//! `state.json` holds the current boot epoch, the next seq, the highest seq acked per
//! boot and the message the held job's frame ends at; it is replaced atomically (write,
//! sync, rename) on each ack. On start, messages above their boot's acked seq are
//! pending again. When nothing is pending and no job is held the message file is
//! emptied, so it stays small however long the bridge runs; with a job it is cut back to
//! the messages after the job frame's whenever a new frame comes.

use rand::RngCore as _;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use wheelgrid_core::edge::Position;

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
    /// While a job is held: what of the file to keep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    retain: Option<Retain>,
}

/// The messages a held job needs kept: those after the one its frame ends at (all,
/// when the frame holds none of this bridge's).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Retain {
    after: Option<Position>,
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
pub fn new_boot_name() -> String {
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
                retain: None,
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
                retain: None,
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

    /// The seq the next message of [`Spool::boot`] gets.
    pub fn next_seq(&self) -> u64 {
        self.state.next_seq
    }

    /// Starts a new boot epoch: the counters restarted.
    pub fn new_boot(&mut self) -> anyhow::Result<()> {
        self.state.boot = new_boot_name();
        self.state.next_seq = 1;
        self.save_state()
    }

    /// Stores a message the bridge made (its boot and seq given), and keeps it pending.
    pub fn store(&mut self, pending: &Pending) -> anyhow::Result<()> {
        if let Some(file) = &mut self.file {
            let mut line = serde_json::to_string(pending)?;
            line.push('\n');
            file.write_all(line.as_bytes())?;
            file.sync_data()?;
        }
        if pending.boot != self.state.boot {
            self.state.boot = pending.boot.clone();
            self.state.next_seq = 1;
        }
        self.state.next_seq = self.state.next_seq.max(pending.seq + 1);
        self.pending.push_back(pending.clone());
        // The next seq is only in memory until the next ack writes the state; after a
        // crash it is recovered from the messages themselves (see `open`).
        Ok(())
    }

    /// While a job is held, keeps every message after `after` (all, for `Some(None)`)
    /// in the file, acked or not, cutting it back to those; with `None`, only pending
    /// ones.
    pub fn retain(&mut self, retain: Option<Option<Position>>) -> anyhow::Result<()> {
        self.state.retain = retain.map(|after| Retain { after });
        self.save_state()?;
        let Some(dir) = self.dir.clone() else {
            return Ok(());
        };
        let path = dir.join("messages.jsonl");
        let lines = read_lines(&path)?;
        let kept: Vec<&Pending> = match &self.state.retain {
            Some(Retain { after }) => {
                let from = after_position(&lines, after.as_ref());
                lines
                    .iter()
                    .enumerate()
                    .filter(|(i, p)| *i >= from || self.is_pending(p))
                    .map(|(_, p)| p)
                    .collect()
            }
            None => lines.iter().filter(|p| self.is_pending(p)).collect(),
        };
        let tmp = dir.join("messages.jsonl.tmp");
        {
            let mut f = File::create(&tmp)?;
            for p in kept {
                let mut line = serde_json::to_string(p)?;
                line.push('\n');
                f.write_all(line.as_bytes())?;
            }
            f.sync_all()?;
        }
        std::fs::rename(&tmp, &path)?;
        self.file = Some(OpenOptions::new().append(true).open(&path)?);
        Ok(())
    }

    /// The messages kept after the held job's frame, in order (read from the file; none
    /// for a spool in memory, or without a job).
    pub fn retained(&self) -> anyhow::Result<Vec<Pending>> {
        let (Some(dir), Some(Retain { after })) = (&self.dir, &self.state.retain) else {
            return Ok(Vec::new());
        };
        let mut lines = read_lines(&dir.join("messages.jsonl"))?;
        let from = after_position(&lines, after.as_ref());
        Ok(lines.split_off(from))
    }

    fn is_pending(&self, p: &Pending) -> bool {
        p.seq > self.state.acked.get(&p.boot).copied().unwrap_or(0)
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
        // (While a job is held, acked messages stay in the file: their boots' acks too.)
        let pending = &self.pending;
        let holding = self.state.retain.is_some();
        self.state
            .acked
            .retain(|b, _| holding || *b == current || pending.iter().any(|p| p.boot == *b));
        self.save_state()?;
        if self.pending.is_empty()
            && self.state.retain.is_none()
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

/// Every whole line of a message file, in order (a line cut short by a crash mid-write
/// was never sent, and is skipped).
fn read_lines(path: &Path) -> anyhow::Result<Vec<Pending>> {
    let file = match File::open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e.into()),
    };
    let mut out = Vec::new();
    for line in BufReader::new(file).lines() {
        if let Ok(p) = serde_json::from_str::<Pending>(&line?) {
            out.push(p);
        }
    }
    Ok(out)
}

/// Where the messages after `after` begin among `messages` (in the bridge's order): past
/// the message itself when it is there; else at the first later message of its boot; else
/// at the start (the boot is older than everything kept: all of it is after).
pub fn after_position<'a, T>(messages: &'a [T], after: Option<&Position>) -> usize
where
    &'a T: Into<(&'a str, u64)>,
{
    let Some(after) = after else { return 0 };
    let named = |m: &'a T| -> (&'a str, u64) { m.into() };
    if let Some(i) = messages
        .iter()
        .position(|m| named(m) == (after.boot.as_str(), after.seq))
    {
        return i + 1;
    }
    messages
        .iter()
        .position(|m| {
            let (boot, seq) = named(m);
            boot == after.boot && seq > after.seq
        })
        .unwrap_or(0)
}

impl<'a> From<&'a Pending> for (&'a str, u64) {
    fn from(p: &'a Pending) -> (&'a str, u64) {
        (p.boot.as_str(), p.seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(boot: &str, seq: u64) -> Pending {
        Pending {
            boot: boot.to_string(),
            seq,
            frame: format!(
                r#"{{"type":"sample","seq":{seq},"t_ms":{},"counts":{{}}}}"#,
                seq * 100
            ),
        }
    }

    #[test]
    fn unacked_messages_survive_a_restart_and_acked_ones_do_not() {
        let dir = tempfile::tempdir().expect("dir");
        let boot = {
            let mut spool = Spool::open(dir.path()).expect("open");
            let boot = spool.boot().to_owned();
            for seq in 1..=5 {
                spool.store(&message(&boot, seq)).expect("store");
            }
            spool.ack(&boot, 3).expect("ack");
            assert_eq!(spool.pending_len(), 2);
            boot
        };
        let mut spool = Spool::open(dir.path()).expect("reopen");
        assert_eq!(spool.boot(), boot, "the boot epoch is kept across restarts");
        let seqs: Vec<u64> = spool.pending_of(&boot, 0).map(|p| p.seq).collect();
        assert_eq!(seqs, [4, 5]);
        // New messages carry on the sequence.
        assert_eq!(spool.next_seq(), 6);
        spool.store(&message(&boot, 6)).expect("store");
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
    fn a_new_boot_goes_after_the_old_one() {
        let mut spool = Spool::in_memory();
        let first = spool.boot().to_string();
        spool.store(&message(&first, 1)).expect("store");
        spool.store(&message("b2", 1)).expect("store");
        assert_eq!((spool.boot(), spool.next_seq()), ("b2", 2));
        assert_eq!(spool.next_boot(), first);
        spool.ack(&first, 1).expect("ack");
        assert_eq!(spool.next_boot(), "b2");
    }

    #[test]
    fn a_held_jobs_messages_are_kept_acked_or_not_and_cut_back_at_a_new_frame() {
        let dir = tempfile::tempdir().expect("dir");
        let mut spool = Spool::open(dir.path()).expect("open");
        let boot = spool.boot().to_owned();
        for seq in 1..=4 {
            spool.store(&message(&boot, seq)).expect("store");
        }
        // A job whose frame ends at message 2: 3 and 4 are its, acked or not.
        let after = Position {
            boot: boot.clone(),
            seq: 2,
        };
        spool.retain(Some(Some(after))).expect("retain");
        spool.ack(&boot, 4).expect("ack");
        let kept = |spool: &Spool| -> Vec<u64> {
            spool
                .retained()
                .expect("read")
                .iter()
                .map(|p| p.seq)
                .collect()
        };
        assert_eq!(kept(&spool), [3, 4]);
        // After a restart too, and nothing of them is pending again.
        let mut spool = Spool::open(dir.path()).expect("reopen");
        assert_eq!((kept(&spool), spool.pending_len()), (vec![3, 4], 0));
        // A frame with none of this bridge's messages keeps them all, across a restart.
        spool.retain(Some(None)).expect("retain all");
        let spool_again = Spool::open(dir.path()).expect("reopen");
        assert_eq!(kept(&spool_again), [1, 2, 3, 4]);
        // A new boot; a new frame ends at 4 of the first: only the new boot's are kept.
        spool.store(&message("b2", 1)).expect("store");
        let after = Position { boot, seq: 4 };
        spool.retain(Some(Some(after))).expect("retain");
        assert_eq!(kept(&spool), [1]);
        // No job: the file is emptied once all is acked.
        spool.retain(None).expect("no job");
        spool.ack("b2", 1).expect("ack");
        assert_eq!(
            std::fs::metadata(dir.path().join("messages.jsonl"))
                .expect("file")
                .len(),
            0
        );
    }

    #[test]
    fn the_messages_after_a_position_are_found_in_the_bridges_order() {
        let m = |boot: &str, seq| message(boot, seq);
        let messages = [m("a", 7), m("a", 8), m("b", 1), m("b", 2)];
        let at = |boot: &str, seq| {
            after_position(
                &messages,
                Some(&Position {
                    boot: boot.into(),
                    seq,
                }),
            )
        };
        assert_eq!(at("a", 8), 2);
        assert_eq!(at("b", 1), 3);
        // Not kept: its boot's later messages, or everything for an older boot.
        assert_eq!(at("a", 6), 0);
        assert_eq!(at("a", 7), 1);
        assert_eq!(at("old", 99), 0);
        assert_eq!(after_position(&messages, None), 0);
    }
}
