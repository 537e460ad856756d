-- An implement's sections, left to right in the driving direction (field-accuracy.md
-- section 4): a JSON array of {"width_m": ..}; empty for an implement that meters as one.
ALTER TABLE implements ADD COLUMN sections TEXT NOT NULL DEFAULT '[]';
