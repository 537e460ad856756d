# js-field
# The field form's drawing of the grid.
field-fill-in-grid = Fill in a valid grid to see it drawn.
field-grid-caption = { $along } × { $across } cells, rows { $length } m, columns { $width } m wide, { $area } ha. The red line is the start edge from corner O.
# After field-grid-caption, when the field has reference marks; $count is their number.
field-grid-caption-marks = {" "}The dashed lines are the { $count } reference marks.

# A field's rate map and prescription uploads.
field-no-prescription-yet = No prescription yet: upload one to colour the cells by rate.
field-summary = { $cells } cells ({ $given } given), { $min }–{ $max } { $unit }, mean { $mean }, { $total } { $product_unit } for the field
field-error-line = line
field-error-column = column
field-error-problem = problem
# Followed by a button for each of the Shapefile's numeric attributes.
field-choose-attribute = Choose the rate attribute:
field-preview-not-stored = Preview: not stored yet.
field-preview-title = Preview of { $name } — not stored yet
field-preview-source = Read from { $layer }: rates from the attribute { $attribute }, coordinates in { $coordinates }.
field-preview-source-overlapping = Read from { $layer }: rates from the attribute { $attribute }, coordinates in { $coordinates }; { $cells } cells lie under overlapping zones and take the later zone's rate.
field-preview-summary = { $given } of { $cells } cells from the file; rates { $min }–{ $max } { $unit }, mean { $mean }; { $total } { $product_unit } for the field's { $area }.
field-every-cell-given = The file gives a rate for every cell.
# The quoted label is pages-fields.ftl's field-default-rate.
field-left-out-zero = { $cells } cells the file leaves out get 0 { $unit }: no product at all there. If that is not meant, set “Rate of cells the file leaves out” and check the file again.
field-left-out-default = { $cells } cells the file leaves out get the default { $rate } { $unit }.
field-replace-prescription = Replace the current prescription
field-store-prescription = Store this prescription
field-not-checked-default-rate = Not checked: the rate of cells the file leaves out: { $problem }
field-stored = { $name } is stored: { $cells } cells.
