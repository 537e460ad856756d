-- Reference marks along a field's rows (field-accuracy.md section 1): a JSON array of
-- metres from the start edge, ascending; '[]' for a field without marks. And the row's
-- true length when it is not a whole number of cells (NULL: cells_along * cell_length_m).
ALTER TABLE fields ADD COLUMN marks_m TEXT NOT NULL DEFAULT '[]';
ALTER TABLE fields ADD COLUMN row_length_m DOUBLE PRECISION;
