# The jobs pages: the list and the form that starts one (jobs.html), the live map
# (job.html), the job report (report.html) and the cab page (cab.html).

## The list of jobs and the form that starts one
jobs-job = Auftrag
jobs-state = Status
jobs-field = Feld
jobs-device = Bridge
jobs-started = Gestartet
jobs-pages = Seiten
jobs-state-running = läuft
jobs-state-finished = beendet
jobs-link-map = Karte
jobs-link-cab = Kabine
jobs-link-report = Bericht
jobs-finish-confirm = { $name } beenden? Die Bridge wird freigegeben, und das Protokoll wächst nicht weiter.
jobs-finish = Beenden
jobs-archive = { $name } archivieren
# $count: how many jobs are archived.
jobs-archived-summary = Archivierte Aufträge ({ $count }): vollständig aufbewahrt, Protokolle und Downloads unverändert
jobs-bring-back = { $name } zurückholen
jobs-start-heading = Auftrag starten
jobs-start-needs = Ein Auftrag braucht ein Feld mit Applikationskarte, ein Gerät und eine Bridge.
jobs-name = Name
jobs-no-prescription = (keine Applikationskarte)
jobs-implement = Gerät
jobs-correction = Korrektur aus einer Kalibrierung
jobs-correction-none = keine: den Koeffizienten unten verwenden
# In a calibration's option: "Spring check (implement 3, 2 runs)".
jobs-calibration-implement = Gerät { $implement }
jobs-calibration-runs =
    { $count ->
        [one] { $count } Fahrt
       *[other] { $count } Fahrten
    }
jobs-one-coefficient = Oder ein Schlupfkoeffizient für alle Sensoren
jobs-first-pass = Erste Überfahrt
jobs-first-pass-forward = vorwärts, von der Startkante weg
jobs-first-pass-reverse = rückwärts, auf sie zu
jobs-start = Starten

## The live map
jobs-cab-page = Kabinenansicht
jobs-as-applied-report = Ausbringbericht
jobs-finish-confirm-recompute = { $name } beenden? Die Bridge wird freigegeben, und das Protokoll wächst nicht weiter; es kann weiterhin neu berechnet werden.
jobs-finish-job = Auftrag beenden
jobs-connecting = Verbindung zum Server wird aufgebaut…
jobs-map-view = Kartenansicht
jobs-zoom-in = Vergrößern
jobs-zoom-out = Verkleinern
jobs-whole-field = Ganzes Feld
jobs-go-to-implement = Zum Gerät
jobs-follow-implement = Dem Gerät folgen
jobs-colour-by = Bearbeitete Abschnitte einfärben nach
jobs-colour-prescribed = vorgegebener Ausbringmenge
jobs-colour-commanded = befohlener Ausbringmenge
jobs-colour-measured = gemessener Ausbringmenge (Dosiersensor)
jobs-live-map-label = Das Feld nach Ausbringmenge eingefärbt, mit dem Gerät und den bearbeiteten Zellen
jobs-live-state = Aktueller Stand
jobs-live-cell = Zelle
jobs-live-rate = Ausbringmenge
jobs-pass = Überfahrt
jobs-distance-corrected = Strecke, korrigiert
jobs-distance-raw = Strecke, roh
jobs-uncertainty = Unsicherheit entlang der Reihe
jobs-anchors = Erfasste Referenzmarken
jobs-anchors-none = keine Referenzmarken auf diesem Feld
jobs-slip-coefficient = Schlupfkoeffizient
jobs-sections = Teilbreiten
jobs-sections-none = keine: das Gerät dosiert als Ganzes
jobs-speed = Geschwindigkeit
jobs-flow = Durchfluss
jobs-measured = Gemessen
jobs-worked = Bearbeitet
jobs-bridge = Bridge

## The job report
jobs-product = Produkt
jobs-applied = Ausgebracht
jobs-prescribed-worked = Vorgegeben auf der bearbeiteten Fläche
jobs-applied-against-prescribed = Ausgebracht gegenüber vorgegeben
jobs-prescribed-field = Vorgegeben für das ganze Feld
jobs-measured-by-meter = Vom Dosiersensor gemessen
jobs-measured-against-commanded = Gemessen gegenüber befohlen
jobs-measured-against-prescribed = Gemessen gegenüber vorgegeben
jobs-metering-response = Ansprechzeit der Dosierung
jobs-coverage = Abdeckung
jobs-area-worked = Bearbeitete Fläche
jobs-of-field = Anteil am Feld
jobs-cells-worked = Bearbeitete Zellen
jobs-cells-missed = Ausgelassene Zellen
# $count: how many cells; $cells: the first of them, "(3, 4) (3, 5)".
jobs-cells-missed-some = { $count } mit vorgegebener Menge, aber nie bearbeitet: { $cells }
jobs-the-job = Der Auftrag
jobs-slip-correction = Schlupfkorrektur
jobs-stays-recorded = Erfasste Aufenthalte
jobs-sealed-record = Versiegelter Nachweis
jobs-sealed-version = Version { $version }, Kettenkopf
jobs-sealing = Wird versiegelt (der Auftrag wurde gerade beendet oder neu berechnet): gleich neu laden
jobs-not-sealed = Wird versiegelt, sobald der Auftrag beendet ist
jobs-not-commanded = Nicht befohlen
jobs-not-commanded-none = keine: Jeder Aufenthalt bekam die Ausbringmenge, die der Auftrag für ihn befohlen hat
# $count: how many stays; $amount: their area and product, "0.0123 ha, 1.5 kg".
jobs-not-commanded-some = { $count } Aufenthalte, { $amount }: Der Regler hatte dort eine andere Ausbringmenge als die des Auftrags (die zuletzt erhaltene, während die Verbindung unterbrochen war); auf der Karte schraffiert, in der Tabelle und in den Downloads markiert
jobs-downloads = Herunterladen:
jobs-slip-heading = Schlupf entlang der Reihe
jobs-report-map-label = Ausgebrachte gegenüber vorgegebener Ausbringmenge, Zelle für Zelle
jobs-report-map-caption = Die Farbe jeder Zelle ist ihre vorgegebene Ausbringmenge. Jeder bearbeitete Abschnitt ist umrandet darüber gezeichnet, in der Farbe der dort ausgebrachten Menge, und zwar dort, wo die Referenzmarken ihn nachträglich verortet haben, sofern sie das taten; eine Zelle ohne Umrandung hat nichts bekommen. Ein bernsteinfarben schraffierter Abschnitt war nicht befohlen: Der Regler hatte dort eine andere Ausbringmenge als die des Auftrags, die zuletzt erhaltene.
jobs-recompute-heading = Mit einer anderen Kalibrierung neu berechnen
jobs-recompute-intro = Das Protokoll wird aus dem unveränderten Log der Impulse und Tasten neu berechnet. Ausgangspunkt ist die Korrektur, mit der der Auftrag läuft; was sich ändern würde, wird angezeigt, bevor etwas ersetzt wird.
jobs-calibration = Kalibrierung
# After the calibration the job runs with, in the recompute form.
jobs-calibration-the-jobs = (die des Auftrags)
jobs-recompute-show = Änderungen anzeigen
jobs-col-record = Protokoll
jobs-col-cells-worked = bearbeitete Zellen
jobs-col-cells-off = Zellen mit über 10 % Abweichung
jobs-col-cells-missed = ausgelassene Zellen
jobs-col-applied = ausgebracht
jobs-col-prescribed-worked = vorgegeben auf der bearbeiteten Fläche
jobs-recompute-replace = Protokoll ersetzen
jobs-recompute-keep = Unverändert lassen
jobs-off-rate = Abweichende Ausbringmenge
jobs-off-rate-caption = Wo die vom Dosiersensor gemessene Ausbringmenge über mehr als 5 m um mehr als den zulässigen Anteil des Auftrags von der befohlenen abwich, und warum
jobs-col-pass = Überfahrt
jobs-col-section = Teilbreite
# Column headings followed by their unit: "from (m)", "to (m)", "cells (m, n)".
jobs-col-from = von
jobs-col-to = bis
jobs-col-cells = Zellen
jobs-col-commanded = befohlen
jobs-col-measured = gemessen
jobs-col-cause = Ursache
jobs-cell-by-cell = Zelle für Zelle
# $unit: the rate's unit, "kg/ha".
jobs-cells-caption = Vorgegeben gegenüber ausgebracht, { $unit }; eine Abweichung über 10 % ist markiert
jobs-col-prescribed = vorgegeben
jobs-col-difference = Abweichung
# Followed by " (ha)".
jobs-col-worked = bearbeitet
# $unit: the product's unit, "kg".
jobs-col-product-unit = Produkt ({ $unit })
# $count: how many rows the table leaves out.
jobs-more-rows = { $count } weitere bearbeitete Zellen: Die Downloads enthalten alle.
jobs-stays = Aufenthalte
# "placed (m, after the fact)": where the anchors placed a stay afterwards.
jobs-col-placed = verortet
jobs-col-placed-after = nachträglich
# Followed by " (ha)".
jobs-col-area = Fläche
jobs-col-rate = Ausbringmenge
jobs-col-measured-unit = gemessen ({ $unit })
jobs-col-measured-rate = gemessene Ausbringmenge
jobs-col-section-from-left = (von links)

## The cab page
jobs-cab-home = wg: die wheelgrid-Übersicht
jobs-cab-map = Karte
jobs-finish-confirm-cab = { $name } beenden? Die Bridge wird freigegeben, und das Protokoll wächst nicht weiter.
jobs-cab-cell = Zelle
jobs-cab-rate = Ausbringmenge
jobs-key-pass-start = Überfahrt beginnen
jobs-key-pause = Pause
jobs-key-marker = Markierung
jobs-press-cancel = Abbrechen
jobs-press-keep = Behalten: Es zählt dort, wo ich gedrückt habe
jobs-press-drop = Verwerfen
