//! The log's chain (docs/method.md, "The chain"): every row a log writer stores carries
//! `hash`, the SHA-256 of the hash of the device's row before it and of the row's own
//! content, so a row changed, removed or put in between in the database shows.
//!
//! A row's content is its columns as stored, written as one JSON array in the order
//! [`COLUMNS`] names them, exactly as SQLite's `json_array()` writes them (integers,
//! strings and nulls only): `[device_id,boot_id,seq,t_ms,kind,key,c0,…,c7,note,
//! controller,received_ms]`. Its hash is `sha256(prev + "\n" + content)` in lowercase
//! hex, where `prev` is the hash of the device's row before it, or empty for the first
//! row of a device's chain (its first row, or its first after rows stored before the
//! chain began, which have none). So, by hand:
//!
//! ```text
//! sqlite3 wheelgrid.db "SELECT hash, json_array(device_id, boot_id, seq, t_ms, kind, key, \
//!   c0, c1, c2, c3, c4, c5, c6, c7, note, controller, received_ms) FROM device_log \
//!   WHERE device_id = 1 ORDER BY id"
//! printf '%s\n%s' "$hash_of_the_row_before" "$content" | sha256sum
//! ```

use super::{Kind, NewEntry, SLOTS, seq_value};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::fmt::Write as _;

/// The columns a row's content holds, in its order.
pub const COLUMNS: &str = "device_id, boot_id, seq, t_ms, kind, key, c0, c1, c2, c3, c4, c5, \
     c6, c7, note, controller, received_ms";

/// A row as stored: what both databases keep of a [`NewEntry`] (a key and a note only on
/// a key or a rejected frame, counts only on a sample), what its content is written from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stored {
    /// The device.
    pub device_id: i64,
    /// The boot.
    pub boot_id: Option<i64>,
    /// The seq.
    pub seq: Option<i64>,
    /// The bridge's clock.
    pub t_ms: i64,
    /// The kind's code (1 a sample, 2 a key, 3 a rejected frame).
    pub kind: i64,
    /// The key's name.
    pub key: Option<String>,
    /// The counts.
    pub counts: [Option<i64>; SLOTS],
    /// The note.
    pub note: Option<String>,
    /// What the controller got.
    pub controller: Option<String>,
    /// When the server stored it, ms since the Unix epoch.
    pub received_ms: i64,
}

impl Stored {
    /// What the log writer stores of `e` at `now`.
    pub fn of(e: &NewEntry, now: i64) -> Stored {
        let sample = e.kind == Kind::Sample;
        let mut counts = [None; SLOTS];
        if sample {
            for (to, from) in counts.iter_mut().zip(e.counts) {
                *to = from.map(i64::from);
            }
        }
        Stored {
            device_id: e.device_id,
            boot_id: e.boot_id,
            seq: seq_value(e.seq),
            t_ms: e.t_ms as i64,
            kind: e.kind.code(),
            key: e.key.filter(|_| !sample).map(|k| k.as_str().to_string()),
            counts,
            note: e.note.clone().filter(|_| !sample),
            controller: e.controller.clone(),
            received_ms: now,
        }
    }

    /// Its content, the JSON array the hash covers.
    pub fn content(&self) -> String {
        let mut out = String::with_capacity(96);
        out.push('[');
        let mut items = Items(&mut out);
        items.int(Some(self.device_id));
        items.int(self.boot_id);
        items.int(self.seq);
        items.int(Some(self.t_ms));
        items.int(Some(self.kind));
        items.text(self.key.as_deref());
        for c in self.counts {
            items.int(c);
        }
        items.text(self.note.as_deref());
        items.text(self.controller.as_deref());
        items.int(Some(self.received_ms));
        out.push(']');
        out
    }
}

/// Writes the items of a JSON array, a comma before each but the first.
struct Items<'a>(&'a mut String);

impl Items<'_> {
    fn comma(&mut self) {
        if !self.0.ends_with('[') {
            self.0.push(',');
        }
    }

    fn int(&mut self, v: Option<i64>) {
        self.comma();
        match v {
            Some(v) => {
                let _ = write!(self.0, "{v}");
            }
            None => self.0.push_str("null"),
        }
    }

    fn text(&mut self, v: Option<&str>) {
        self.comma();
        match v {
            // serde_json escapes a string as SQLite's json_quote does: `"` and `\`, and
            // control characters as \b \t \n \f \r or \u00xx.
            Some(v) => self
                .0
                .push_str(&serde_json::to_string(v).unwrap_or_default()),
            None => self.0.push_str("null"),
        }
    }
}

/// `sha256(prev + "\n" + content)` in lowercase hex: an entry's hash after `prev` (empty
/// for the first of a chain).
pub fn link(prev: Option<&str>, content: &str) -> String {
    let mut hasher = Sha256::new();
    hasher.update(prev.unwrap_or("").as_bytes());
    hasher.update(b"\n");
    hasher.update(content.as_bytes());
    hex(&hasher.finalize())
}

/// Lowercase hex.
pub fn hex(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        let _ = write!(out, "{b:02x}");
    }
    out
}

/// The log writer's chain heads: each device's latest hash, as it stored it. A device not
/// here is read from the database before its next row is stored (at start, and after
/// [`Heads::forget`]: a failed batch, or another server having stored its rows).
#[derive(Debug, Default)]
pub(super) struct Heads(HashMap<i64, Option<String>>);

impl Heads {
    /// The devices of `entries` whose head is not known.
    pub(super) fn unknown(&self, entries: &[NewEntry]) -> Vec<i64> {
        let mut out: Vec<i64> = entries
            .iter()
            .map(|e| e.device_id)
            .filter(|d| !self.0.contains_key(d))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Takes a device's head as read from the database.
    pub(super) fn learn(&mut self, device_id: i64, hash: Option<String>) {
        self.0.insert(device_id, hash);
    }

    /// Each entry's hash, stored at `now`, and the heads they leave, not yet kept: the
    /// batch may fail. Every device of `entries` must be known ([`Heads::unknown`]).
    pub(super) fn link_batch(
        &self,
        entries: &[NewEntry],
        now: i64,
    ) -> (Vec<String>, Vec<(i64, String)>) {
        let mut moved: Vec<(i64, String)> = Vec::new();
        let mut hashes = Vec::with_capacity(entries.len());
        for e in entries {
            let prev = match moved.iter().rev().find(|(d, _)| *d == e.device_id) {
                Some((_, h)) => Some(h.as_str()),
                None => self.0.get(&e.device_id).and_then(Option::as_deref),
            };
            let hash = link(prev, &Stored::of(e, now).content());
            match moved.iter_mut().find(|(d, _)| *d == e.device_id) {
                Some(slot) => slot.1 = hash.clone(),
                None => moved.push((e.device_id, hash.clone())),
            }
            hashes.push(hash);
        }
        (hashes, moved)
    }

    /// Keeps the heads a stored batch left.
    pub(super) fn keep(&mut self, moved: Vec<(i64, String)>) {
        for (device_id, hash) in moved {
            self.0.insert(device_id, Some(hash));
        }
    }

    /// Drops what is known of `devices`, read again before their next rows.
    pub(super) fn forget(&mut self, devices: impl IntoIterator<Item = i64>) {
        for d in devices {
            self.0.remove(&d);
        }
    }
}

/// The hash of a device's latest row (`None` when it has none, or the row was stored
/// before the chain began).
pub(super) const HEAD: &str =
    "SELECT hash FROM device_log WHERE device_id = $1 ORDER BY id DESC LIMIT 1";

/// How many rows [`walk`] reads at a time.
const WALK_PAGE: i64 = 10_000;

/// Calls `f` with each of device `device_id`'s rows in order: its id, its content as
/// stored (`None` when a column does not hold its type) and its hash. Answers how many.
pub fn walk(
    db: &super::LogDb,
    device_id: i64,
    mut f: impl FnMut(i64, Option<&Stored>, Option<&str>),
) -> super::LogResult<u64> {
    let sql = format!(
        "SELECT id, {COLUMNS}, hash FROM device_log WHERE device_id = $1 AND id > $2 \
         ORDER BY id LIMIT $3"
    );
    let (mut after, mut n) = (i64::MIN, 0);
    loop {
        let rows = db.rows(&sql, &[device_id.into(), after.into(), WALK_PAGE.into()])?;
        for r in &rows {
            let stored = || -> super::LogResult<Stored> {
                let mut counts = [None; SLOTS];
                for (i, c) in counts.iter_mut().enumerate() {
                    *c = r.opt_int(7 + i)?;
                }
                Ok(Stored {
                    device_id: r.int(1)?,
                    boot_id: r.opt_int(2)?,
                    seq: r.opt_int(3)?,
                    t_ms: r.int(4)?,
                    kind: r.int(5)?,
                    key: r.opt_text(6)?,
                    counts,
                    note: r.opt_text(15)?,
                    controller: r.opt_text(16)?,
                    received_ms: r.int(17)?,
                })
            };
            after = r.int(0)?;
            let hash = r.opt_text(18).ok().flatten();
            f(after, stored().ok().as_ref(), hash.as_deref());
            n += 1;
        }
        if (rows.len() as i64) < WALK_PAGE {
            return Ok(n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wheelgrid_core::units::Key;

    #[test]
    fn content_is_the_array_sqlite_writes_for_the_row() {
        let conn = rusqlite::Connection::open_in_memory().expect("memory");
        let mut key = NewEntry::sample(3, 7, 12, 1_500, [None; SLOTS]);
        key.kind = Kind::Key;
        key.key = Some(Key::PassStart);
        key.note = Some("tab\t\"quoted\" \\ é \u{1}".into());
        key.controller = Some(r#"{"rate":120.5}"#.into());
        let mut sample = NewEntry::sample(
            3,
            7,
            13,
            1_600,
            [Some(10), None, Some(u32::MAX)]
                .into_iter()
                .chain([None; SLOTS - 3])
                .collect::<Vec<_>>()
                .try_into()
                .expect("eight"),
        );
        sample.note = Some("dropped on a sample".into());
        for e in [key, sample] {
            let row = Stored::of(&e, 1_766_000_000_000);
            let r = row.clone();
            let sqlite: String = conn
                .query_row(
                    "SELECT json_array(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)",
                    rusqlite::params![
                        r.device_id, r.boot_id, r.seq, r.t_ms, r.kind, r.key, r.counts[0],
                        r.counts[1], r.counts[2], r.counts[3], r.counts[4], r.counts[5],
                        r.counts[6], r.counts[7], r.note, r.controller, r.received_ms
                    ],
                    |x| x.get(0),
                )
                .expect("json_array");
            assert_eq!(row.content(), sqlite);
        }
    }

    #[test]
    fn a_link_is_sha256_of_the_hash_before_a_newline_and_the_content() {
        // printf '\n[1]' | sha256sum; printf 'ab\n[1]' | sha256sum
        assert_eq!(link(None, "[1]"), hex(&Sha256::digest(b"\n[1]")),);
        assert_eq!(link(Some("ab"), "[1]"), hex(&Sha256::digest(b"ab\n[1]")));
        assert_eq!(link(None, "[1]").len(), 64);
    }

    #[test]
    fn a_batch_links_each_devices_rows_after_its_head() {
        let mut heads = Heads::default();
        let e = |d, seq| NewEntry::sample(d, 1, seq, seq * 100, [Some(seq as u32); SLOTS]);
        let batch = [e(1, 1), e(2, 1), e(1, 2)];
        assert_eq!(heads.unknown(&batch), vec![1, 2]);
        heads.learn(1, Some("f".repeat(64)));
        heads.learn(2, None);
        let (hashes, moved) = heads.link_batch(&batch, 9);
        let first = link(Some(&"f".repeat(64)), &Stored::of(&batch[0], 9).content());
        assert_eq!(hashes[0], first);
        assert_eq!(hashes[1], link(None, &Stored::of(&batch[1], 9).content()));
        assert_eq!(
            hashes[2],
            link(Some(&first), &Stored::of(&batch[2], 9).content())
        );
        heads.keep(moved);
        assert!(heads.unknown(&batch).is_empty());
        let (next, _) = heads.link_batch(&[e(1, 3)], 9);
        assert_eq!(
            next[0],
            link(Some(&hashes[2]), &Stored::of(&e(1, 3), 9).content())
        );
        heads.forget([1]);
        assert_eq!(heads.unknown(&batch), vec![1]);
    }
}
