-- Finished jobs can be archived: kept whole (their log and as-applied record stay), but
-- out of the jobs list's way. NULL while the job is not archived.
ALTER TABLE jobs ADD COLUMN archived_ms BIGINT;
