# js-calibration
# The typed-run table's boxes, for screen readers.
cal-js-pole-of-row = pole of row { $row }
cal-js-raw-at-pole = { $sensor } raw distance at pole { $pole } (m)
# A reading that could not be read: its pole (as typed), sensor, and what is wrong.
cal-js-unread = pole { $pole }, { $sensor }: { $problem }
cal-js-unread-pole = the pole of row { $row }: { $problem }
cal-js-save-run = Save the run
cal-js-not-saved = Not saved:
cal-js-not-saved-because = Not saved: { $message }
# $count: how many readings (for the plural); $percent: the deviation slip explains, formatted.
cal-js-implausible = { $count ->
        [one] This reading is
       *[other] These readings are
    } further from the pole than wheel slip explains (more than { $percent } %). Check for a typing error:
cal-js-implausible-reading = pole { $pole }, { $sensor }: { $raw } m read where the pole is at { $truth } m ({ $off } % off)
cal-js-correct-or-save = Correct it, or press “Save anyway” to keep the run as typed.
cal-js-save-anyway = Save anyway
# A problem the server found with the run, at its pole (and sensor).
cal-js-problem-at-pole = pole { $pole }: { $message }
cal-js-problem-at-sensor = pole { $pole }, { $sensor }: { $message }
# Between the items of a list ("encoder: 650 m, proximity: 720 m").
cal-js-list-separator = {", "}
cal-js-capacity-sensor = { $sensor }: { $length } m
cal-js-capacity = Supported row length — { $sensors } (allowed error { $allowed } m)
cal-js-no-readings = No readings yet.
# A pole recorded live: its number, its true distance, and each sensor's reading.
cal-js-live-pole = pole { $pole } at { $distance } m: { $readings }
cal-js-live-reading = { $sensor } { $distance } m
