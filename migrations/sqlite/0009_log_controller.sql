-- What the rate controller got as a result of each message (docs/bridge-protocol.md,
-- version 2): NULL for the command the server computed (a protocol-1 message that came
-- in time, an office key, every row from before), 'held' for a protocol-1 message from a
-- backlog (it commanded nothing), or a protocol-2 bridge's report: 'unchanged' or the
-- command as JSON. The record follows it.
ALTER TABLE device_log ADD COLUMN controller TEXT;
