-- The device log's chunks (server/src/db/log/chunks.rs): a compact copy of a device's
-- log, so a long job is read as a few blobs rather than a row per message. A chunk holds
-- every entry of `device_id` with an id from `first_id` to `last_id`, `entries` of them,
-- in `data`. The rows of `device_log` stay the record; a chunk is only ever a copy.
CREATE TABLE log_chunks (
    device_id INTEGER NOT NULL REFERENCES devices (id),
    first_id BIGINT NOT NULL,
    last_id BIGINT NOT NULL,
    entries BIGINT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (device_id, first_id)
);
