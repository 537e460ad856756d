# The implements list, the implement form and an implement's page with its meter.

## Shared: the list's columns and the implement page's facts
imp-implement = Gerät
imp-working-width = Arbeitsbreite
imp-wheel = Rad
imp-sensors = Sensoren
imp-positions-by = Positionierung über
imp-metering-delay = Dosierverzögerung
imp-sections = Teilbreiten
imp-actions = Aktionen
imp-delete = Löschen
imp-delete-confirm = Das Gerät { $name } löschen? Ein Gerät, das Aufträge oder Kalibrierungen verwendet haben, bleibt erhalten.
imp-new = Neues Gerät

## The implement form
imp-name = Name
imp-wheel-diameter = Durchmesser des Bodenrads
imp-sensors-on-wheel = Sensoren am Rad
# $n: the sensor's number, from 1.
imp-sensor-name = Name von Sensor { $n }
imp-optional = (optional)
imp-sensor-counts = Sensor { $n } zählt
imp-counts-wheel = das Bodenrad
imp-counts-meter = den Dosierantrieb (ein Dosiersensor)
imp-sensor-pulses = Sensor { $n }: Impulse pro Umdrehung
imp-sensor-pulses-hint = (P; keine bei einem Dosiersensor)
imp-primary-sensor = Sensor, der die Position des Geräts bestimmt
imp-metering-delay-hint = (s vom Mengenbefehl bis zur neuen Menge am Boden: Streuscheibe, pneumatisches Gestänge; 0 bis 30)
imp-section-widths = Breiten der Teilbreiten
imp-section-widths-hint = (m, in Fahrtrichtung von links nach rechts, durch Leerzeichen getrennt, zusammen die Arbeitsbreite; leer, wenn das Gerät als Ganzes dosiert)

## The implement page: its meter
imp-meter = Dosiersensor
imp-meter-sensor = Sensor
imp-product-per-pulse = Produkt pro Impuls
# After the product per pulse ("0.0084 kg"); $count: how many catch tests count.
imp-per-pulse-mean = pro Impuls, der Mittelwert aus { $count } { $count ->
        [one] Abdrehprobe
       *[other] Abdrehproben
    }
# Around how far apart the catch tests are ("2.1 %"), after the mean.
imp-spread-before = , Abweichung
imp-spread-after = {""}
imp-per-pulse-unknown = noch nicht bekannt: Erfassen Sie unten eine Abdrehprobe (nur mit einer messen Aufträge, was der Dosierer ausgebracht hat)
imp-measured-delay = Gemessene Verzögerung
# Right after the delay in seconds ("1.4 s").
imp-measured-delay-median = , die mittlere Ansprechzeit (Median, T50) aus { $changes } Mengenänderungen, die die letzten Aufträge gemessen haben
imp-measured-delay-in-use = : die verwendete Dosierverzögerung
imp-use-as-delay = Als Dosierverzögerung verwenden
imp-measured-delay-unknown = noch nicht gemessen: Abgeschlossene Aufträge mit einer Abdrehprobe messen sie bei jeder Mengenänderung, und 5 werden benötigt
imp-catch-tests = Abdrehproben
imp-no-catch-tests = Noch keine erfasst.
imp-test-made = erstellt
imp-test-pulses = Impulse
imp-test-caught = aufgefangen
imp-test-per-pulse = pro Impuls
imp-test-counts = zählt
imp-test-remove = entfernen
imp-test-counts-yes = ja
imp-test-counts-no = nein: mit dem früheren Dosiersensor erstellt
imp-test-remove-confirm = Diese Abdrehprobe entfernen? Das Produkt pro Impuls wird ohne sie neu berechnet; Aufträge behalten den Wert, mit dem sie begonnen haben.
imp-test-remove-button = Entfernen

## Recording a catch test
imp-record-title = Abdrehprobe erfassen
# The paragraph is: imp-record-intro-press [imp-start-counting] imp-record-intro-starts [imp-stop] imp-record-intro-stops
imp-record-intro-press = Fangen Sie das Produkt auf, das der Dosierer beim Drehen ausbringt, und wiegen Sie es. Die Bridge kann die Impulse des Dosiersensors zählen: Drücken Sie
imp-record-intro-starts = beim Anlaufen des Dosierers und
imp-record-intro-stops = beim Anhalten – oder geben Sie die Impulse selbst ein.
imp-start-counting = Zählen starten
imp-stop = Stopp
imp-count-from-bridge = Mit einer Bridge zählen
imp-device = Bridge
imp-device-online = (online)
imp-pulses = Impulse
imp-pulses-hint = (die des Dosiersensors, während Produkt aufgefangen wurde, 1 bis 1.000.000.000)
imp-product-caught = Aufgefangenes Produkt
imp-product-caught-hint = (mehr als 0, höchstens 10.000)
imp-measured-in = Gemessen in
imp-unit-kg = kg (gewogen)
imp-unit-litres = Liter (eine Flüssigkeit)
imp-record-submit = Abdrehprobe erfassen

## Changing an implement
imp-change-title = Ändern
imp-calibrations-notice = { $count } { $count ->
        [one] Kalibriereinstellung wurde
       *[other] Kalibriereinstellungen wurden
    } mit diesem Rad und diesen Sensoren gemessen, daher können Rad und Sensoren nicht geändert werden (ihre Messwerte würden andere Strecken bedeuten); ein neues Rad oder ein neuer Sensor ist ein neues Gerät.
imp-delete-implement = Gerät löschen
imp-all = Alle Geräte
