-- What every server on one database must agree on for signing in (as SQLite's 0010).
CREATE TABLE server_keys (
    name TEXT PRIMARY KEY,
    secret TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);

CREATE TABLE sign_in_strikes (
    subject TEXT PRIMARY KEY,
    failures BIGINT NOT NULL,
    until_ms BIGINT NOT NULL,
    last_ms BIGINT NOT NULL
);
CREATE INDEX sign_in_strikes_by_last ON sign_in_strikes (last_ms);

CREATE TABLE used_sign_in_forms (
    nonce TEXT PRIMARY KEY,
    expires_ms BIGINT NOT NULL
);
CREATE INDEX used_sign_in_forms_by_expiry ON used_sign_in_forms (expires_ms);
