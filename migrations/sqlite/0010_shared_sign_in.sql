-- What every server on one database must agree on for signing in (docs/security.md, V6
-- and V3/V4/V10), kept here rather than in each process.
--
-- `server_keys`: secrets the servers share, made once by whichever server starts first
-- (`INSERT ... ON CONFLICT DO NOTHING`, then read): the key that signs the sign-in form's
-- tokens and the device cookies, so a form fetched from one server signs in on another.
CREATE TABLE server_keys (
    name TEXT PRIMARY KEY,
    secret TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);

-- Wrong passwords per key (an address, an account, an account from one address, a device
-- cookie) and the wait they earned: every server counts into the same rows.
CREATE TABLE sign_in_strikes (
    subject TEXT PRIMARY KEY,
    failures BIGINT NOT NULL,
    until_ms BIGINT NOT NULL,
    last_ms BIGINT NOT NULL
);
CREATE INDEX sign_in_strikes_by_last ON sign_in_strikes (last_ms);

-- Sign-in form tokens already posted: each works once, right password or wrong, and is
-- forgotten here once it would have expired anyway.
CREATE TABLE used_sign_in_forms (
    nonce TEXT PRIMARY KEY,
    expires_ms BIGINT NOT NULL
);
CREATE INDEX used_sign_in_forms_by_expiry ON used_sign_in_forms (expires_ms);
