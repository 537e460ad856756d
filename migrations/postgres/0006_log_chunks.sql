-- The device log's chunks, a compact copy of its rows (as SQLite's 0012).
CREATE TABLE log_chunks (
    device_id BIGINT NOT NULL REFERENCES devices (id),
    first_id BIGINT NOT NULL,
    last_id BIGINT NOT NULL,
    entries BIGINT NOT NULL,
    data BYTEA NOT NULL,
    PRIMARY KEY (device_id, first_id)
);
