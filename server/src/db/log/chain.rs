//! The log's chain (docs/method.md, "The chain"): every row a log writer stores carries
//! `hash`, the SHA-256 of the hash of the device's row before it and of the row's own
//! content, so a row changed, removed or put in between in the database shows.
//!
//! A row's content is its columns as stored, written as one JSON array in the order
//! [`COLUMNS`] names them, exactly as SQLite's `json_array()` writes them (integers,
//! strings and nulls only): `[device_id,boot_id,seq,t_ms,kind,key,c0,…,c7,note,
//! controller,received_ms]`. Its hash is `sha256(prev + "\n" + content)`, stored as its
//! 32 bytes, where `prev` is the hash of the device's row before it in lowercase hex, or empty for the first
//! row of a device's chain (its first row, or its first after rows stored before the
//! chain began, which have none). So, by hand:
//!
//! ```text
//! sqlite3 wheelgrid.db "SELECT lower(hex(hash)), json_array(device_id, boot_id, seq, t_ms, kind, key, \
//!   c0, c1, c2, c3, c4, c5, c6, c7, note, controller, received_ms) FROM device_log \
//!   WHERE device_id = 1 ORDER BY id"
//! printf '%s\n%s' "$hash_of_the_row_before" "$content" | sha256sum
//! ```

use super::{Kind, NewEntry, SLOTS, seq_value};
use rustc_hash::FxHashMap;
use sha2::{Digest, Sha256};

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
        let r = Columns::of(e, now);
        Stored {
            device_id: r.device_id,
            boot_id: r.boot_id,
            seq: r.seq,
            t_ms: r.t_ms,
            kind: r.kind,
            key: r.key.map(str::to_string),
            counts: r.counts,
            note: r.note.map(str::to_string),
            controller: r.controller.map(str::to_string),
            received_ms: r.received_ms,
        }
    }

    /// Its content, the JSON array the hash covers.
    pub fn content(&self) -> String {
        let mut out = Vec::with_capacity(96);
        Columns {
            device_id: self.device_id,
            boot_id: self.boot_id,
            seq: self.seq,
            t_ms: self.t_ms,
            kind: self.kind,
            key: self.key.as_deref(),
            counts: self.counts,
            note: self.note.as_deref(),
            controller: self.controller.as_deref(),
            received_ms: self.received_ms,
        }
        .write(&mut out);
        String::from_utf8_lossy(&out).into_owned()
    }
}

/// A row's columns as stored, borrowed: what the writer hashes without copying a text.
#[derive(Debug, Clone, Copy)]
struct Columns<'a> {
    device_id: i64,
    boot_id: Option<i64>,
    seq: Option<i64>,
    t_ms: i64,
    kind: i64,
    key: Option<&'a str>,
    counts: [Option<i64>; SLOTS],
    note: Option<&'a str>,
    controller: Option<&'a str>,
    received_ms: i64,
}

impl<'a> Columns<'a> {
    /// What the log writer stores of `e` at `now` (a key and a note only on a key or a
    /// rejected frame, counts only on a sample).
    fn of(e: &'a NewEntry, now: i64) -> Columns<'a> {
        let sample = e.kind == Kind::Sample;
        let mut counts = [None; SLOTS];
        if sample {
            for (to, from) in counts.iter_mut().zip(e.counts) {
                *to = from.map(i64::from);
            }
        }
        Columns {
            device_id: e.device_id,
            boot_id: e.boot_id,
            seq: seq_value(e.seq),
            t_ms: e.t_ms as i64,
            kind: e.kind.code(),
            key: e.key.filter(|_| !sample).map(|k| k.as_str()),
            counts,
            note: e.note.as_deref().filter(|_| !sample),
            controller: e.controller.as_deref(),
            received_ms: now,
        }
    }

    /// Writes the content into `out`: `[a,b,…]`, as SQLite's `json_array()` writes it.
    fn write(&self, out: &mut Vec<u8>) {
        out.clear();
        out.push(b'[');
        let mut ints = itoa::Buffer::new();
        let mut int = |out: &mut Vec<u8>, v: Option<i64>| match v {
            Some(v) => out.extend_from_slice(ints.format(v).as_bytes()),
            None => out.extend_from_slice(b"null"),
        };
        // serde_json escapes a string as SQLite's json_quote does: `"` and `\`, and
        // control characters as \b \t \n \f \r or \u00xx.
        let text = |out: &mut Vec<u8>, v: Option<&str>| match v {
            Some(v) => {
                if serde_json::to_writer(&mut *out, v).is_err() {
                    out.extend_from_slice(b"null");
                }
            }
            None => out.extend_from_slice(b"null"),
        };
        int(out, Some(self.device_id));
        out.push(b',');
        int(out, self.boot_id);
        out.push(b',');
        int(out, self.seq);
        out.push(b',');
        int(out, Some(self.t_ms));
        out.push(b',');
        int(out, Some(self.kind));
        out.push(b',');
        text(out, self.key);
        for c in self.counts {
            out.push(b',');
            int(out, c);
        }
        out.push(b',');
        text(out, self.note);
        out.push(b',');
        text(out, self.controller);
        out.push(b',');
        int(out, Some(self.received_ms));
        out.push(b']');
    }
}

/// A hash as stored: 64 lowercase hex digits.
pub type Hex = [u8; 64];

/// The hex digits of `bytes`, into `out` (twice its length).
fn hex_into(bytes: &[u8], out: &mut [u8]) {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    for (b, pair) in bytes.iter().zip(out.chunks_exact_mut(2)) {
        pair[0] = DIGITS[usize::from(b >> 4)];
        pair[1] = DIGITS[usize::from(b & 15)];
    }
}

/// A hash's 32 bytes, as a log row stores it.
pub type Hash = [u8; 32];

/// `sha256(prev + "\n" + content)`, `prev` in hex.
fn link_bytes(prev: Option<&[u8]>, content: &[u8]) -> Hash {
    let mut hasher = Sha256::new();
    hasher.update(prev.unwrap_or(b""));
    hasher.update(b"\n");
    hasher.update(content);
    hasher.finalize().into()
}

/// `sha256(prev + "\n" + content)` in lowercase hex: an entry's hash after `prev` (empty
/// for the first of a chain).
pub fn link(prev: Option<&str>, content: &str) -> String {
    hex(&link_bytes(prev.map(str::as_bytes), content.as_bytes()))
}

/// Lowercase hex.
pub fn hex(bytes: &[u8]) -> String {
    let mut out = vec![0u8; bytes.len() * 2];
    hex_into(bytes, &mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// The log writer's chain heads: each device's latest hash, as it stored it. A device not
/// here is read from the database before its next row is stored (at start, and after
/// [`Heads::forget`]: a failed batch, or another server having stored its rows).
#[derive(Debug, Default)]
pub(super) struct Heads {
    /// By device id: a few multiplications a lookup, where the default hasher's keyed
    /// SipHash was a share of the chain's price on the live path.
    heads: FxHashMap<i64, Option<Hex>>,
    /// The content being hashed, kept between rows.
    content: Vec<u8>,
}

impl Heads {
    /// The devices of `entries` whose head is not known.
    pub(super) fn unknown(&self, entries: &[NewEntry]) -> Vec<i64> {
        let mut out: Vec<i64> = entries
            .iter()
            .map(|e| e.device_id)
            .filter(|d| !self.heads.contains_key(d))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Takes a device's head as read from the database (a hash that is not 32 bytes was
    /// changed there: the chain goes on from none, and `verify` reports the break).
    pub(super) fn learn(&mut self, device_id: i64, hash: Option<Vec<u8>>) {
        let head = hash
            .and_then(|h| Hash::try_from(h.as_slice()).ok())
            .map(|h| {
                let mut hex = [0u8; 64];
                hex_into(&h, &mut hex);
                hex
            });
        self.heads.insert(device_id, head);
    }

    /// Each entry's hash, stored at `now`, each device's head moved on to its last entry.
    /// The batch may yet fail: then [`Heads::forget`] its devices, whose heads are read
    /// again. Every device of `entries` must be known ([`Heads::unknown`]).
    pub(super) fn link_batch(&mut self, entries: &[NewEntry], now: i64) -> Vec<Option<Hash>> {
        let mut hashes = Vec::with_capacity(entries.len());
        for e in entries {
            let head = self.heads.entry(e.device_id).or_default();
            Columns::of(e, now).write(&mut self.content);
            let hash = link_bytes(head.as_ref().map(|h| &h[..]), &self.content);
            let mut hex = [0u8; 64];
            hex_into(&hash, &mut hex);
            *head = Some(hex);
            hashes.push(Some(hash));
        }
        hashes
    }

    /// Drops what is known of `devices`, read again before their next rows.
    pub(super) fn forget(&mut self, devices: impl IntoIterator<Item = i64>) {
        for d in devices {
            self.heads.remove(&d);
        }
    }
}

/// The hash of a device's latest row in hex (`None` when it has none, or the row was
/// stored before the chain began), on the database of `db`.
pub(super) fn head(db: &super::LogDb, device_id: i64) -> super::LogResult<Option<Vec<u8>>> {
    let sql = format!(
        "SELECT {} FROM device_log WHERE device_id = $1 ORDER BY id DESC LIMIT 1",
        hex_column(db)
    );
    let hex = db
        .row(&sql, &[device_id.into()])?
        .map(|r| r.opt_text(0))
        .transpose()?
        .flatten();
    Ok(hex.and_then(|h| from_hex(&h)))
}

/// `hash` as lowercase hex, in the SQL of `db`'s database.
fn hex_column(db: &super::LogDb) -> &'static str {
    if db.is_postgres() {
        "encode(hash, 'hex')"
    } else {
        "NULLIF(lower(hex(hash)), '')"
    }
}

/// The bytes of lowercase or uppercase hex digits.
fn from_hex(hex: &str) -> Option<Vec<u8>> {
    if !hex.len().is_multiple_of(2) {
        return None;
    }
    (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok())
        .collect()
}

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
        "SELECT id, {COLUMNS}, {} FROM device_log WHERE device_id = $1 AND id > $2 \
         ORDER BY id LIMIT $3",
        hex_column(db)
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
        let content = |e: &NewEntry| Stored::of(e, 9).content();
        let batch = [e(1, 1), e(2, 1), e(1, 2)];
        assert_eq!(heads.unknown(&batch), vec![1, 2]);
        heads.learn(1, Some(vec![0xff; 32]));
        heads.learn(2, None);
        let hashes: Vec<String> = heads
            .link_batch(&batch, 9)
            .into_iter()
            .map(|h| hex(&h.expect("chained")))
            .collect();
        let first = link(Some(&"f".repeat(64)), &content(&batch[0]));
        assert_eq!(hashes[0], first);
        assert_eq!(hashes[1], link(None, &content(&batch[1])));
        assert_eq!(hashes[2], link(Some(&first), &content(&batch[2])));
        // The heads moved on to the batch's last rows.
        assert!(heads.unknown(&batch).is_empty());
        let next = heads.link_batch(&[e(1, 3)], 9);
        assert_eq!(
            next[0].map(|h| hex(&h)),
            Some(link(Some(&hashes[2]), &content(&e(1, 3))))
        );
        heads.forget([1]);
        assert_eq!(heads.unknown(&batch), vec![1]);
        // A stored hash that is not one starts the chain again.
        heads.learn(1, Some(b"not a hash".to_vec()));
        let fresh = heads.link_batch(&batch[..1], 9);
        assert_eq!(
            fresh[0].map(|h| hex(&h)),
            Some(link(None, &content(&batch[0])))
        );
    }
}
