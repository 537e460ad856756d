# The calibrations list with its form for a new one, and a calibration setup's page.

## The list and the new-setup form
cal-col-run = Fahrt
cal-col-kind = Art
cal-col-poles-every = Stangenabstand
cal-col-runs = Fahrten
cal-col-implement = Gerät
# A setup's kind, as lists and its page show it.
cal-kind-calibration = Kalibrierung
cal-kind-validation = Validierung
cal-new = Neue Kalibrierfahrt
cal-implement-first = Legen Sie zuerst ein Gerät an: Seine Sensoren sind das, was eine Kalibrierung misst.
cal-name = Name
cal-name-placeholder = Nord 12, Herbst
cal-implement = Gerät
cal-pole-spacing = Stangenabstand
cal-kind = Art
cal-kind-calibration-option = Kalibrierung: u messen
cal-kind-validation-option = Validierung: einen Koeffizienten prüfen
cal-coefficients-legend = Der Koeffizient, mit dem jeder Sensor gefahren wurde
cal-create = Anlegen

## A setup's page
# After the kind: "poles every 25 m".
cal-poles-every = Stangen alle { $spacing }
cal-run-count = { $count } { $count ->
        [one] Fahrt
       *[other] Fahrten
    }
cal-delete-setup-confirm = Diese Kalibriereinstellung und alle ihre Fahrten löschen? Eine Einstellung, mit der ein Auftrag gestartet wurde, bleibt mit dessen Aufzeichnung erhalten.
cal-delete-setup = Kalibriereinstellung löschen
cal-rename = Umbenennen
cal-slip-coefficient = Schlupfkoeffizient u =
cal-least-squares = Skalierung k nach kleinsten Quadraten = { $k }
cal-pole-by-pole = { $sensor }: Stange für Stange
cal-pole-by-pole-caption = Messwerte von { $sensor }, gemittelt über die Fahrten; Fehler sind |korrigiert − wahr|
cal-th-pole = Stange
cal-th-true = wahr (m)
cal-th-raw = roh (m)
cal-th-corrected = korrigiert (m)
cal-th-error-mean = Fehler, Mittel (m)
cal-th-error-worst = Fehler, größter (m)

## Its runs
cal-runs-title = Fahrten
cal-no-runs = Noch keine Fahrten gespeichert.
cal-th-run = Fahrt
cal-th-how = wie
cal-th-added = hinzugefügt
cal-th-poles = Stangen
cal-th-furthest = größte Abweichung eines Messwerts von seiner Stange
cal-th-remove = entfernen
cal-run-implausible = — mehr, als Schlupf erklärt: ein Tippfehler?
cal-remove-run-confirm = Fahrt { $number } entfernen? Die Ergebnisse werden ohne sie neu berechnet; Aufträge behalten die Koeffizienten, mit denen sie begonnen haben.
cal-remove-run = Fahrt { $number } entfernen

## Its plots and the row length it supports
cal-errors-title = Relativer Fehler über der Strecke
cal-errors-alt = Relativer Fehler u_i jedes Sensors über der wahren Strecke
cal-capacity-title = Die Reihenlänge, die diese Kalibrierung trägt
cal-cell-length = Zellenlänge entlang der Reihen
cal-tolerance = Toleranz
cal-tolerance-hint = (tau, % der Zellenlänge)
cal-judge-by = Beurteilen nach
cal-judge-mean = dem mittleren Fehler
cal-judge-max = dem größten Fehler
cal-capacity-alt = Verbleibender Fehler jedes Sensors über der wahren Strecke, mit der Toleranzlinie

## Adding a run
cal-add-run = Fahrt hinzufügen
cal-typed-title = Eingetippt aus einer von Hand protokollierten Fahrt
cal-th-sensor-raw = { $sensor } roh (m)
cal-add-pole = Stange hinzufügen
cal-save-run = Fahrt speichern
cal-live-title = Live, von einer Bridge
# The paragraph is: cal-live-recording [marker, the bridge's key] cal-live-at-each-pole
cal-live-recording = Aufzeichnung von Bridge { $device }: Drücken Sie
cal-live-at-each-pole = an jeder Markierungsstange.
cal-live-stop = Stoppen und Fahrt speichern
cal-device = Bridge
cal-device-online = (online)
cal-live-start = Aufzeichnung an Stange 0 starten
