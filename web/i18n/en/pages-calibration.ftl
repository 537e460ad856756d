# The calibrations list with its form for a new one, and a calibration setup's page.

## The list and the new-setup form
cal-col-run = Run
cal-col-kind = Kind
cal-col-poles-every = Poles every
cal-col-runs = Runs
cal-col-implement = Implement
# A setup's kind, as lists and its page show it.
cal-kind-calibration = calibration
cal-kind-validation = validation
cal-new = New calibration run
cal-implement-first = Add an implement first: its sensors are what a calibration measures.
cal-name = Name
cal-name-placeholder = North 12, autumn
cal-implement = Implement
cal-pole-spacing = Distance between poles
cal-kind = Kind
cal-kind-calibration-option = calibration: measure u
cal-kind-validation-option = validation: check a coefficient
cal-coefficients-legend = The coefficient each sensor was driven with
cal-create = Create

## A setup's page
# After the kind: "poles every 25 m".
cal-poles-every = poles every { $spacing }
cal-run-count = { $count } { $count ->
        [one] run
       *[other] runs
    }
cal-delete-setup-confirm = Delete this setup and all its runs? A setup a job was started with is kept with that job's record.
cal-delete-setup = Delete setup
cal-rename = Rename
cal-slip-coefficient = slip coefficient u =
cal-least-squares = least-squares scale k = { $k }
cal-pole-by-pole = { $sensor }: pole by pole
cal-pole-by-pole-caption = Readings of { $sensor }, mean over runs; errors are |corrected − true|
cal-th-pole = pole
cal-th-true = true (m)
cal-th-raw = raw (m)
cal-th-corrected = corrected (m)
cal-th-error-mean = error, mean (m)
cal-th-error-worst = error, worst (m)

## Its runs
cal-runs-title = Runs
cal-no-runs = No runs stored yet.
cal-th-run = run
cal-th-how = how
cal-th-added = added
cal-th-poles = poles
cal-th-furthest = furthest reading from its pole
cal-th-remove = remove
cal-run-implausible = — more than slip explains: a typing error?
cal-remove-run-confirm = Remove run { $number }? The results are worked out again without it; jobs keep the coefficients they started with.
cal-remove-run = Remove run { $number }

## Its plots and the row length it supports
cal-errors-title = Relative error against distance
cal-errors-alt = Relative error u_i of each sensor against the true distance
cal-capacity-title = The row length this calibration supports
cal-cell-length = Cell length along the rows
cal-tolerance = Tolerance
cal-tolerance-hint = (tau, % of the cell length)
cal-judge-by = Judge by
cal-judge-mean = the mean error
cal-judge-max = the worst error
cal-capacity-alt = Remaining error of each sensor against the true distance, with the tolerance line

## Adding a run
cal-add-run = Add a run
cal-typed-title = Typed in from a hand-logged run
cal-th-sensor-raw = { $sensor } raw (m)
cal-add-pole = Add a pole
cal-save-run = Save the run
cal-live-title = Live, from a bridge
# The paragraph is: cal-live-recording [marker, the bridge's key] cal-live-at-each-pole
cal-live-recording = Recording from device { $device }: press
cal-live-at-each-pole = at each pole.
cal-live-stop = Stop and save the run
cal-device = Device
cal-device-online = (online)
cal-live-start = Start recording at pole 0
