# js-jobs
# The job form's guard rails (web/static/jobs.js).
# $row, $cell, $supported: lengths in metres, formatted.
jobs-row-warning = Die Reihen dieses Feldes sind { $row } m lang; die Kalibrierung hält Zellen von { $cell } m nur bis { $supported } m auf 6 % genau. Weiter entlang einer Reihe kann das Gerät schon in der nächsten Zelle sein: Fahrten an weiteren Stangen vorbei hinzufügen oder damit rechnen, dass die fernen Zellen ungenauer sind.
jobs-note-no-calibration-chosen = Keine Kalibrierung gewählt: Der Auftrag verwendet den Koeffizienten unten.
jobs-note-no-calibration-run = Dieses Gerät hat noch keine Kalibrierung mit einer Fahrt: Der Auftrag verwendet den Koeffizienten unten.
# Added after one of the two notes above.
jobs-note-uncorrected = Bei 0 % wird der Schlupf des Rades nicht korrigiert.
jobs-confirm-uncorrected = Ohne jede Schlupfkorrektur starten? Strecken, und damit Zellen, weichen um den Schlupf des Rades ab (etwa 4 % in der Studie).
