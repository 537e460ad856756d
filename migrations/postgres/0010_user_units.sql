-- The units each user reads the pages' figures in (docs/pages.md, "Units"): each
-- prescription's own as uploaded, metric, or US customary. Only the pages convert; the
-- API, the record and the exports keep a prescription's own unit.
ALTER TABLE users ADD COLUMN units TEXT NOT NULL DEFAULT 'as_given'
    CHECK (units IN ('as_given', 'metric', 'us'));
