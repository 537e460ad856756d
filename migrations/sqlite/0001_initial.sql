-- The farm's records: who may sign in, the bridges, the fields and their
-- prescriptions, the implements and their calibration runs.
--
-- Kept to SQL that PostgreSQL also reads where SQLite offers the choice: DOUBLE
-- PRECISION for reals, BIGINT for millisecond timestamps, INTEGER 0/1 for flags,
-- TEXT for JSON documents. Only the key columns (INTEGER PRIMARY KEY here, an
-- identity column there) need a per-database migration.

CREATE TABLE users (
    id INTEGER PRIMARY KEY,
    username TEXT NOT NULL UNIQUE,
    password_hash TEXT NOT NULL,
    role TEXT NOT NULL CHECK (role IN ('admin', 'operator', 'viewer')),
    must_change_password INTEGER NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL
);

CREATE TABLE api_tokens (
    id INTEGER PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    token_hash TEXT NOT NULL UNIQUE,
    created_ms BIGINT NOT NULL,
    revoked_ms BIGINT
);

CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    token_hash TEXT NOT NULL UNIQUE,
    csrf_token TEXT NOT NULL,
    created_ms BIGINT NOT NULL,
    expires_ms BIGINT NOT NULL
);

CREATE TABLE devices (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    token_hash TEXT NOT NULL UNIQUE,
    created_ms BIGINT NOT NULL,
    revoked_ms BIGINT
);

CREATE TABLE fields (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    cell_length_m DOUBLE PRECISION NOT NULL,
    cell_width_m DOUBLE PRECISION NOT NULL,
    lean_deg DOUBLE PRECISION NOT NULL,
    cells_along INTEGER NOT NULL,
    cells_across INTEGER NOT NULL,
    origin_lat DOUBLE PRECISION,
    origin_lon DOUBLE PRECISION,
    origin_bearing_deg DOUBLE PRECISION,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL
);

-- One prescription a field, replaced whole by each good upload. `document` is the
-- canonical JSON form (unit, default rate, the cells given), which is also what GET
-- answers.
CREATE TABLE prescriptions (
    field_id INTEGER PRIMARY KEY REFERENCES fields (id) ON DELETE CASCADE,
    document TEXT NOT NULL,
    source_format TEXT NOT NULL,
    uploaded_ms BIGINT NOT NULL
);

CREATE TABLE implements (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    working_width_m DOUBLE PRECISION NOT NULL,
    wheel_diameter_m DOUBLE PRECISION NOT NULL,
    sensors TEXT NOT NULL,
    primary_sensor TEXT NOT NULL,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL
);

-- A calibration or validation setup. `sensors` (a JSON array) are the implement's sensors
-- when the setup was made, `coefficients` (a JSON object) the given ones of a validation.
CREATE TABLE calibrations (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    implement_id INTEGER NOT NULL REFERENCES implements (id),
    pole_spacing_m DOUBLE PRECISION NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('calibration', 'validation')),
    sensors TEXT NOT NULL,
    coefficients TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);

-- One run past the poles: its readings as the JSON of the API's run shape.
CREATE TABLE calibration_runs (
    id INTEGER PRIMARY KEY,
    calibration_id INTEGER NOT NULL REFERENCES calibrations (id) ON DELETE CASCADE,
    readings TEXT NOT NULL,
    source TEXT NOT NULL CHECK (source IN ('typed', 'live')),
    created_ms BIGINT NOT NULL
);

CREATE INDEX calibration_runs_by_calibration ON calibration_runs (calibration_id);
CREATE INDEX calibrations_by_implement ON calibrations (implement_id);
CREATE INDEX api_tokens_by_user ON api_tokens (user_id);
CREATE INDEX sessions_by_user ON sessions (user_id);
