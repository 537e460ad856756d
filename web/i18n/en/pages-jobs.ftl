# The jobs pages: the list and the form that starts one (jobs.html), the live map
# (job.html), the job report (report.html) and the cab page (cab.html).

## The list of jobs and the form that starts one
jobs-job = Job
jobs-state = State
jobs-field = Field
jobs-device = Device
jobs-started = Started
jobs-pages = Pages
jobs-state-running = running
jobs-state-finished = finished
jobs-link-map = map
jobs-link-cab = cab
jobs-link-report = report
jobs-finish-confirm = Finish { $name }? Its device is set free and its record stops growing.
jobs-finish = Finish
jobs-archive = Archive { $name }
# $count: how many jobs are archived.
jobs-archived-summary = Archived jobs ({ $count }): kept whole, their records and downloads as they were
jobs-bring-back = Bring back { $name }
jobs-start-heading = Start a job
jobs-start-needs = A job needs a field with a prescription, an implement and a device.
jobs-name = Name
jobs-no-prescription = (no prescription)
jobs-implement = Implement
jobs-correction = Correction from a calibration
jobs-correction-none = none: use the coefficient below
# In a calibration's option: "Spring check (implement 3, 2 runs)".
jobs-calibration-implement = implement { $implement }
jobs-calibration-runs =
    { $count ->
        [one] { $count } run
       *[other] { $count } runs
    }
jobs-one-coefficient = Or one slip coefficient for every sensor
jobs-first-pass = First pass
jobs-first-pass-forward = forward, away from the start edge
jobs-first-pass-reverse = reverse, towards it
jobs-start = Start

## The live map
jobs-cab-page = Cab page
jobs-as-applied-report = As-applied report
jobs-finish-confirm-recompute = Finish { $name }? Its device is set free and its record stops growing; it can still be recomputed.
jobs-finish-job = Finish job
jobs-connecting = Connecting to the server…
jobs-map-view = Map view
jobs-zoom-in = Zoom in
jobs-zoom-out = Zoom out
jobs-whole-field = Whole field
jobs-go-to-implement = Go to the implement
jobs-follow-implement = Follow the implement
jobs-colour-by = Colour the worked stretches by
jobs-colour-prescribed = prescribed rate
jobs-colour-commanded = commanded rate
jobs-colour-measured = measured rate (meter)
jobs-live-map-label = The field coloured by rate, with the implement and the cells worked
jobs-live-state = Live state
jobs-live-cell = cell
jobs-live-rate = rate
jobs-pass = Pass
jobs-distance-corrected = Distance, corrected
jobs-distance-raw = Distance, raw
jobs-uncertainty = Uncertainty along the row
jobs-anchors = Reference marks taken
jobs-anchors-none = no reference marks on this field
jobs-slip-coefficient = Slip coefficient
jobs-sections = Sections
jobs-sections-none = none: the implement meters as one
jobs-speed = Speed
jobs-flow = Flow
jobs-measured = Measured
jobs-worked = Worked
jobs-bridge = Bridge

## The job report
jobs-product = Product
jobs-applied = Applied
jobs-prescribed-worked = Prescribed where worked
jobs-applied-against-prescribed = Applied against prescribed
jobs-prescribed-field = Prescribed for the whole field
jobs-measured-by-meter = Measured by the meter
jobs-measured-against-commanded = Measured against commanded
jobs-measured-against-prescribed = Measured against prescribed
jobs-metering-response = Metering response
jobs-coverage = Coverage
jobs-area-worked = Area worked
jobs-of-field = Of the field
jobs-cells-worked = Cells worked
jobs-cells-missed = Cells missed
# $count: how many cells; $cells: the first of them, "(3, 4) (3, 5)".
jobs-cells-missed-some = { $count } due product and never worked: { $cells }
jobs-the-job = The job
jobs-slip-correction = Slip correction
jobs-stays-recorded = Stays recorded
jobs-sealed-record = Sealed record
jobs-sealed-version = Version { $version }, chain head
jobs-sealing = Being sealed (the job was finished or recomputed just now): reload in a moment
jobs-not-sealed = Sealed when the job finishes
jobs-not-commanded = Not commanded
jobs-not-commanded-none = none: every stay got the rate the job commanded for it
# $count: how many stays; $amount: their area and product, "0.0123 ha, 1.5 kg".
jobs-not-commanded-some = { $count } stays, { $amount }: the controller had another rate there than the job's (the last it was given, while the link was down), shown hatched on the map and marked in the table and the downloads
jobs-downloads = Downloads:
jobs-slip-heading = Slip along the row
jobs-report-map-label = Applied rate against prescribed rate, cell by cell
jobs-report-map-caption = Each cell's colour is its prescribed rate. Every stretch worked is drawn over it, outlined, in the colour of the rate applied there, where the anchors placed it after the fact when they did; a cell with no outline got nothing. A stretch hatched in amber was not commanded: the controller had another rate there than the job's, the last it was given.
jobs-recompute-heading = Recompute with another calibration
jobs-recompute-intro = The record is worked out again from the unchanged log of pulses and keys. It starts from the correction the job runs with; what would change is shown before anything is replaced.
jobs-calibration = Calibration
# After the calibration the job runs with, in the recompute form.
jobs-calibration-the-jobs = (the job's)
jobs-recompute-show = Show what would change
jobs-col-record = record
jobs-col-cells-worked = cells worked
jobs-col-cells-off = cells off by over 10 %
jobs-col-cells-missed = cells missed
jobs-col-applied = applied
jobs-col-prescribed-worked = prescribed where worked
jobs-recompute-replace = Replace the record
jobs-recompute-keep = Keep it as it is
jobs-off-rate = Off rate
jobs-off-rate-caption = Where the meter's measured rate was off the commanded one by more than the job's off-rate fraction over more than 5 m, and why
jobs-col-pass = pass
jobs-col-section = section
# Column headings followed by their unit: "from (m)", "to (m)", "cells (m, n)".
jobs-col-from = from
jobs-col-to = to
jobs-col-cells = cells
jobs-col-commanded = commanded
jobs-col-measured = measured
jobs-col-cause = cause
jobs-cell-by-cell = Cell by cell
# $unit: the rate's unit, "kg/ha".
jobs-cells-caption = Prescribed against applied, { $unit }; a difference over 10 % is marked
jobs-col-prescribed = prescribed
jobs-col-difference = difference
# Followed by " (ha)".
jobs-col-worked = worked
# $unit: the product's unit, "kg".
jobs-col-product-unit = product ({ $unit })
# $count: how many rows the table leaves out.
jobs-more-rows = { $count } more cells worked: the downloads hold every one.
jobs-stays = Stays
# "placed (m, after the fact)": where the anchors placed a stay afterwards.
jobs-col-placed = placed
jobs-col-placed-after = after the fact
# Followed by " (ha)".
jobs-col-area = area
jobs-col-rate = rate
jobs-col-measured-unit = measured ({ $unit })
jobs-col-measured-rate = measured rate
jobs-col-section-from-left = (from the left)

## The cab page
jobs-cab-home = wg: the wheelgrid dashboard
jobs-cab-map = Map
jobs-finish-confirm-cab = Finish { $name }? The device is set free and the record stops growing.
jobs-cab-cell = Cell
jobs-cab-rate = Rate
jobs-key-pass-start = Pass start
jobs-key-pause = Pause
jobs-key-marker = Marker
jobs-press-cancel = Cancel
jobs-press-keep = Keep it: it counts where I pressed it
jobs-press-drop = Drop it
