-- `device_log.kind` checked as `kind = 1 OR kind = 2 OR kind = 3`, not `kind IN (1, 2, 3)`:
-- the same rule, but SQLite checks an IN list of more than two values by building a
-- temporary b-tree of them, once for every statement run, and the log writer runs its
-- insert once a row. That b-tree's opening and closing (with their page-cache mutexes and
-- allocations) was about a sixth of the writer's time at the ingest ceiling
-- (docs/benchmarks.md). SQLite cannot change a table's checks, so the table is built
-- again: same columns in the same order, same rows and ids, same index. On a big log this
-- takes a while once, at the first start after the upgrade: 3.5 s for 2 million rows
-- (190 MB) on the benchmarks' machine.
CREATE TABLE device_log_v15 (
    id INTEGER PRIMARY KEY,
    device_id INTEGER NOT NULL REFERENCES devices (id),
    boot_id INTEGER REFERENCES device_boots (id),
    seq BIGINT,
    t_ms BIGINT NOT NULL,
    kind SMALLINT NOT NULL CHECK (kind = 1 OR kind = 2 OR kind = 3),
    key TEXT,
    c0 BIGINT,
    c1 BIGINT,
    c2 BIGINT,
    c3 BIGINT,
    c4 BIGINT,
    c5 BIGINT,
    c6 BIGINT,
    c7 BIGINT,
    note TEXT,
    received_ms BIGINT NOT NULL,
    controller TEXT,
    hash BLOB
);

INSERT INTO device_log_v15 (id, device_id, boot_id, seq, t_ms, kind, key,
                            c0, c1, c2, c3, c4, c5, c6, c7, note, received_ms, controller, hash)
SELECT id, device_id, boot_id, seq, t_ms, kind, key,
       c0, c1, c2, c3, c4, c5, c6, c7, note, received_ms, controller, hash
FROM device_log ORDER BY id;

DROP TABLE device_log;
ALTER TABLE device_log_v15 RENAME TO device_log;
CREATE INDEX device_log_by_device ON device_log (device_id, id);
