//! The storage ceiling: the rows the server stores, inserted into scratch databases made
//! by the server's own migrations, once with plain prepared inserts (the raw ceiling of
//! SQLite on this disk, with the server's settings: WAL, `synchronous=FULL`) and once
//! through the server's own log writer code (`db::log::LogDb::append`), in transactions
//! of the same size. The second against the first is what the server's storage layer
//! costs; the server's ingest against the first is what everything else costs. A third
//! run of the log writer code stores the rows without their chain (`LogDb::set_chained`):
//! the second against it is what the chain costs.

use rusqlite::params;
use std::time::Instant;
use wheelgrid_server::db::log::{LogDb, NewEntry, SLOTS};
use wheelgrid_server::db::{self, Db};

/// Devices the rows are spread over, as a fleet's are.
const DEVICES: i64 = 100;

/// Rows per second: raw inserts, and through the server's log writer code.
#[derive(Debug, Clone, Copy)]
pub struct Storage {
    /// Plain prepared inserts.
    pub raw: f64,
    /// `LogDb::append`.
    pub server: f64,
    /// `LogDb::append` without the chain's hashes.
    pub unchained: f64,
}

async fn scratch(
    dir: &std::path::Path,
    name: &str,
) -> anyhow::Result<(std::path::PathBuf, Vec<i64>)> {
    let path = dir.join(format!("{name}.db"));
    let db = Db::open(&format!("sqlite://{}", path.display())).await?;
    let mut devices = Vec::new();
    for i in 0..DEVICES {
        let row = db::devices::insert(&db.write, &format!("d{i}"), &format!("hash{i}")).await?;
        devices.push(row.id);
    }
    db.close().await;
    Ok((path, devices))
}

fn entry(device_id: i64, boot_id: i64, seq: u64) -> NewEntry {
    let mut counts = [None; SLOTS];
    counts[0] = Some((seq * 36) as u32);
    counts[1] = Some((seq * 3) as u32);
    NewEntry::sample(device_id, boot_id, seq, seq * 100, counts)
}

/// Inserts `rows` rows both ways in transactions of `batch`.
pub async fn measure(rows: u64, batch: usize) -> anyhow::Result<Storage> {
    let dir = tempfile::tempdir()?;
    let (raw_path, raw_devices) = scratch(dir.path(), "raw").await?;
    let (server_path, server_devices) = scratch(dir.path(), "server").await?;
    let (unchained_path, unchained_devices) = scratch(dir.path(), "unchained").await?;
    tokio::task::spawn_blocking(move || -> anyhow::Result<Storage> {
        // Raw: one prepared statement, the server's columns and settings.
        let mut conn = rusqlite::Connection::open(&raw_path)?;
        conn.pragma_update(None, "journal_mode", "wal")?;
        conn.pragma_update(None, "synchronous", "full")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        let mut boots = Vec::new();
        for &d in &raw_devices {
            conn.execute(
                "INSERT INTO device_boots (device_id, name, sensors, created_ms) VALUES (?1, 'b', '[\"encoder\",\"proximity\"]', 0)",
                params![d],
            )?;
            boots.push(conn.last_insert_rowid());
        }
        let started = Instant::now();
        let mut seq = 0u64;
        while seq < rows {
            let tx = conn.transaction()?;
            {
                let mut insert = tx.prepare_cached(
                    "INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, c0, c1, c2, c3, c4, c5, c6, c7, note, received_ms) \
                     VALUES (?1, ?2, ?3, ?4, 1, NULL, ?5, ?6, NULL, NULL, NULL, NULL, NULL, NULL, NULL, ?7)",
                )?;
                for _ in 0..batch {
                    seq += 1;
                    let i = (seq % DEVICES as u64) as usize;
                    insert.execute(params![
                        raw_devices[i],
                        boots[i],
                        seq as i64,
                        (seq * 100) as i64,
                        (seq * 36) as u32,
                        (seq * 3) as u32,
                        seq as i64
                    ])?;
                }
            }
            tx.commit()?;
        }
        let raw = seq as f64 / started.elapsed().as_secs_f64();
        // The server's own log writer code, with the chain and without.
        let server = through_log_writer(&server_path, &server_devices, rows, batch, true)?;
        let unchained =
            through_log_writer(&unchained_path, &unchained_devices, rows, batch, false)?;
        Ok(Storage {
            raw,
            server,
            unchained,
        })
    })
    .await?
}

/// Rows a second through `LogDb::append`, `chained` or not, in transactions of `batch`.
fn through_log_writer(
    path: &std::path::Path,
    devices: &[i64],
    rows: u64,
    batch: usize,
    chained: bool,
) -> anyhow::Result<f64> {
    let mut log = LogDb::writer(path)?;
    log.set_chained(chained);
    let mut boots = Vec::new();
    for &d in devices {
        boots.push(
            log.open_boot(d, "b", &["encoder".into(), "proximity".into()])?
                .id,
        );
    }
    let started = Instant::now();
    let mut seq = 0u64;
    while seq < rows {
        let entries: Vec<NewEntry> = (0..batch)
            .map(|_| {
                seq += 1;
                let i = (seq % DEVICES as u64) as usize;
                entry(devices[i], boots[i], seq)
            })
            .collect();
        log.append(&entries, &[])?;
    }
    Ok(seq as f64 / started.elapsed().as_secs_f64())
}
