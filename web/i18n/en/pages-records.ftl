# Products, the application record, nutrients and notes (issue 30).

## The header
nav-products = Products
nav-records = Records

## Products
prod-title = Product { $name }
prod-intro = What the jobs spread, with its nutrients in percent of mass: a job that names one gives the nitrogen, phosphate, potash and sulphur it applied in every record.
prod-product = Product
prod-contents = Contents
prod-form = Form
prod-jobs = Jobs
prod-actions = Actions
prod-solid = solid
prod-liquid = liquid
# $density: kg a litre, as typed.
prod-liquid-density = liquid, { $density } kg/L
prod-name = Name
prod-n = Nitrogen (N)
prod-p2o5 = Phosphate (P₂O₅)
prod-k2o = Potash (K₂O)
prod-s = Sulphur (S)
prod-density = Density
prod-density-hint = (kg/L, a liquid only)
prod-add = Add product
prod-save = Save product
prod-new = New product
prod-none = No products yet.
prod-delete = Delete
prod-delete-confirm = Delete the product { $name }?
prod-kept = kept: a job used it
prod-used = A job used this product, so its record is computed with these contents: its name may change, but for other contents add a new product.

## The application record
rec-title = Application record
# $span: the first and the last day.
rec-span = Applications finished { $span }
rec-filter = Which applications
rec-from = From
rec-to = To
rec-all-fields = All fields
rec-show = Show
rec-print = Print
rec-farm-name = Farm name
rec-farm-name-save = Save the name
rec-none = No finished job in this span.
# $name: the job's name.
rec-job = job { $name }
rec-archived = archived
rec-area = Area worked
rec-product = Product
rec-no-product = none named
rec-amount = Product applied
rec-from-measured = measured by the meter
rec-from-commanded = as commanded
rec-source = Amounts
rec-nutrients = Nutrients applied
rec-notes = Notes
rec-no-notes = No notes yet.
# $who: the user's name and the time.
rec-notes-by = by { $who }
# $when: the date and time, UTC.
rec-printed = Printed { $when }

## Notes
notes-key = Note
notes-heading = Notes on the job
notes-placeholder = Weather, crop, who drove …
notes-save = Save note
notes-close = Close
notes-edit = Change the notes (every version is kept)

## The jobs list's filter
jobs-filter = Filter the jobs
jobs-filter-from = Started from
jobs-filter-to = to
jobs-filter-show = Filter
jobs-filter-clear = Show all
jobs-product-none = none
