# js-calibration
# The typed-run table's boxes, for screen readers.
cal-js-pole-of-row = Stange in Zeile { $row }
cal-js-raw-at-pole = { $sensor } rohe Strecke an Stange { $pole } (m)
# A reading that could not be read: its pole (as typed), sensor, and what is wrong.
cal-js-unread = Stange { $pole }, { $sensor }: { $problem }
cal-js-unread-pole = die Stange in Zeile { $row }: { $problem }
cal-js-save-run = Fahrt speichern
cal-js-not-saved = Nicht gespeichert:
cal-js-not-saved-because = Nicht gespeichert: { $message }
# $count: how many readings (for the plural); $percent: the deviation slip explains, formatted.
cal-js-implausible = { $count ->
        [one] Dieser Messwert liegt
       *[other] Diese Messwerte liegen
    } weiter von der Stange entfernt, als Radschlupf erklärt (mehr als { $percent } %). Prüfen Sie auf einen Tippfehler:
cal-js-implausible-reading = Stange { $pole }, { $sensor }: { $raw } m gemessen, wo die Stange bei { $truth } m steht ({ $off } % daneben)
cal-js-correct-or-save = Korrigieren Sie den Fehler, oder drücken Sie „Trotzdem speichern“, um die Fahrt wie eingegeben zu behalten.
cal-js-save-anyway = Trotzdem speichern
# A problem the server found with the run, at its pole (and sensor).
cal-js-problem-at-pole = Stange { $pole }: { $message }
cal-js-problem-at-sensor = Stange { $pole }, { $sensor }: { $message }
# Between the items of a list ("encoder: 650 m, proximity: 720 m").
cal-js-list-separator = {", "}
cal-js-capacity-sensor = { $sensor }: { $length } m
cal-js-capacity = Unterstützte Reihenlänge — { $sensors } (zulässiger Fehler { $allowed } m)
cal-js-no-readings = Noch keine Messwerte.
# A pole recorded live: its number, its true distance, and each sensor's reading.
cal-js-live-pole = Stange { $pole } bei { $distance } m: { $readings }
cal-js-live-reading = { $sensor } { $distance } m
