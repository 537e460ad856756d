-- What the rate controller got as a result of each message (as SQLite's 0009).
ALTER TABLE device_log ADD COLUMN controller TEXT;
