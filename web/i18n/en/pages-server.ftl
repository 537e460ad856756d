# Words the server writes into the pages: titles, lists and states.
srv-area-of = { $part } of { $whole } { $unit }
srv-never = never
srv-seconds-ago = { $count } s ago
srv-minutes-ago = { $count } min ago
srv-hours-ago = { $count } h ago
srv-days-ago = { $count } days ago
srv-in-seconds = in { $count } s
srv-in-minutes = in { $count } min
srv-in-hours = in { $count } h
srv-in-days = in { $count } days
srv-field-grid = { $along } x { $across } cells of { $length } m x { $width } m, lean { $lean }°
srv-field-origin = { $lat }, { $lon }, bearing { $bearing }°
srv-field-not-on-map = not placed on a map
srv-field-no-marks = no reference marks
srv-field-marks = reference marks at { $marks } m
srv-sensor-wheel = { $name } ({ $pulses } pulses/rev)
srv-sensor-meter = { $name } (the meter)
srv-delay-none = none: meters at once
srv-delay-ahead = { $seconds } s: each rate is commanded that long ahead
srv-none = none
srv-sections-none = none: meters as one
srv-no-run-yet = { $name }: no run yet
srv-not-measured-yet = not measured yet
srv-run-live = live, from marker keys
srv-run-typed = typed in
srv-off-stopped = meter stopped: no pulses while applying (empty hopper, broken drive)
srv-off-lag = meter lag: within the response time after a rate change
srv-off-low = meter low: steadily below (catch test, worn roller, bridging product)
srv-off-high = meter high: steadily above (catch test, wrong setting)
srv-create-field = Create field
srv-add-implement = Add implement
srv-save-changes = Save changes
srv-password-set = set by the user
srv-password-expired = one-time, expired: set a new one
srv-password-expires = one-time, expires { $when }
srv-password-one-time = one-time, to be changed
srv-title-password = Change password
srv-title-new-field = New field
srv-title-calibrations = Calibration runs
srv-title-edit = Edit { $name }
srv-title-cab = Cab: { $name }
srv-title-report = Report: { $name }
srv-title-https = Keeping the cab's screen on: https

## The report's slip profile and the record placed after the fact
srv-anchor-mark = a marker press at its reference mark
srv-anchor-marks = a marker press at one of its { $count } reference marks
srv-anchor-row = a pass end within the pass check's tolerance of its row length, { $row } m
srv-anchor-either = { $a } or { $b }
srv-slip-learned = Learned from { $passes }, in { $bin } m stretches from the start edge: { $low } to { $high } (what the job corrects pass { $pass } with). Dashed: { $reference }, { $u }, one figure for the whole row.
srv-slip-learned-gaps = Learned from { $passes }, in { $bin } m stretches from the start edge: { $low } to { $high } (what the job corrects pass { $pass } with; no pass measured the stretches left blank, where the correction in force applies). Dashed: { $reference }, { $u }, one figure for the whole row.
srv-slip-none = No slip profile: no pass has yet measured a segment of at least { $segment } m between two anchors (reference marks, or a row length on the field).
srv-slip-none-neither = No slip profile: no pass has yet measured a segment of at least { $segment } m between two anchors (reference marks, or a row length on the field, and this field has neither).
srv-stays = { $count ->
    [one] { $count } stay
   *[other] { $count } stays
}
srv-placed = The record was placed after the fact: { $stays } moved by { $mean } m on average, { $max } m at most (each end against where the job had it live; the map and the downloads show it placed).
srv-placed-none-field = None of the record was placed after the fact: the field has no reference marks and no row length, so no pass could meet an anchor to place it by.
srv-placed-none = None of the record was placed after the fact: no pass met an anchor ({ $offered }).
srv-no-pass = no pass
srv-pass = pass { $pass }
srv-passes-run = passes { $first }–{ $last }
srv-passes-and = passes { $passes } and { $last }
srv-list-separator = {", "}
srv-plot-from-start = metres from the start edge
srv-plot-slip = slip u (%)
srv-reference-calibration = the calibration's coefficient
srv-reference-given = the coefficient given by hand
srv-reference-none = no correction (u = 0)
srv-correction-calibration = calibration “{ $name }” ({ $each })
srv-correction-calibration-id = calibration { $id } ({ $each })
srv-correction-given = a coefficient given by hand ({ $each })
srv-correction-none = none: the wheel's slip was not corrected (u = 0)
srv-measured-delay = { $t50 } s, the median of { $changes } commanded changes (T50: until the measured rate covered half of each)
srv-plot-relative-error = Relative error against distance
srv-plot-true-distance = true distance (m)
srv-plot-relative-error-axis = relative error u_i (%)
srv-plot-remaining-error = Remaining error against distance
srv-plot-remaining-error-axis = remaining error (m)

## Error pages
srv-error-internal = Something went wrong on the server; its log has the cause.
srv-no-page = There is no page at { $path }: the link may be old, or the address mistyped.
