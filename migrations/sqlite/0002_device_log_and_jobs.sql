-- The device log, the record every job and live calibration run is computed from, and
-- the jobs themselves.

-- Every message of every device, in the order it was committed (`id`). Bridge messages
-- carry their boot epoch and seq (unique per device and boot, so a resent message is
-- stored once); keys pressed from the office or a page have no seq. `kind` is `sample`
-- (body: the counts object), `key` (body: the key's name) or `rejected` (a frame with a
-- seq that failed a check; body: the error), kept so that its ack stays true.
CREATE TABLE device_log (
    id INTEGER PRIMARY KEY,
    device_id INTEGER NOT NULL REFERENCES devices (id),
    boot TEXT NOT NULL,
    seq BIGINT,
    t_ms BIGINT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('sample', 'key', 'rejected')),
    body TEXT NOT NULL,
    received_ms BIGINT NOT NULL
);

CREATE UNIQUE INDEX device_log_by_seq ON device_log (device_id, boot, seq);
CREATE INDEX device_log_by_device ON device_log (device_id, id);

-- Warnings about a device itself (a gap in its seq), for the office to see.
CREATE TABLE device_warnings (
    id INTEGER PRIMARY KEY,
    device_id INTEGER NOT NULL REFERENCES devices (id) ON DELETE CASCADE,
    code TEXT NOT NULL,
    message TEXT NOT NULL,
    at_ms BIGINT NOT NULL
);

CREATE INDEX device_warnings_by_device ON device_warnings (device_id, id);

-- A job: which device's log, from where to where, and what it was computed with.
-- `setup` is a JSON snapshot of the grid, the implement, the prescription and the
-- corrections at creation (or the last recompute), so that recomputing from the log
-- always means the same thing, whatever later happens to the field.
CREATE TABLE jobs (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    field_id INTEGER NOT NULL REFERENCES fields (id),
    implement_id INTEGER NOT NULL REFERENCES implements (id),
    device_id INTEGER NOT NULL REFERENCES devices (id),
    calibration_id INTEGER REFERENCES calibrations (id),
    coefficient DOUBLE PRECISION,
    start_direction TEXT NOT NULL CHECK (start_direction IN ('forward', 'reverse')),
    state TEXT NOT NULL CHECK (state IN ('running', 'finished')),
    setup TEXT NOT NULL,
    first_log_id BIGINT NOT NULL,
    last_log_id BIGINT,
    created_ms BIGINT NOT NULL,
    finished_ms BIGINT
);

CREATE INDEX jobs_by_device ON jobs (device_id, state);

-- A calibration run being recorded live from a device's log.
CREATE TABLE calibration_live (
    calibration_id INTEGER PRIMARY KEY REFERENCES calibrations (id) ON DELETE CASCADE,
    device_id INTEGER NOT NULL REFERENCES devices (id),
    first_log_id BIGINT NOT NULL,
    started_ms BIGINT NOT NULL
);
