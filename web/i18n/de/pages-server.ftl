# Words the server writes into the pages: titles, lists and states.
srv-area-of = { $part } von { $whole } { $unit }
srv-never = nie
srv-seconds-ago = vor { $count } s
srv-minutes-ago = vor { $count } min
srv-hours-ago = vor { $count } h
srv-days-ago = { $count ->
    [one] vor { $count } Tag
   *[other] vor { $count } Tagen
}
srv-in-seconds = in { $count } s
srv-in-minutes = in { $count } min
srv-in-hours = in { $count } h
srv-in-days = { $count ->
    [one] in { $count } Tag
   *[other] in { $count } Tagen
}
srv-field-grid = { $along } x { $across } Zellen zu { $length } m x { $width } m, Neigung { $lean }°
srv-field-origin = { $lat }, { $lon }, Richtung { $bearing }°
srv-field-not-on-map = nicht auf einer Karte verortet
srv-field-no-marks = keine Referenzmarken
srv-field-marks = Referenzmarken bei { $marks } m
srv-sensor-wheel = { $name } ({ $pulses } Impulse/Umdrehung)
srv-sensor-meter = { $name } (der Dosiersensor)
srv-delay-none = keine: dosiert sofort
srv-delay-ahead = { $seconds } s: jede Ausbringmenge wird so lange im Voraus befohlen
srv-none = keine
srv-sections-none = keine: dosiert als Ganzes
srv-no-run-yet = { $name }: noch keine Fahrt
srv-not-measured-yet = noch nicht gemessen
srv-run-live = live, über Markierungstasten
srv-run-typed = eingetippt
srv-off-stopped = Dosiersensor steht: keine Impulse beim Ausbringen (Behälter leer, Antrieb defekt)
srv-off-lag = Dosiersensor verzögert: innerhalb der Ansprechzeit nach einer Mengenänderung
srv-off-low = Dosiersensor zu niedrig: dauerhaft darunter (Abdrehprobe, abgenutzte Walze, Brückenbildung)
srv-off-high = Dosiersensor zu hoch: dauerhaft darüber (Abdrehprobe, falsche Einstellung)
srv-create-field = Feld anlegen
srv-add-implement = Gerät hinzufügen
srv-save-changes = Änderungen speichern
srv-password-set = vom Benutzer gesetzt
srv-password-expired = einmalig, abgelaufen: ein neues setzen
srv-password-expires = einmalig, läuft ab { $when }
srv-password-one-time = einmalig, muss geändert werden
srv-title-password = Passwort ändern
srv-title-new-field = Neues Feld
srv-title-calibrations = Kalibrierfahrten
srv-title-edit = { $name } bearbeiten
srv-title-cab = Kabine: { $name }
srv-title-report = Bericht: { $name }
srv-title-https = Den Bildschirm in der Kabine wach halten: https

## The report's slip profile and the record placed after the fact
srv-anchor-mark = ein Markierungsdruck an seiner Referenzmarke
srv-anchor-marks = ein Markierungsdruck an einer seiner { $count } Referenzmarken
srv-anchor-row = ein Überfahrtende innerhalb der Toleranz der Überfahrtprüfung zu seiner Reihenlänge, { $row } m
srv-anchor-either = { $a } oder { $b }
srv-slip-learned = Gelernt aus { $passes }, in Abschnitten zu { $bin } m ab der Startkante: { $low } bis { $high } (womit der Auftrag Überfahrt { $pass } korrigiert). Gestrichelt: { $reference }, { $u }, ein Wert für die ganze Reihe.
srv-slip-learned-gaps = Gelernt aus { $passes }, in Abschnitten zu { $bin } m ab der Startkante: { $low } bis { $high } (womit der Auftrag Überfahrt { $pass } korrigiert; die leeren Abschnitte hat keine Überfahrt gemessen, dort gilt die aktuelle Korrektur). Gestrichelt: { $reference }, { $u }, ein Wert für die ganze Reihe.
srv-slip-none = Kein Schlupfprofil: Noch keine Überfahrt hat einen Abschnitt von mindestens { $segment } m zwischen zwei Ankern gemessen (Referenzmarken oder eine Reihenlänge am Feld).
srv-slip-none-neither = Kein Schlupfprofil: Noch keine Überfahrt hat einen Abschnitt von mindestens { $segment } m zwischen zwei Ankern gemessen (Referenzmarken oder eine Reihenlänge am Feld, und dieses Feld hat keins von beiden).
srv-stays = { $count ->
    [one] { $count } Aufenthalt
   *[other] { $count } Aufenthalte
}
srv-placed = Das Protokoll wurde nachträglich verortet: { $stays } um durchschnittlich { $mean } m verschoben, höchstens { $max } m (jedes Ende gegenüber der Lage, die der Auftrag live hatte; Karte und Downloads zeigen es verortet).
srv-placed-none-field = Nichts im Protokoll wurde nachträglich verortet: Das Feld hat weder Referenzmarken noch eine Reihenlänge, also konnte keine Überfahrt einen Anker dafür treffen.
srv-placed-none = Nichts im Protokoll wurde nachträglich verortet: Keine Überfahrt traf einen Anker ({ $offered }).
srv-no-pass = keiner Überfahrt
srv-pass = Überfahrt { $pass }
srv-passes-run = den Überfahrten { $first }–{ $last }
srv-passes-and = den Überfahrten { $passes } und { $last }
srv-list-separator = {", "}
srv-plot-from-start = Meter ab der Startkante
srv-plot-slip = Schlupf u (%)
srv-reference-calibration = der Koeffizient der Kalibrierung
srv-reference-given = der von Hand angegebene Koeffizient
srv-reference-none = keine Korrektur (u = 0)
srv-correction-calibration = Kalibrierung „{ $name }“ ({ $each })
srv-correction-calibration-id = Kalibrierung { $id } ({ $each })
srv-correction-given = ein von Hand angegebener Koeffizient ({ $each })
srv-correction-none = keine: Der Schlupf des Rades wurde nicht korrigiert (u = 0)
srv-measured-delay = { $t50 } s, der Median aus { $changes } befohlenen Änderungen (T50: bis die gemessene Menge die Hälfte jeder Änderung erreicht hatte)
srv-plot-relative-error = Relativer Fehler über der Strecke
srv-plot-true-distance = wahre Strecke (m)
srv-plot-relative-error-axis = relativer Fehler u_i (%)
srv-plot-remaining-error = Restfehler über der Strecke
srv-plot-remaining-error-axis = Restfehler (m)

## Error pages
srv-error-internal = Auf dem Server ist etwas schiefgegangen; sein Protokoll nennt die Ursache.
srv-no-page = Unter { $path } gibt es keine Seite: Der Link ist vielleicht veraltet oder die Adresse vertippt.
