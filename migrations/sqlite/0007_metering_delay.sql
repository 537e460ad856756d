-- The time from a rate command to the rate on the ground (field-accuracy.md section 3),
-- seconds; 0 for an implement that meters at once.
ALTER TABLE implements ADD COLUMN metering_delay_s DOUBLE PRECISION NOT NULL DEFAULT 0;
