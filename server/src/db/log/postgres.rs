//! The log on PostgreSQL, through the server's sqlx pool driven from a synchronous
//! thread: a batch stored in one statement of arrays, and a device's rows streamed.

use super::chain::Stored;
use super::chunks::{Builders, Chunk};
use super::{
    CHUNK_PAGE, COUNT_RANGE, Conn, Entry, INSERT_CHUNK, Kind, LogDb, LogError, LogResult, NewEntry,
    NewWarning, Row, SLOTS, Value,
};
use std::time::Duration;
use wheelgrid_core::units::Key;

/// PostgreSQL for a synchronous thread: the server's pool, driven by its runtime.
#[derive(Debug)]
pub(super) struct Pg {
    pool: sqlx::PgPool,
    runtime: tokio::runtime::Handle,
    /// When an office reader's statements stop.
    deadline: Option<std::time::Instant>,
    /// The server's claim, when this is its log writer: every statement goes through the
    /// connection holding it, so once the claim is lost nothing more is stored.
    claim: Option<crate::db::ClaimConnection>,
}

impl Pg {
    /// Runs `work` on a connection: the claim's for the server's log writer, else one of
    /// the pool's.
    pub(super) fn with<T>(
        &self,
        work: impl AsyncFnOnce(&mut sqlx::PgConnection) -> LogResult<T>,
    ) -> LogResult<T> {
        self.run(async {
            match &self.claim {
                Some(claim) => work(&mut *claim.lock().await).await,
                None => work(&mut *self.pool.acquire().await?).await,
            }
        })
    }

    /// Runs `work` to its end, or to the reader's deadline.
    fn run<T>(&self, work: impl std::future::Future<Output = LogResult<T>>) -> LogResult<T> {
        match self.deadline {
            None => self.runtime.block_on(work),
            Some(deadline) => self.runtime.block_on(async {
                tokio::time::timeout_at(deadline.into(), work)
                    .await
                    .unwrap_or(Err(LogError::Interrupted))
            }),
        }
    }
}

pub(super) fn postgres_row(r: &sqlx::postgres::PgRow) -> LogResult<Row> {
    use sqlx::{Column as _, Row as _, TypeInfo as _};
    let mut values = Vec::with_capacity(r.columns().len());
    for (i, column) in r.columns().iter().enumerate() {
        values.push(match column.type_info().name() {
            "INT8" => Value::Int(r.try_get(i)?),
            "INT4" => Value::Int(r.try_get::<Option<i32>, _>(i)?.map(i64::from)),
            "INT2" => Value::Int(r.try_get::<Option<i16>, _>(i)?.map(i64::from)),
            "BOOL" => Value::Int(r.try_get::<Option<bool>, _>(i)?.map(i64::from)),
            "FLOAT8" => Value::Real(r.try_get(i)?),
            "FLOAT4" => Value::Real(r.try_get::<Option<f32>, _>(i)?.map(f64::from)),
            _ => Value::Text(r.try_get(i)?),
        });
    }
    Ok(Row(values))
}

/// `sql` with `params` bound, for PostgreSQL.
pub(super) fn postgres_query<'q>(
    sql: &'q str,
    params: &'q [Value],
) -> sqlx::query::Query<'q, sqlx::Postgres, sqlx::postgres::PgArguments> {
    let mut query = sqlx::query(sql);
    for p in params {
        query = match p {
            Value::Int(v) => query.bind(*v),
            Value::Real(v) => query.bind(*v),
            Value::Text(v) => query.bind(v.as_deref()),
        };
    }
    query
}

/// A batch of log rows and the warnings it raised on PostgreSQL: one statement of arrays,
/// so one round trip and one commit however many rows (a statement is a transaction of
/// its own; the warnings' insert is a data-modifying `WITH`, which runs whether or not it
/// is read). The ids come from one sequence in the order of `u.o`, the rows' order: the
/// sort is below the insert in the plan, so each row draws its id after it.
const INSERT_BATCH: &str = "WITH warned AS (INSERT INTO device_warnings (device_id, code, message, at_ms) \
     SELECT w.d, w.c, w.m, $16 FROM UNNEST($17::int8[], $18::text[], $19::text[]) AS w(d, c, m)) \
     INSERT INTO device_log (device_id, boot_id, seq, t_ms, kind, key, \
     c0, c1, c2, c3, c4, c5, c6, c7, note, controller, received_ms, hash) \
     SELECT u.d, u.b, u.s, u.t, u.k, u.key, u.c0, u.c1, u.c2, u.c3, u.c4, u.c5, u.c6, u.c7, u.n, u.g, $16, u.h \
     FROM UNNEST($1::int8[], $2::int8[], $3::int8[], $4::int8[], $5::int8[], $6::text[], \
     $7::int8[], $8::int8[], $9::int8[], $10::int8[], $11::int8[], $12::int8[], $13::int8[], \
     $14::int8[], $15::text[], $20::text[], $21::bytea[]) WITH ORDINALITY \
     AS u(d, b, s, t, k, key, c0, c1, c2, c3, c4, c5, c6, c7, n, g, h, o) ORDER BY u.o RETURNING id";

impl LogDb {
    /// The log on PostgreSQL, through the server's pool; its statements run on `runtime`
    /// while the calling thread waits. `budget` limits an office reader, as
    /// [`LogDb::reader_for`] does on SQLite.
    pub fn postgres(
        pool: sqlx::PgPool,
        runtime: tokio::runtime::Handle,
        budget: Option<Duration>,
    ) -> LogDb {
        let deadline = budget.map(|b| std::time::Instant::now() + b);
        LogDb {
            conn: Conn::Postgres(Pg {
                pool,
                runtime,
                deadline,
                claim: None,
            }),
            sample_inserts: Vec::new(),
            builders: Builders::default(),
            deadline,
            heads: Default::default(),
            chained: true,
        }
    }

    /// This log on PostgreSQL through the connection holding the server's `claim`: a
    /// server that lost its claim (a standby may serve already) has lost that connection
    /// too, so it stores nothing more, and its bridges are acked nothing more.
    pub fn through(mut self, claim: Option<crate::db::ClaimConnection>) -> LogDb {
        if let Conn::Postgres(pg) = &mut self.conn {
            pg.claim = claim;
        }
        self
    }
}

/// Stores a batch and its warnings, and the chunks its entries fill: in one statement
/// when none can fill, else in one transaction with them (checked against the rows
/// first, [`store_chunks_postgres`]).
pub(super) async fn append_chunked(
    conn: &mut sqlx::PgConnection,
    builders: &mut Builders,
    (entries, hashes): (&[NewEntry], &[Option<super::chain::Hash>]),
    warnings: &[NewWarning],
    now: i64,
) -> LogResult<Vec<i64>> {
    if !builders.fills(entries) {
        let ids = append_postgres(conn, (entries, hashes), warnings, now).await?;
        // None fills (so none is stored outside a transaction); any would be dropped.
        for chunk in builders.extend(entries, &ids) {
            builders.forget(chunk.device_id);
        }
        return Ok(ids);
    }
    let mut tx = sqlx::Connection::begin(&mut *conn).await?;
    let ids = append_postgres(&mut tx, (entries, hashes), warnings, now).await?;
    let full = builders.extend(entries, &ids);
    store_chunks_postgres(&mut tx, full, builders).await?;
    tx.commit().await?;
    Ok(ids)
}

/// Stores filled chunks in the batch's transaction, each only if its device has exactly
/// its entries' number of rows in its range (another server may have stored one of the
/// device's rows between them, its lease having moved); a chunk that is not stored drops
/// its device's builder. Each is stored under a savepoint, so a failure fails no row.
async fn store_chunks_postgres(
    tx: &mut sqlx::PgConnection,
    full: Vec<Chunk>,
    builders: &mut Builders,
) -> LogResult<()> {
    for chunk in full {
        let mut savepoint = sqlx::Connection::begin(&mut *tx).await?;
        let stored = async {
            let rows: i64 = sqlx::query_scalar(COUNT_RANGE)
                .bind(chunk.device_id)
                .bind(chunk.first_id)
                .bind(chunk.last_id)
                .fetch_one(&mut *savepoint)
                .await?;
            if !chunk.holds_all(rows) {
                return Ok::<_, sqlx::Error>(false);
            }
            let inserted = sqlx::query(INSERT_CHUNK)
                .bind(chunk.device_id)
                .bind(chunk.first_id)
                .bind(chunk.last_id)
                .bind(i64::from(chunk.entries))
                .bind(&chunk.data)
                .execute(&mut *savepoint)
                .await?
                .rows_affected();
            if inserted == 0 {
                tracing::debug!(
                    device_id = chunk.device_id,
                    "a log chunk dropped: one is stored there"
                );
            }
            Ok(inserted == 1)
        }
        .await;
        match stored {
            Ok(true) => savepoint.commit().await?,
            Ok(false) => {
                savepoint.rollback().await?;
                builders.forget(chunk.device_id);
            }
            Err(e) => {
                tracing::warn!(error = %e, device_id = chunk.device_id, "storing a log chunk failed");
                savepoint.rollback().await?;
                builders.forget(chunk.device_id);
            }
        }
    }
    Ok(())
}

/// Up to `limit` of a device's chunks that may hold ids from `from` to `last`, in order.
pub(super) async fn chunk_page_postgres(
    conn: &mut sqlx::PgConnection,
    (device_id, from, last, limit): (i64, i64, i64, i64),
) -> LogResult<Vec<Chunk>> {
    let rows: Vec<(i64, i64, i64, Vec<u8>)> = sqlx::query_as(CHUNK_PAGE)
        .bind(device_id)
        .bind(from)
        .bind(last)
        .bind(limit)
        .fetch_all(&mut *conn)
        .await?;
    Ok(rows
        .into_iter()
        .map(|(first_id, last_id, entries, data)| Chunk {
            device_id,
            first_id,
            last_id,
            // A count that is no count reads as an empty chunk, which is refused.
            entries: u32::try_from(entries).unwrap_or(0),
            data,
        })
        .collect())
}

/// A batch of rows with their hashes and the warnings it raised, in one statement
/// ([`INSERT_BATCH`]). The rows are bound as [`Stored`] has them, as SQLite stores them.
async fn append_postgres(
    conn: &mut sqlx::PgConnection,
    (entries, hashes): (&[NewEntry], &[Option<super::chain::Hash>]),
    warnings: &[NewWarning],
    now: i64,
) -> LogResult<Vec<i64>> {
    let rows: Vec<Stored> = entries.iter().map(|e| Stored::of(e, now)).collect();
    let int =
        |f: &dyn Fn(&Stored) -> Option<i64>| -> Vec<Option<i64>> { rows.iter().map(f).collect() };
    let text = |f: &dyn Fn(&Stored) -> Option<String>| -> Vec<Option<String>> {
        rows.iter().map(f).collect()
    };
    let count = |slot: usize| int(&|r| r.counts[slot]);
    let mut ids: Vec<i64> = sqlx::query_scalar(INSERT_BATCH)
        .bind(int(&|r| Some(r.device_id)))
        .bind(int(&|r| r.boot_id))
        .bind(int(&|r| r.seq))
        .bind(int(&|r| Some(r.t_ms)))
        .bind(int(&|r| Some(r.kind)))
        .bind(text(&|r| r.key.clone()))
        .bind(count(0))
        .bind(count(1))
        .bind(count(2))
        .bind(count(3))
        .bind(count(4))
        .bind(count(5))
        .bind(count(6))
        .bind(count(7))
        .bind(text(&|r| r.note.clone()))
        .bind(now)
        .bind(warnings.iter().map(|w| w.device_id).collect::<Vec<_>>())
        .bind(warnings.iter().map(|w| w.code.as_str()).collect::<Vec<_>>())
        .bind(
            warnings
                .iter()
                .map(|w| w.message.as_str())
                .collect::<Vec<_>>(),
        )
        .bind(text(&|r| r.controller.clone()))
        .bind(hashes.iter().map(|h| h.as_ref()).collect::<Vec<_>>())
        .fetch_all(&mut *conn)
        .await?;
    // One statement draws its ids from the sequence in the order it inserts, which is the
    // order of the entries.
    ids.sort_unstable();
    Ok(ids)
}

pub(super) async fn scan_postgres(
    conn: &mut sqlx::PgConnection,
    sql: &str,
    slots: usize,
    (device_id, first, last): (i64, i64, i64),
    mut f: impl FnMut(&Entry),
) -> LogResult<u64> {
    use futures_util::TryStreamExt as _;
    use sqlx::Row as _;
    let mut rows = sqlx::query(sql)
        .bind(device_id)
        .bind(first)
        .bind(last)
        .fetch(&mut *conn);
    let mut n = 0;
    while let Some(r) = rows.try_next().await? {
        let Some(kind) = Kind::of_code(r.try_get(4)?) else {
            continue;
        };
        let mut counts = [None; SLOTS];
        if kind == Kind::Sample {
            for (i, c) in counts.iter_mut().take(slots).enumerate() {
                *c = r.try_get::<Option<i64>, _>(8 + i)?.map(|v| v as u32);
            }
        }
        let key: Option<String> = r.try_get(5)?;
        f(&Entry {
            id: r.try_get(0)?,
            boot_id: r.try_get(1)?,
            seq: r.try_get::<Option<i64>, _>(2)?.map(|s| s.max(0) as u64),
            t_ms: r.try_get::<i64, _>(3)?.max(0) as u64,
            kind,
            key: key.as_deref().and_then(Key::from_name),
            counts,
            press_id: r.try_get(6)?,
            controller: r.try_get(7)?,
        });
        n += 1;
    }
    Ok(n)
}
