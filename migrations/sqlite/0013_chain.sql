-- The record's chain (docs/method.md, "The chain"): every row of the device log and every
-- entry of a finished job's sealed record carries the SHA-256 of its content and of the
-- hash before it, so a change made directly in the database shows (`wheelgrid verify`).
--
-- `device_log.hash`: the 32 bytes of SHA-256 over the row's content and the hash of the
-- device's row before it (in hex); NULL for rows stored before this migration (the chain
-- begins after them). Bytes, not hex, as it is on the live path: every row carries it.
ALTER TABLE device_log ADD COLUMN hash BLOB;

-- A finished job's record, sealed: its stays in the record's order, then a `close` entry
-- that names the job's setup, its prescription and its log, one version after another
-- (finishing seals version 1; each recompute seals the next). Entries are only ever
-- added: no route deletes or changes one. (On SQLite the rows live in their key's tree,
-- without a rowid: a 400 ha job seals a million of them.)
CREATE TABLE job_seals (
    job_id BIGINT NOT NULL REFERENCES jobs (id),
    entry BIGINT NOT NULL,
    version BIGINT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('stay', 'close')),
    pass BIGINT,
    m BIGINT,
    n BIGINT,
    section BIGINT,
    from_m DOUBLE PRECISION,
    to_m DOUBLE PRECISION,
    area_ha DOUBLE PRECISION,
    rate DOUBLE PRECISION,
    amount_kg DOUBLE PRECISION,
    commanded BIGINT,
    measured_kg DOUBLE PRECISION,
    measured_rate DOUBLE PRECISION,
    placed_from_m DOUBLE PRECISION,
    placed_to_m DOUBLE PRECISION,
    summary TEXT,
    hash TEXT NOT NULL,
    PRIMARY KEY (job_id, entry)
) WITHOUT ROWID;
