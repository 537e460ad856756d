-- Catch tests (docs/api.md, "Catch tests"): the meter turned `pulses` times while
-- `amount` of product (`unit`: kg, or litres for a liquid) was caught and weighed. An
-- implement's product per pulse is the mean of the tests made with its meter sensor as
-- it is now: `meter` keeps the meter sensors' JSON as it was, so a test made before
-- the sensor changed no longer counts. The tests go with their implement.
CREATE TABLE catch_tests (
    id INTEGER PRIMARY KEY,
    implement_id INTEGER NOT NULL REFERENCES implements (id) ON DELETE CASCADE,
    pulses BIGINT NOT NULL CHECK (pulses > 0),
    amount DOUBLE PRECISION NOT NULL CHECK (amount > 0),
    unit TEXT NOT NULL CHECK (unit IN ('kg', 'litres')),
    meter TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);
CREATE INDEX catch_tests_by_implement ON catch_tests (implement_id, id);

-- The metering system's response times (T50, seconds) a finished job measured, as a
-- JSON array; NULL for a job finished before, or still running.
ALTER TABLE jobs ADD COLUMN measured_delays TEXT;
CREATE INDEX jobs_by_implement ON jobs (implement_id, state);
