-- The device log's rows name their device and boot without foreign keys, on PostgreSQL
-- only. Checking the two keys was more than half of the log writer's time here (a lookup
-- and a row lock in `devices` and in `device_boots` for every stored row, through a
-- trigger each; docs/benchmarks.md), where SQLite checks a key with one b-tree lookup.
--
-- What the keys promised still holds, by two rules:
-- - the log writer stores rows only for the device signed in on the connection and for
--   a boot it has opened for that device (`LogDb::open_boot`, server/src/db/log), both
--   read from these tables first;
-- - a device or a boot is never deleted: no route does it, and the triggers below refuse
--   it, so no row of the log can come to name a device or a boot that is gone.
ALTER TABLE device_log DROP CONSTRAINT device_log_device_id_fkey;
ALTER TABLE device_log DROP CONSTRAINT device_log_boot_id_fkey;

CREATE FUNCTION refuse_delete_named_by_log() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    RAISE EXCEPTION 'the device log names rows of %: they are never deleted', TG_TABLE_NAME;
END
$$;

CREATE TRIGGER devices_kept_for_the_log BEFORE DELETE OR TRUNCATE ON devices
    FOR EACH STATEMENT EXECUTE FUNCTION refuse_delete_named_by_log();
CREATE TRIGGER device_boots_kept_for_the_log BEFORE DELETE OR TRUNCATE ON device_boots
    FOR EACH STATEMENT EXECUTE FUNCTION refuse_delete_named_by_log();
