# The field pages: the list of fields, the field form, and a field with its prescription.

## The list of fields
field-new = New field
field-col-field = Field
field-col-grid = Grid
field-col-area = Area
field-prescription = Prescription
field-col-on-map = On the map
field-prescription-yes = yes
field-prescription-none = none
field-none-yet = No field yet.

## The field form
field-name = Name
field-name-placeholder = North 12
field-grid = Grid
field-grid-locked = The field has a prescription for this grid, so the grid cannot change: delete the prescription first to lay out another.
field-cell-length = Cell length along the rows
field-cell-width = Cell width along the start edge
field-lean = Lean of the start edge from square
field-cells-along = Cells along the rows
field-cells-across = Cells across the field
field-along-rows = Along the rows (optional)
field-marks = Reference marks
field-marks-hint = m from the start edge, separated by spaces
# Before and after the bridge's key, <b>marker</b>, which stays as it is.
field-marks-help-before = Poles or crossing tracks inside the field. The driver presses
field-marks-help-after = at each, and the job takes its position from the mark, so long rows stay in their cells.
field-row-length = Row length, measured
field-row-length-hint = m from the start edge to the far end
# Before and after the bridge's key, <b>pass_end</b>, which stays as it is.
field-row-help-before = When the rows' true length is given, a
field-row-help-after = pressed at the far end is a mark too, and the job learns the field's slip pass by pass, so each pass is corrected with what the passes beside it measured. Leave it empty when unknown: the grid's whole cells are then the row, for the pass check only.
field-place = Place on the map (optional)
field-lat = Latitude of corner O
field-lon = Longitude of corner O
field-bearing = Bearing of the rows
field-bearing-hint = ° clockwise from north
field-drawing-label = Drawing of the grid

## A field and its prescription
field-cells = { $cells } cells
field-edit = Edit field
field-delete-confirm = Delete the field { $name } and its prescription? A field that jobs were worked on is kept: their records need it.
field-delete = Delete field
field-rate-map-label = The grid coloured by prescribed rate
# The upload's file label, in three pieces around <code>m,n,rate</code> and <code>rate</code>.
field-file-1 = File: CSV
field-file-2 = , JSON, GeoJSON polygons with a
field-file-3 = , a zipped Shapefile of zones, or ISOXML TaskData (zipped, or TASKDATA.XML)
field-unit = Unit (for CSV, GeoJSON and Shapefiles)
field-rate-attribute = Rate attribute
field-rate-attribute-hint = for a Shapefile; found when empty: the only number, or one named like rate, Tgt_Rate, target
field-default-rate = Rate of cells the file leaves out
field-check-file = Check the file
field-cancel = Cancel
field-download-csv = Download the prescription as CSV
field-remove-confirm = Remove the prescription of { $name }? Jobs keep the version they ran with; a new job needs a new upload.
field-remove = Remove the prescription
