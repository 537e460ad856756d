-- Products (docs/api.md, "Products"): what a job spreads, with its nutrient contents in
-- percent of mass, so that every record can say how much N, P2O5, K2O and S went on.
-- A liquid has a density (kg a litre), which turns a prescription in litres into kg.
-- A product a job names is kept: the job's reference has no ON DELETE, and the server
-- refuses to change the contents of a product a job used.
CREATE TABLE products (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    n_percent DOUBLE PRECISION NOT NULL CHECK (n_percent >= 0 AND n_percent <= 100),
    p2o5_percent DOUBLE PRECISION NOT NULL CHECK (p2o5_percent >= 0 AND p2o5_percent <= 100),
    k2o_percent DOUBLE PRECISION NOT NULL CHECK (k2o_percent >= 0 AND k2o_percent <= 100),
    s_percent DOUBLE PRECISION NOT NULL CHECK (s_percent >= 0 AND s_percent <= 100),
    form TEXT NOT NULL CHECK (form IN ('solid', 'liquid')),
    density_kg_l DOUBLE PRECISION,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL
);

-- The product a job spreads (NULL: none named).
ALTER TABLE jobs ADD COLUMN product_id BIGINT REFERENCES products (id);
CREATE INDEX jobs_by_product ON jobs (product_id);
-- The application record lists finished jobs by the day they finished.
CREATE INDEX jobs_by_finish ON jobs (state, finished_ms);

-- A job's notes (the weather, the crop, who drove): every version kept, newest by id.
CREATE TABLE job_notes (
    id INTEGER PRIMARY KEY,
    job_id BIGINT NOT NULL REFERENCES jobs (id),
    text TEXT NOT NULL,
    user_name TEXT NOT NULL,
    at_ms BIGINT NOT NULL
);
CREATE INDEX job_notes_by_job ON job_notes (job_id, id);

-- Settings an administrator edits on the pages (the farm's name, printed at the top of
-- the application record).
CREATE TABLE settings (
    name TEXT PRIMARY KEY,
    value TEXT NOT NULL,
    updated_ms BIGINT NOT NULL
);

-- What a finished job's record adds up to (the area worked, the product: measured where
-- a stay was, in the product of its prescription's `unit`), kept once added up so that the application record of a year does not
-- replay every job's log on every request. `revision` is the job's (its setup, its
-- prescription version, the rate ceiling): a recompute makes the row stale, and it is
-- added up again. A cache: the record itself is the log's.
CREATE TABLE job_totals (
    job_id BIGINT PRIMARY KEY REFERENCES jobs (id),
    revision TEXT NOT NULL,
    area_ha DOUBLE PRECISION NOT NULL,
    amount DOUBLE PRECISION NOT NULL,
    measured BIGINT NOT NULL CHECK (measured IN (0, 1)),
    unit TEXT NOT NULL,
    computed_ms BIGINT NOT NULL
);
