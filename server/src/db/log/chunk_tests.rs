//! The log's chunks against its rows: what the writer stores as it goes, and that a scan
//! reads the same entries with chunks, without them, across their edges and gaps. Each
//! test runs on a fresh SQLite file, and on a fresh PostgreSQL database too when
//! `WHEELGRID_TEST_POSTGRES` names a server (as the end-to-end suite does).

use super::*;
use crate::db::Db;
use std::time::Duration;
use wheelgrid_core::job::WarningCode;
use wheelgrid_core::units::Key;

/// A fresh database with two devices, and a boot of two sensors for each.
struct Fresh {
    db: Db,
    devices: [i64; 2],
    boots: [i64; 2],
    /// Held for the SQLite file's lifetime.
    _dir: Option<tempfile::TempDir>,
}

/// A new database on the PostgreSQL server the tests run on, if any, named after the
/// test's temporary folder (which no other test shares).
async fn postgres_database(dir: &std::path::Path) -> Option<String> {
    use sqlx::Connection as _;
    let server = std::env::var("WHEELGRID_TEST_POSTGRES").ok()?;
    let server = server.trim_end_matches('/');
    if server.is_empty() {
        return None;
    }
    let folder: String = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .collect();
    let name = format!("wg_log_{}_{folder}", std::process::id());
    let mut admin = sqlx::PgConnection::connect(&format!("{server}/postgres"))
        .await
        .expect("the test PostgreSQL server answers");
    sqlx::Executor::execute(&mut admin, format!("CREATE DATABASE {name}").as_str())
        .await
        .expect("CREATE DATABASE");
    Some(format!("{server}/{name}"))
}

/// Runs `test` on a fresh SQLite database, and on a fresh PostgreSQL one when there is a
/// server to make it on; `test` runs on a thread of its own, as the log writer does.
async fn on_each_database(test: fn(&Fresh)) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let sqlite = format!("sqlite://{}", dir.path().join("log.db").display());
    let postgres = postgres_database(dir.path()).await;
    let mut urls = vec![(sqlite, Some(dir))];
    if let Some(url) = postgres {
        urls.push((url, None));
    }
    for (url, dir) in urls {
        let db = Db::open(&url).await.expect("the database opens");
        let mut devices = [0; 2];
        for (i, d) in devices.iter_mut().enumerate() {
            *d = crate::db::devices::insert(
                &db.write,
                &format!("Tractor {i}"),
                &format!("hash {i}"),
            )
            .await
            .expect("a device")
            .id;
        }
        let done = tokio::task::spawn_blocking(move || {
            let mut log = db.log_writer().expect("the writer");
            let sensors = ["encoder".to_string(), "proximity".to_string()];
            let boots = devices.map(|d| log.open_boot(d, "boot", &sensors).expect("a boot").id);
            let fresh = Fresh {
                db,
                devices,
                boots,
                _dir: dir,
            };
            test(&fresh);
        })
        .await;
        done.expect("the test passes");
    }
}

/// Entry `i` of a device's stream: mostly samples of its boot, with now and then a key,
/// a key pressed from the office, a rejected frame, and controller results of each sort.
fn entry(device_id: i64, boot: i64, i: u64) -> NewEntry {
    let mut counts = [None; SLOTS];
    counts[0] = Some((i * 183) as u32);
    counts[1] = Some((i * 15) as u32);
    let kind = match i % 97 {
        13 | 50 => Kind::Key,
        71 => Kind::Rejected,
        _ => Kind::Sample,
    };
    let office = i % 97 == 50;
    NewEntry {
        device_id,
        boot_id: (!office).then_some(boot),
        seq: (!office).then_some(i),
        t_ms: 1_000 + i * 100,
        kind,
        key: (kind == Kind::Key).then_some(Key::PassEnd),
        counts,
        note: match kind {
            Kind::Key if office => Some(format!("press {i}")),
            Kind::Rejected => Some("a count ran backwards".into()),
            _ => None,
        },
        controller: match i % 5 {
            0 => Some("held".into()),
            1 => Some("unchanged".into()),
            2 => Some(format!("{{\"rate\":{i}}}")),
            _ => None,
        },
    }
}

/// Stores `entries` as one batch; answers them as stored.
fn append(log: &mut LogDb, entries: &[NewEntry]) -> Vec<Entry> {
    let ids = log.append(entries, &[]).expect("stored");
    ids.iter()
        .zip(entries)
        .map(|(&id, e)| Entry::stored(id, e))
        .collect()
}

/// A device's entries from `first` to `last`, as a scan reads them.
fn scanned(log: &LogDb, device_id: i64, first: i64, last: Option<i64>) -> Vec<Entry> {
    let mut out = Vec::new();
    let n = log
        .scan(device_id, first, last, |e| out.push(e.clone()))
        .expect("the log reads");
    assert_eq!(n as usize, out.len());
    out
}

/// The same, read ahead on a thread of its own from another reader
/// ([`LogDb::scan_ahead`]).
fn scanned_ahead(db: &Db, device_id: i64, first: i64, last: Option<i64>) -> Vec<Entry> {
    let mut out = Vec::new();
    let reader = db.log_reader(None).expect("a reader");
    let n = LogDb::scan_ahead(reader, device_id, first, last, |e| out.push(e.clone()))
        .expect("the log reads");
    assert_eq!(n as usize, out.len());
    out
}

/// A device's chunks: first id, last id, entries.
fn chunks_of(log: &LogDb, device_id: i64) -> Vec<(i64, i64, i64)> {
    log.rows(
        "SELECT first_id, last_id, entries FROM log_chunks WHERE device_id = $1 ORDER BY first_id",
        &[device_id.into()],
    )
    .expect("the chunks")
    .iter()
    .map(|r| {
        (
            r.int(0).expect("id"),
            r.int(1).expect("id"),
            r.int(2).expect("count"),
        )
    })
    .collect()
}

/// What the scan of `expected`'s device from `first` to `last` must read.
fn within(expected: &[Entry], first: i64, last: Option<i64>) -> Vec<Entry> {
    let last = last.unwrap_or(i64::MAX);
    expected
        .iter()
        .filter(|e| e.id >= first && e.id <= last)
        .cloned()
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_kind_of_entry_reads_back_from_rows_and_from_chunks_as_stored() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let (device, boot) = (fresh.devices[0], fresh.boots[0]);
        // Fields a row does not keep for the kind: a key's counts, a sample's key and
        // note, a rejected frame's key; and a seq and clock past what a row holds.
        let mut odd = vec![entry(device, boot, 1); 6];
        odd[0].kind = Kind::Key;
        odd[0].key = Some(Key::Pause);
        odd[0].note = Some("press 7".into());
        odd[1].key = Some(Key::PassStart);
        odd[1].note = Some("a sample's note".into());
        odd[2].kind = Kind::Rejected;
        odd[2].key = Some(Key::PassEnd);
        odd[2].note = Some("too fast".into());
        odd[3].seq = Some(u64::MAX);
        odd[4].t_ms = u64::MAX - 3;
        odd[5].boot_id = None;
        odd[5].seq = None;
        odd[5].counts[1] = None;
        let mut batch = odd;
        batch.extend((2..1_100).map(|i| entry(device, boot, i)));
        let expected = append(&mut log, &batch);
        assert_eq!(
            expected[0].counts, [None; SLOTS],
            "a key's counts are not kept"
        );
        assert_eq!(
            (expected[1].key, expected[1].press_id.as_deref()),
            (None, None)
        );
        assert_eq!(expected[2].key, None, "a rejected frame's key is not kept");
        assert_eq!((expected[3].seq, expected[4].t_ms), (None, 0));
        assert_eq!(
            chunks_of(&log, device).len(),
            1,
            "the first 1,024 are a chunk"
        );
        assert_eq!(scanned(&log, device, 0, None), expected, "from the chunk");
        log.execute("DELETE FROM log_chunks", &[])
            .expect("chunks gone");
        assert_eq!(scanned(&log, device, 0, None), expected, "from the rows");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scans_read_the_same_with_and_without_chunks_at_any_range() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let [a, b] = fresh.devices;
        let mut expected = [Vec::new(), Vec::new()];
        // Two devices interleaved, in batches of 300; A's builder dropped once midway.
        for round in 0..12u64 {
            let batch: Vec<NewEntry> = (0..300)
                .map(|k| {
                    let i = round * 300 + k + 1;
                    let d = usize::from(k % 3 == 0);
                    entry(fresh.devices[d], fresh.boots[d], i)
                })
                .collect();
            for (e, new) in append(&mut log, &batch).into_iter().zip(&batch) {
                expected[usize::from(new.device_id == b)].push(e);
            }
            if round == 5 {
                log.forget_device(a);
            }
        }
        let (ea, eb) = (&expected[0], &expected[1]);
        assert_eq!((ea.len(), eb.len()), (2_400, 1_200));
        let chunks = chunks_of(&log, a);
        // A: 1,024 + (1,200 - 1,024 = 176 left when dropped), then 1,200 more from the
        // next batch on: one more chunk.
        assert_eq!(chunks.len(), 2, "{chunks:?}");
        assert_eq!(chunks_of(&log, b).len(), 1);
        let (c0, c1) = (chunks[0], chunks[1]);
        assert_eq!(c0.0, ea[0].id);
        assert!(c1.0 > c0.1 + 1, "a gap between them: {chunks:?}");
        let reader = fresh.db.log_reader(None).expect("a reader");
        let mut ranges = vec![
            (0, None),
            (c0.0, Some(c0.1)),
            (c0.0 + 1, Some(c0.1 - 1)),
            (c0.1, Some(c0.1 + 1)),
            (c0.1 + 1, Some(c1.0 - 1)),
            (c0.0 + 500, Some(c1.0 + 500)),
            (c1.0, None),
            (c1.1, None),
            (c1.1 + 1, None),
            (ea[ea.len() - 1].id + 1, None),
            (c1.0 + 10, Some(c1.0 + 9)),
        ];
        ranges.extend(ea.iter().step_by(97).map(|e| (e.id, Some(e.id + 211))));
        for &(first, last) in &ranges {
            assert_eq!(scanned(&reader, a, first, last), within(ea, first, last), "A {first}..{last:?}");
            assert_eq!(scanned(&reader, b, first, last), within(eb, first, last), "B {first}..{last:?}");
            assert_eq!(
                scanned_ahead(&fresh.db, a, first, last),
                within(ea, first, last),
                "A read ahead {first}..{last:?}"
            );
        }
        // The chunks are what is read where they are: rows changed under them do not show.
        let (from, to) = (c0.0, c1.0 + 10);
        let shift = |by: i64| {
            log.execute(
                "UPDATE device_log SET t_ms = t_ms + $4 WHERE device_id = $1 AND id >= $2 AND id <= $3",
                &[a.into(), from.into(), to.into(), by.into()],
            )
            .expect("rows changed");
        };
        shift(1);
        let read = scanned(&reader, a, 0, None);
        assert_eq!(read.len(), ea.len());
        for (got, want) in read.iter().zip(ea) {
            let in_chunk = (got.id >= c0.0 && got.id <= c0.1) || got.id >= c1.0;
            let moved = !in_chunk && got.id >= from && got.id <= to;
            assert_eq!((got.id, got.t_ms), (want.id, want.t_ms + u64::from(moved)));
        }
        shift(-1);
        log.execute("DELETE FROM log_chunks", &[]).expect("chunks gone");
        for &(first, last) in &ranges {
            assert_eq!(scanned(&reader, a, first, last), within(ea, first, last), "rows alone {first}..{last:?}");
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_batch_drops_the_chunks_it_touched_and_the_next_begins_after_it() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let (device, boot) = (fresh.devices[0], fresh.boots[0]);
        let mut expected = append(
            &mut log,
            &(1..=1_000)
                .map(|i| entry(device, boot, i))
                .collect::<Vec<_>>(),
        );
        assert_eq!(log.builders.entries_of(device), Some(1_000));
        // A warning of a device that does not exist fails the batch after its rows.
        let refused = NewWarning {
            device_id: 987_654,
            code: WarningCode::SeqGap,
            message: "no such device".into(),
        };
        let batch: Vec<NewEntry> = (1_001..=1_100).map(|i| entry(device, boot, i)).collect();
        assert!(log.append(&batch, &[refused]).is_err());
        assert_eq!(
            log.builders.entries_of(device),
            None,
            "dropped with the batch"
        );
        assert!(chunks_of(&log, device).is_empty(), "nothing stored");
        let after = append(
            &mut log,
            &(1_001..=2_100)
                .map(|i| entry(device, boot, i))
                .collect::<Vec<_>>(),
        );
        let chunks = chunks_of(&log, device);
        assert_eq!(chunks, [(after[0].id, after[1_023].id, 1_024)]);
        // The chain goes on from the last row stored, not from the failed batch's.
        let mut prev: Option<String> = None;
        let walked = chain::walk(&log, device, |id, stored, hash| {
            let want = chain::link(prev.as_deref(), &stored.expect("its columns").content());
            assert_eq!(hash, Some(want.as_str()), "row {id}");
            prev = Some(want);
        })
        .expect("the chain reads");
        assert_eq!(walked, 2_100);
        expected.extend(after);
        let reader = fresh.db.log_reader(None).expect("a reader");
        assert_eq!(scanned(&reader, device, 0, None), expected);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chunk_missing_a_row_another_writer_stored_is_not_stored() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let mut other = fresh.db.log_writer().expect("a second writer");
        let (device, boot) = (fresh.devices[0], fresh.boots[0]);
        let run = |from: u64, to: u64| {
            (from..=to)
                .map(|i| entry(device, boot, i))
                .collect::<Vec<_>>()
        };
        let mut expected = append(&mut log, &run(1, 1_000));
        // Another server, which the device's lease moved to and back from, stores one.
        expected.extend(append(&mut other, &run(1_001, 1_001)));
        expected.extend(append(&mut log, &run(1_002, 1_100)));
        assert!(
            chunks_of(&log, device).is_empty(),
            "1,024 entries but 1,025 rows"
        );
        assert_eq!(log.builders.entries_of(device), None, "its builder dropped");
        let later = append(&mut log, &run(1_101, 2_200));
        assert_eq!(
            chunks_of(&log, device),
            [(later[0].id, later[1_023].id, 1_024)]
        );
        expected.extend(later);
        let reader = fresh.db.log_reader(None).expect("a reader");
        assert_eq!(scanned(&reader, device, 0, None), expected);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_forgotten_device_begins_a_new_chunk_with_its_next_entry() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let (device, boot) = (fresh.devices[1], fresh.boots[1]);
        let run = |from: u64, to: u64| {
            (from..=to)
                .map(|i| entry(device, boot, i))
                .collect::<Vec<_>>()
        };
        let mut expected = append(&mut log, &run(1, 500));
        log.forget_device(device);
        assert_eq!(log.builders.entries_of(device), None);
        let next = append(&mut log, &run(501, 1_600));
        assert_eq!(
            chunks_of(&log, device),
            [(next[0].id, next[1_023].id, 1_024)]
        );
        assert_eq!(log.builders.entries_of(device), Some(1_100 - 1_024));
        expected.extend(next);
        assert_eq!(scanned(&log, device, 0, None), expected);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_office_readers_scan_of_chunks_stops_at_its_budget() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let (device, boot) = (fresh.devices[0], fresh.boots[0]);
        let batch: Vec<NewEntry> = (1..=3_000).map(|i| entry(device, boot, i)).collect();
        append(&mut log, &batch);
        assert_eq!(chunks_of(&log, device).len(), 2);
        let spent = fresh.db.log_reader(Some(Duration::ZERO)).expect("a reader");
        let e = spent
            .scan(device, 0, None, |_| {})
            .expect_err("over budget");
        assert!(e.interrupted(), "{e}");
        let plain = fresh
            .db
            .log_reader(Some(Duration::from_secs(60)))
            .expect("a reader");
        assert_eq!(
            plain.scan(device, 0, None, |_| {}).expect("within budget"),
            3_000
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chunk_that_does_not_read_back_is_read_from_its_rows() {
    on_each_database(|fresh| {
        let mut log = fresh.db.log_writer().expect("the writer");
        let (device, boot) = (fresh.devices[0], fresh.boots[0]);
        let batch: Vec<NewEntry> = (1..=1_500).map(|i| entry(device, boot, i)).collect();
        let expected = append(&mut log, &batch);
        log.execute("UPDATE log_chunks SET entries = entries - 1", &[])
            .expect("a chunk spoilt");
        assert_eq!(scanned(&log, device, 0, None), expected);
        let stats = log.chunk_stats().expect("stats");
        assert_eq!((stats.chunks, stats.entries), (1, 1_023));
        // A fifth of these entries carry a command as JSON: more bytes than a bridge's.
        assert!(
            stats.bytes > 1_023 * 3 && stats.bytes < 1_023 * 20,
            "{stats:?}"
        );
    })
    .await;
}
