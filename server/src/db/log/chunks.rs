//! The log's chunks: a compact copy of a device's entries, so a long job is read as a few
//! megabytes of blobs rather than hundreds of thousands of rows.
//!
//! A chunk holds every entry of one device with an id in `[first_id, last_id]`, each one
//! written as a [`Step`] from the entry before it with `postcard` (integers as varints,
//! signed ones zigzagged): the id's rise, the clock's change off the last interval, the
//! seq's change and each count's change. A sample like the one before it takes about
//! eight bytes; anything else is written whole but for its id and clock. The rows stay
//! the record: a chunk is only ever a copy of rows already in the same transaction.

use super::{Entry, Kind, NewEntry, SLOTS};
use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::HashMap;
use wheelgrid_core::units::Key;

/// How many entries a chunk holds before it is stored: about 10 KB of samples, so the
/// builders hold little and a ten-hour job (360,000 entries) is some 350 chunks.
pub const CHUNK_ENTRIES: u32 = 1024;

/// Why an entry could not be written into a chunk, or a chunk read back.
#[derive(Debug, thiserror::Error)]
pub(super) enum ChunkError {
    /// The bytes are not a chunk postcard can read.
    #[error("chunk encoding: {0}")]
    Postcard(#[from] postcard::Error),
    /// The bytes read, but not as a chunk of the ids and count it is stored with.
    #[error("chunk: {0}")]
    Corrupt(&'static str),
}

/// A chunk as stored: its range, how many entries it holds, and their bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Chunk {
    /// The device.
    pub(super) device_id: i64,
    /// The lowest id it covers: every entry of the device from here to `last_id` is in it.
    pub(super) first_id: i64,
    /// The highest id it covers, its last entry's.
    pub(super) last_id: i64,
    /// How many entries it holds.
    pub(super) entries: u32,
    /// The entries, as [`Step`]s.
    pub(super) data: Vec<u8>,
}

impl Chunk {
    /// Whether `rows`, the device's rows in the chunk's range as the writer's transaction
    /// counts them, are exactly its entries: when another writer stored rows there, they
    /// are not, and the chunk is dropped (said at debug level).
    pub(super) fn holds_all(&self, rows: i64) -> bool {
        let all = rows == i64::from(self.entries);
        if !all {
            tracing::debug!(
                device_id = self.device_id,
                rows,
                entries = self.entries,
                "a log chunk dropped: its rows are not all its entries"
            );
        }
        all
    }
}

/// What both the writer and the reader of a chunk know of the entries before the next:
/// each step is written as a change from it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Track {
    /// The id before (at first, one below the chunk's first id).
    id: i64,
    /// The boot before.
    boot_id: Option<i64>,
    /// The seq before.
    seq: Option<i64>,
    /// The clock before.
    t_ms: i64,
    /// The clock's change before: the next one is written off it.
    interval: i64,
    /// Each slot's latest count, 0 until a sample holds one.
    counts: [i64; SLOTS],
}

/// How a controller result is written: its three common values by a tag alone.
#[derive(Debug, Serialize, Deserialize)]
enum Controller<'a> {
    /// `None`: the command the server computed.
    Computed,
    /// `held`.
    Held,
    /// `unchanged`.
    Unchanged,
    /// Anything else (a command as JSON), whole.
    Text(&'a str),
}

impl<'a> Controller<'a> {
    /// The tag of a stored value.
    fn of(value: Option<&'a str>) -> Controller<'a> {
        match value {
            None => Controller::Computed,
            Some("held") => Controller::Held,
            Some("unchanged") => Controller::Unchanged,
            Some(text) => Controller::Text(text),
        }
    }

    /// The stored value of a tag.
    fn value(&self) -> Option<&'a str> {
        match self {
            Controller::Computed => None,
            Controller::Held => Some("held"),
            Controller::Unchanged => Some("unchanged"),
            Controller::Text(text) => Some(text),
        }
    }

    /// Puts the stored value of a tag in `slot`, in the string it holds when it has one.
    fn store(&self, slot: &mut Option<String>) {
        match (self.value(), slot) {
            (None, slot) => *slot = None,
            (Some(value), Some(text)) => {
                text.clear();
                text.push_str(value);
            }
            (Some(value), slot) => *slot = Some(value.to_string()),
        }
    }
}

/// The changes of the leading counts of a sample (its first `len` slots, each holding a
/// count), from each slot's latest; written as a length and that many varints, with no
/// allocation either way.
#[derive(Debug, Default)]
struct Deltas {
    /// How many slots.
    len: usize,
    /// Their changes.
    values: [i64; SLOTS],
}

impl Serialize for Deltas {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(self.len))?;
        for v in &self.values[..self.len] {
            seq.serialize_element(v)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Deltas {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Deltas, D::Error> {
        /// Reads the changes into a fixed array, refusing more than there are slots.
        struct Reader;
        impl<'de> Visitor<'de> for Reader {
            type Value = Deltas;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "at most {SLOTS} count changes")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Deltas, A::Error> {
                let mut deltas = Deltas::default();
                while let Some(v) = seq.next_element::<i64>()? {
                    let Some(slot) = deltas.values.get_mut(deltas.len) else {
                        return Err(de::Error::invalid_length(deltas.len + 1, &self));
                    };
                    *slot = v;
                    deltas.len += 1;
                }
                Ok(deltas)
            }
        }
        deserializer.deserialize_seq(Reader)
    }
}

/// One entry, as written in a chunk.
#[derive(Debug, Serialize, Deserialize)]
enum Step<'a> {
    /// A sample of the boot before, with a seq as the entry before had one, whose counts
    /// fill its leading slots: everything as a change.
    Sample {
        /// The id's rise.
        rise: u64,
        /// The clock's change, less the change before.
        t: i64,
        /// The seq's change.
        seq: i64,
        /// The counts' changes.
        counts: Deltas,
        /// The controller's result.
        #[serde(borrow)]
        controller: Controller<'a>,
    },
    /// Any other entry: whole, but for its id and clock.
    Other {
        /// The id's rise.
        rise: u64,
        /// The clock's change, less the change before.
        t: i64,
        /// Its kind's code.
        kind: u8,
        /// The boot.
        boot_id: Option<i64>,
        /// The seq.
        seq: Option<i64>,
        /// The key's name.
        key: Option<&'a str>,
        /// The counts.
        counts: [Option<u32>; SLOTS],
        /// The office's or cab page's id of a key.
        press_id: Option<&'a str>,
        /// The controller's result.
        #[serde(borrow)]
        controller: Controller<'a>,
    },
}

/// How many leading slots hold a count, when every one after them holds none.
fn leading(counts: &[Option<u32>; SLOTS]) -> Option<usize> {
    let len = counts.iter().take_while(|c| c.is_some()).count();
    counts[len..].iter().all(Option::is_none).then_some(len)
}

/// A chunk being written, as its device's entries are stored: at most
/// [`CHUNK_ENTRIES`] entries of some 8 bytes each.
#[derive(Debug, Clone)]
pub(super) struct Builder {
    /// The device.
    device_id: i64,
    /// The lowest id it covers.
    first_id: i64,
    /// How many entries it holds.
    entries: u32,
    /// Their bytes.
    data: Vec<u8>,
    /// One step's bytes, before they join `data`.
    scratch: Vec<u8>,
    /// What the next entry is written from.
    track: Track,
}

impl Builder {
    /// An empty chunk of a device's entries from `first_id` on.
    pub(super) fn new(device_id: i64, first_id: i64) -> Builder {
        Builder {
            device_id,
            first_id,
            entries: 0,
            data: Vec::with_capacity(CHUNK_ENTRIES as usize * 10),
            scratch: Vec::new(),
            track: Track {
                id: first_id.saturating_sub(1),
                ..Track::default()
            },
        }
    }

    /// How many entries it holds.
    pub(super) fn entries(&self) -> u32 {
        self.entries
    }

    /// Writes the device's next entry, whose id must be above the one before. On an
    /// error the builder is as it was.
    pub(super) fn push(&mut self, e: &Entry) -> Result<(), ChunkError> {
        let track = &self.track;
        let rise =
            e.id.checked_sub(track.id)
                .and_then(|r| u64::try_from(r).ok())
                .filter(|&r| r > 0)
                .ok_or(ChunkError::Corrupt("ids do not rise"))?;
        let t_ms = i64::try_from(e.t_ms).map_err(|_| ChunkError::Corrupt("a clock past i64"))?;
        let seq = e
            .seq
            .map(i64::try_from)
            .transpose()
            .map_err(|_| ChunkError::Corrupt("a seq past i64"))?;
        let change = t_ms.wrapping_sub(track.t_ms);
        let t = change.wrapping_sub(track.interval);
        let controller = Controller::of(e.controller.as_deref());
        // A sample as a bridge sends it: of the boot before, with nothing of a key.
        let plain = e.boot_id == track.boot_id && e.key.is_none() && e.press_id.is_none();
        let step = match (e.kind, leading(&e.counts), seq, track.seq) {
            (Kind::Sample, Some(len), Some(seq), Some(before)) if plain => {
                let mut counts = Deltas {
                    len,
                    ..Deltas::default()
                };
                for (i, d) in counts.values.iter_mut().take(len).enumerate() {
                    *d = i64::from(e.counts[i].unwrap_or(0)) - track.counts[i];
                }
                Step::Sample {
                    rise,
                    t,
                    seq: seq.wrapping_sub(before),
                    counts,
                    controller,
                }
            }
            _ => Step::Other {
                rise,
                t,
                kind: e.kind.code() as u8,
                boot_id: e.boot_id,
                seq,
                key: e.key.map(Key::as_str),
                counts: e.counts,
                press_id: e.press_id.as_deref(),
                controller,
            },
        };
        let mut scratch = postcard::to_extend(&step, std::mem::take(&mut self.scratch))?;
        self.data.extend_from_slice(&scratch);
        scratch.clear();
        self.scratch = scratch;
        self.track.advance(e, t_ms, seq, change);
        self.entries += 1;
        Ok(())
    }

    /// The chunk written so far.
    pub(super) fn finish(self) -> Chunk {
        Chunk {
            device_id: self.device_id,
            first_id: self.first_id,
            last_id: self.track.id,
            entries: self.entries,
            data: self.data,
        }
    }
}

impl Track {
    /// What is known after entry `e`.
    fn advance(&mut self, e: &Entry, t_ms: i64, seq: Option<i64>, change: i64) {
        self.id = e.id;
        self.boot_id = e.boot_id;
        self.seq = seq;
        self.t_ms = t_ms;
        self.interval = change;
        if e.kind == Kind::Sample {
            for (slot, count) in self.counts.iter_mut().zip(&e.counts) {
                if let Some(c) = count {
                    *slot = i64::from(*c);
                }
            }
        }
    }
}

/// Reads a chunk's entries into `out` (emptied first), in id order, with the counts of
/// slots from `slots` on left out, as a scan of the rows reads only the slots the
/// device's boots use. Fails on bytes that are not exactly the chunk it is stored as.
///
/// The entries are written over those `out` holds, so a scan that reads chunk after chunk
/// into the same vector moves no entry and allocates nothing for a sample.
pub(super) fn decode(chunk: &Chunk, slots: usize, out: &mut Vec<Entry>) -> Result<(), ChunkError> {
    let entries = chunk.entries as usize;
    // Every step takes a byte at least: a count past the bytes is not of this chunk.
    if entries > chunk.data.len() {
        return Err(ChunkError::Corrupt("more entries than bytes"));
    }
    out.resize_with(entries, blank);
    let mut track = Track {
        id: chunk.first_id.saturating_sub(1),
        ..Track::default()
    };
    let mut rest = chunk.data.as_slice();
    for e in out.iter_mut() {
        let (step, after) = match sample_step(rest) {
            Some(read) => read,
            None => postcard::take_from_bytes::<Step>(rest)?,
        };
        rest = after;
        track.read(step, e)?;
        let change = (e.t_ms as i64).wrapping_sub(track.t_ms);
        let seq = e.seq.map(|s| s as i64);
        track.advance(e, e.t_ms as i64, seq, change);
    }
    // An empty chunk is never stored: one read as empty would hide its range's rows.
    let in_range = out
        .first()
        .is_some_and(|e| e.id >= chunk.first_id && track.id == chunk.last_id);
    if !rest.is_empty() || !in_range {
        return Err(ChunkError::Corrupt("not the entries it is stored with"));
    }
    if slots < SLOTS {
        for e in out.iter_mut().filter(|e| e.kind == Kind::Sample) {
            e.counts[slots..].fill(None);
        }
    }
    Ok(())
}

/// An entry to write a decoded one over.
fn blank() -> Entry {
    Entry {
        id: 0,
        boot_id: None,
        seq: None,
        t_ms: 0,
        kind: Kind::Rejected,
        key: None,
        counts: [None; SLOTS],
        press_id: None,
        controller: None,
    }
}

/// The next step when it is a [`Step::Sample`] written the way postcard writes one and
/// its controller is a tag alone, read without serde (most of a chunk): `None` for
/// anything else, which postcard then reads, so both read every step alike.
fn sample_step(bytes: &[u8]) -> Option<(Step<'_>, &[u8])> {
    let (&0, mut rest) = bytes.split_first()? else {
        return None;
    };
    let rise = varint(&mut rest)?;
    let t = zigzag(varint(&mut rest)?);
    let seq = zigzag(varint(&mut rest)?);
    let mut counts = Deltas {
        len: usize::try_from(varint(&mut rest)?).ok()?,
        ..Deltas::default()
    };
    for v in counts.values.get_mut(..counts.len)? {
        *v = zigzag(varint(&mut rest)?);
    }
    let (tag, rest) = rest.split_first()?;
    let controller = match tag {
        0 => Controller::Computed,
        1 => Controller::Held,
        2 => Controller::Unchanged,
        _ => return None,
    };
    let step = Step::Sample {
        rise,
        t,
        seq,
        counts,
        controller,
    };
    Some((step, rest))
}

/// A varint of at most nine bytes (63 bits), as postcard writes an integer; `None` for a
/// longer one, left to postcard.
fn varint(bytes: &mut &[u8]) -> Option<u64> {
    let mut value = 0u64;
    for i in 0..9 {
        let (&byte, rest) = bytes.split_first()?;
        *bytes = rest;
        value |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Some(value);
        }
    }
    None
}

/// A signed integer from its zigzag varint, as postcard writes it.
fn zigzag(n: u64) -> i64 {
    ((n >> 1) as i64) ^ -((n & 1) as i64)
}

impl Track {
    /// Writes over `e` the entry a step written from here stands for.
    fn read(&self, step: Step, e: &mut Entry) -> Result<(), ChunkError> {
        let (rise, t) = match &step {
            Step::Sample { rise, t, .. } | Step::Other { rise, t, .. } => (*rise, *t),
        };
        let id = i64::try_from(rise)
            .ok()
            .and_then(|r| self.id.checked_add(r))
            .filter(|_| rise > 0)
            .ok_or(ChunkError::Corrupt("ids do not rise"))?;
        let t_ms = self.t_ms.wrapping_add(self.interval.wrapping_add(t));
        let t_ms = u64::try_from(t_ms).map_err(|_| ChunkError::Corrupt("a clock below 0"))?;
        let unsigned = |s: i64| u64::try_from(s).map_err(|_| ChunkError::Corrupt("a seq below 0"));
        match step {
            Step::Sample {
                seq,
                counts,
                controller,
                ..
            } => {
                let before = self.seq.ok_or(ChunkError::Corrupt("a seq from none"))?;
                let mut whole = [None; SLOTS];
                for (i, d) in counts.values.iter().take(counts.len).enumerate() {
                    let c = self.counts[i].wrapping_add(*d);
                    whole[i] = Some(
                        u32::try_from(c).map_err(|_| ChunkError::Corrupt("a count past u32"))?,
                    );
                }
                e.id = id;
                e.boot_id = self.boot_id;
                e.seq = Some(unsigned(before.wrapping_add(seq))?);
                e.t_ms = t_ms;
                e.kind = Kind::Sample;
                e.key = None;
                e.counts = whole;
                e.press_id = None;
                controller.store(&mut e.controller);
            }
            Step::Other {
                kind,
                boot_id,
                seq,
                key,
                counts,
                press_id,
                controller,
                ..
            } => {
                *e = Entry {
                    id,
                    boot_id,
                    seq: seq.map(unsigned).transpose()?,
                    t_ms,
                    kind: Kind::of_code(i64::from(kind)).ok_or(ChunkError::Corrupt("a kind"))?,
                    key: key
                        .map(|k| Key::from_name(k).ok_or(ChunkError::Corrupt("a key")))
                        .transpose()?,
                    counts,
                    press_id: press_id.map(str::to_string),
                    controller: controller.value().map(str::to_string),
                }
            }
        }
        Ok(())
    }
}

/// A log writer's chunks being written, one per device it stores entries of: each holds
/// at most [`CHUNK_ENTRIES`] entries, some 10 KB, before it is stored and a new one
/// begins. Only a copy: one dropped means its entries are read from their rows.
#[derive(Debug, Default)]
pub(super) struct Builders(HashMap<i64, Builder>);

impl Builders {
    /// Whether storing `entries` could fill a chunk (so its insert must share their
    /// transaction).
    pub(super) fn fills(&self, entries: &[NewEntry]) -> bool {
        let mut added: HashMap<i64, u32> = HashMap::new();
        entries.iter().any(|e| {
            let n = added
                .entry(e.device_id)
                .or_insert_with(|| self.0.get(&e.device_id).map_or(0, Builder::entries));
            *n += 1;
            *n >= CHUNK_ENTRIES
        })
    }

    /// Writes stored entries (with the ids they got) into their devices' chunks; answers
    /// the chunks they filled, each device's next chunk beginning right after its last.
    /// An entry that cannot be written drops its device's chunk.
    pub(super) fn extend(&mut self, entries: &[NewEntry], ids: &[i64]) -> Vec<Chunk> {
        let mut full = Vec::new();
        if entries.len() != ids.len() {
            self.forget_batch(entries);
            return full;
        }
        for (e, &id) in entries.iter().zip(ids) {
            let builder = self
                .0
                .entry(e.device_id)
                .or_insert_with(|| Builder::new(e.device_id, id));
            if let Err(err) = builder.push(&Entry::stored(id, e)) {
                tracing::debug!(device_id = e.device_id, id, error = %err, "a log chunk dropped");
                self.0.remove(&e.device_id);
                continue;
            }
            if builder.entries() >= CHUNK_ENTRIES {
                let chunk =
                    std::mem::replace(builder, Builder::new(e.device_id, id.saturating_add(1)))
                        .finish();
                full.push(chunk);
            }
        }
        full
    }

    /// Drops a device's chunk being written.
    pub(super) fn forget(&mut self, device_id: i64) {
        self.0.remove(&device_id);
    }

    /// How many entries a device's chunk being written holds, if there is one.
    #[cfg(test)]
    pub(super) fn entries_of(&self, device_id: i64) -> Option<u32> {
        self.0.get(&device_id).map(Builder::entries)
    }

    /// Drops the chunks of every device in a batch.
    pub(super) fn forget_batch(&mut self, entries: &[NewEntry]) {
        for e in entries {
            self.0.remove(&e.device_id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Any entry but its id, with the id's rise from the entry before: one in four is a
    /// sample shaped as a bridge's (one boot, a seq, leading counts), so the compact step
    /// is taken as often as the whole one.
    fn any_entry() -> impl Strategy<Value = (u8, Entry)> {
        let counts = proptest::array::uniform8(proptest::option::of(any::<u32>()));
        let controller = prop_oneof![
            Just(None),
            Just(Some("held".to_string())),
            Just(Some("unchanged".to_string())),
            Just(Some("held ".to_string())),
            ".{0,30}".prop_map(Some),
        ];
        (
            (1u8..=3, proptest::option::of(0i64..4), 0u8..8),
            proptest::option::of(0u64..=i64::MAX as u64),
            0u64..=i64::MAX as u64,
            proptest::option::of(0usize..Key::ALL.len()),
            counts,
            proptest::option::of(".{0,12}"),
            controller,
            1u8..=255,
        )
            .prop_map(
                |((kind, boot_id, shape), seq, t_ms, key, counts, press_id, controller, rise)| {
                    let mut e = Entry {
                        id: 0,
                        boot_id,
                        seq,
                        t_ms,
                        kind: Kind::of_code(i64::from(kind)).unwrap_or(Kind::Sample),
                        key: key.map(|k| Key::ALL[k]),
                        counts,
                        press_id,
                        controller,
                    };
                    if shape < 4 {
                        e.kind = Kind::Sample;
                        e.boot_id = Some(1);
                        e.seq = Some(e.seq.unwrap_or(0) % 1000 + u64::from(shape));
                        let len = usize::from(shape) * 2;
                        for (i, c) in e.counts.iter_mut().enumerate() {
                            *c = if i < len { c.or(Some(7)) } else { None };
                        }
                    }
                    (rise, e)
                },
            )
    }

    proptest! {
        #[test]
        fn any_entries_come_back_exactly(
            start in -5i64..1_000_000,
            entries in proptest::collection::vec(any_entry(), 1..60),
        ) {
            let mut builder = Builder::new(9, start);
            let mut id = start - 1;
            let mut written = Vec::new();
            for (rise, mut e) in entries {
                id += i64::from(rise);
                e.id = id;
                builder.push(&e).expect("written");
                written.push(e);
            }
            let chunk = builder.finish();
            prop_assert_eq!(chunk.entries as usize, written.len());
            let mut read = Vec::new();
            decode(&chunk, SLOTS, &mut read).expect("read");
            prop_assert_eq!(&read, &written);
            // Read again over entries of another chunk, as a scan reuses its vector.
            let mut again = stream(1500);
            decode(&chunk, SLOTS, &mut again).expect("read over others");
            prop_assert_eq!(again, written);
        }

        #[test]
        fn a_sample_read_without_serde_is_read_as_postcard_reads_it(
            bytes in proptest::collection::vec(
                prop_oneof![0u8..4, 0x7eu8..0x82, any::<u8>()],
                0..40,
            ),
        ) {
            let mut bytes = bytes;
            bytes.insert(0, 0);
            if let Some((step, rest)) = sample_step(&bytes) {
                let (by_serde, after) = postcard::take_from_bytes::<Step>(&bytes)
                    .expect("postcard reads what the fast path reads");
                prop_assert_eq!(format!("{step:?}"), format!("{by_serde:?}"));
                prop_assert_eq!(rest.len(), after.len());
            }
        }

        #[test]
        fn damaged_bytes_are_an_error_or_some_entries_never_a_panic(
            entries in proptest::collection::vec(any_entry(), 1..20),
            at in any::<prop::sample::Index>(),
            byte in any::<u8>(),
        ) {
            let mut builder = Builder::new(1, 1);
            let mut id = 0;
            for (rise, mut e) in entries {
                id += i64::from(rise);
                e.id = id;
                builder.push(&e).expect("written");
            }
            let mut chunk = builder.finish();
            let i = at.index(chunk.data.len());
            chunk.data[i] = byte;
            let mut read = Vec::new();
            if decode(&chunk, SLOTS, &mut read).is_ok() {
                prop_assert_eq!(read.len(), chunk.entries as usize);
            }
        }
    }

    /// A ten-hour job's stream as a bridge sends it: a sample every 100 ms with an
    /// encoder and a proximity count, a key now and then.
    fn stream(n: i64) -> Vec<Entry> {
        let (mut encoder, mut proximity) = (0u32, 0u32);
        (1..=n)
            .map(|i| {
                let jitter = [0, 1, 0, 2, 1, 0, 0, 3][(i % 8) as usize];
                encoder += 180 + jitter;
                proximity += 14 + jitter / 2;
                let mut counts = [None; SLOTS];
                counts[0] = Some(encoder);
                counts[1] = Some(proximity);
                let key = i % 500 == 0;
                Entry {
                    id: i,
                    boot_id: Some(3),
                    seq: Some(i as u64),
                    t_ms: 1_700_000_000_000 + i as u64 * 100 + jitter as u64,
                    kind: if key { Kind::Key } else { Kind::Sample },
                    key: key.then_some(Key::PassEnd),
                    counts: if key { [None; SLOTS] } else { counts },
                    press_id: None,
                    controller: (i % 3 == 0).then(|| "unchanged".to_string()),
                }
            })
            .collect()
    }

    #[test]
    fn a_sample_takes_a_few_bytes() {
        let entries = stream(i64::from(CHUNK_ENTRIES));
        let mut builder = Builder::new(1, 1);
        for e in &entries {
            builder.push(e).expect("written");
        }
        let chunk = builder.finish();
        let per = chunk.data.len() as f64 / f64::from(chunk.entries);
        println!("{per:.2} bytes an entry");
        assert!(per < 12.0, "{per:.1} bytes an entry");
        assert!(per > 3.0, "{per:.1} bytes an entry: is everything written?");
        let mut read = Vec::new();
        decode(&chunk, SLOTS, &mut read).expect("read");
        assert_eq!(read, entries);
    }

    #[test]
    fn counts_past_the_slots_read_are_left_out_as_the_rows_leave_them() {
        let mut entries = stream(3);
        entries[1].counts[5] = Some(4);
        let mut builder = Builder::new(1, 1);
        for e in &entries {
            builder.push(e).expect("written");
        }
        let mut read = Vec::new();
        decode(&builder.finish(), 2, &mut read).expect("read");
        assert_eq!(
            read[1].counts[..3],
            [entries[1].counts[0], entries[1].counts[1], None]
        );
        assert_eq!(read[1].counts[5], None);
    }

    #[test]
    fn entries_that_do_not_rise_or_do_not_fit_are_refused_and_the_chunk_is_kept() {
        let entries = stream(2);
        let mut builder = Builder::new(1, 1);
        builder.push(&entries[0]).expect("written");
        let kept = builder.clone().finish();
        assert!(builder.push(&entries[0]).is_err(), "the same id twice");
        let mut late = entries[1].clone();
        late.t_ms = u64::MAX;
        assert!(builder.push(&late).is_err(), "a clock past i64");
        assert_eq!(builder.clone().finish(), kept);
        builder.push(&entries[1]).expect("written");
        let mut read = Vec::new();
        decode(&builder.finish(), SLOTS, &mut read).expect("read");
        assert_eq!(read, entries);
    }

    #[test]
    fn a_chunk_read_against_other_ids_or_counts_is_an_error() {
        let mut builder = Builder::new(1, 1);
        for e in &stream(10) {
            builder.push(e).expect("written");
        }
        let chunk = builder.finish();
        let mut read = Vec::new();
        for wrong in [
            Chunk {
                entries: 9,
                ..chunk.clone()
            },
            Chunk {
                entries: 11,
                ..chunk.clone()
            },
            Chunk {
                last_id: 11,
                ..chunk.clone()
            },
            Chunk {
                data: chunk.data[..chunk.data.len() - 1].to_vec(),
                ..chunk.clone()
            },
        ] {
            assert!(decode(&wrong, SLOTS, &mut read).is_err(), "{wrong:?}");
        }
        decode(&chunk, SLOTS, &mut read).expect("the right one reads");
        let empty = Builder::new(1, 5).finish();
        assert!(decode(&empty, SLOTS, &mut read).is_err(), "an empty chunk");
    }
}
