-- A device log that writes fast, and prescriptions kept as immutable versions that jobs
-- refer to instead of copying them.
--
-- The log had one row per message with its boot as text and its counts as a JSON object,
-- and a second, unique index on (device, boot, seq) that every insert had to check. Now a
-- boot is a small integer into `device_boots`, which also names the sensors whose counts
-- fill a row's count columns `c0` to `c7` in order; `kind` is a small integer; and
-- "stored once" is kept by the log writer, which stores a bridge message only when its
-- seq is above the highest its boot has stored (docs/bridge-protocol.md), so the unique
-- index goes. Existing rows are carried over as they are.

CREATE TABLE device_boots (
    id INTEGER PRIMARY KEY,
    device_id INTEGER NOT NULL REFERENCES devices (id),
    -- The bridge's name for the boot epoch (1 to 64 characters).
    name TEXT NOT NULL,
    -- A JSON array of up to 8 sensor names: a log row's column c<i> holds the count of
    -- sensors[i].
    sensors TEXT NOT NULL,
    -- A floor under the highest seq stored for the boot, kept when a connection ends (the
    -- boot's latest row has the highest; this covers rows carried over from before).
    last_seq BIGINT NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL,
    UNIQUE (device_id, name)
);

INSERT INTO device_boots (device_id, name, sensors, last_seq, created_ms)
SELECT device_id, boot, '[]', MAX(seq), MIN(received_ms)
FROM device_log
WHERE seq IS NOT NULL
GROUP BY device_id, boot;

-- The sensors of an old boot are the names its samples carried, most frequent first (a
-- real sensor is in every sample, a junk name only in the frames that sent it), at most
-- eight.
UPDATE device_boots SET sensors = COALESCE((
    SELECT json_group_array(name) FROM (
        SELECT j.key AS name, COUNT(*) AS uses
        FROM device_log l, json_each(l.body) j
        WHERE l.device_id = device_boots.device_id AND l.boot = device_boots.name
          AND l.kind = 'sample'
        GROUP BY j.key
        ORDER BY uses DESC, j.key
        LIMIT 8)), '[]');

-- `kind`: 1 a sample, 2 a key, 3 a rejected frame. `key` is the key's name. `note` is the
-- error of a rejected frame, or the client's id of a key pressed from the office.
-- `boot_id` is null for office keys, which carry no epoch of their own.
CREATE TABLE device_log_v3 (
    id INTEGER PRIMARY KEY,
    device_id INTEGER NOT NULL REFERENCES devices (id),
    boot_id INTEGER REFERENCES device_boots (id),
    seq BIGINT,
    t_ms BIGINT NOT NULL,
    kind SMALLINT NOT NULL CHECK (kind IN (1, 2, 3)),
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
    received_ms BIGINT NOT NULL
);

INSERT INTO device_log_v3 (id, device_id, boot_id, seq, t_ms, kind, key,
                           c0, c1, c2, c3, c4, c5, c6, c7, note, received_ms)
SELECT l.id, l.device_id, b.id, l.seq, l.t_ms,
       CASE l.kind WHEN 'sample' THEN 1 WHEN 'key' THEN 2 ELSE 3 END,
       CASE WHEN l.kind = 'key' THEN l.body END,
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[0]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[1]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[2]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[3]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[4]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[5]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[6]')),
       (SELECT j.value FROM json_each(l.body) j WHERE l.kind = 'sample' AND j.key = json_extract(b.sensors, '$[7]')),
       CASE WHEN l.kind = 'rejected' THEN l.body END,
       l.received_ms
FROM device_log l
LEFT JOIN device_boots b
  ON l.seq IS NOT NULL AND b.device_id = l.device_id AND b.name = l.boot;

DROP TABLE device_log;
ALTER TABLE device_log_v3 RENAME TO device_log;
CREATE INDEX device_log_by_device ON device_log (device_id, id);

-- Every prescription ever uploaded, unchanged once written. A field's current one is the
-- version `prescriptions` names; a job names the version it was started with, so a later
-- upload never changes its record and a job no longer carries a copy of the document.
CREATE TABLE prescription_versions (
    id INTEGER PRIMARY KEY,
    field_id INTEGER NOT NULL REFERENCES fields (id) ON DELETE CASCADE,
    document TEXT NOT NULL,
    source_format TEXT NOT NULL,
    uploaded_ms BIGINT NOT NULL
);

INSERT INTO prescription_versions (field_id, document, source_format, uploaded_ms)
SELECT field_id, document, source_format, uploaded_ms FROM prescriptions ORDER BY field_id;

CREATE TABLE prescriptions_v3 (
    field_id INTEGER PRIMARY KEY REFERENCES fields (id) ON DELETE CASCADE,
    version_id INTEGER NOT NULL REFERENCES prescription_versions (id)
);

INSERT INTO prescriptions_v3 (field_id, version_id)
SELECT p.field_id, v.id FROM prescriptions p JOIN prescription_versions v ON v.field_id = p.field_id;

DROP TABLE prescriptions;
ALTER TABLE prescriptions_v3 RENAME TO prescriptions;

-- Each job's copy of its prescription becomes a version of its own.
ALTER TABLE jobs ADD COLUMN prescription_version_id INTEGER REFERENCES prescription_versions (id);

CREATE TEMP TABLE version_base AS SELECT COALESCE(MAX(id), 0) AS base FROM prescription_versions;

INSERT INTO prescription_versions (id, field_id, document, source_format, uploaded_ms)
SELECT (SELECT base FROM version_base) + j.id, j.field_id,
       json_extract(j.setup, '$.prescription'), 'json', j.created_ms
FROM jobs j;

UPDATE jobs SET prescription_version_id = (SELECT base FROM version_base) + id,
                setup = json_remove(setup, '$.prescription');

DROP TABLE version_base;

CREATE INDEX prescription_versions_by_field ON prescription_versions (field_id);
CREATE INDEX jobs_by_prescription_version ON jobs (prescription_version_id);
