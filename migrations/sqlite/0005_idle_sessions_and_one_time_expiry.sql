-- Sessions end after a while without use, as well as at their fixed end: idle_until_ms
-- moves forward with each use (further for the cab page than for the office's).
ALTER TABLE sessions ADD COLUMN idle_until_ms BIGINT NOT NULL DEFAULT 0;
UPDATE sessions SET idle_until_ms = expires_ms;

-- A one-time password (an administrator's new user or reset) stops working at
-- one_time_until_ms; NULL for a password the user chose. Those set before this
-- migration count from when their user was made.
ALTER TABLE users ADD COLUMN one_time_until_ms BIGINT;
UPDATE users SET one_time_until_ms = created_ms + 259200000 WHERE must_change_password = 1;
