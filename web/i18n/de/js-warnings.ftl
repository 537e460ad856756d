# js-warnings

# The driver's keys, as the cab page names them.
warn-key-pass-start = Überfahrt beginnen
warn-key-pass-end = Überfahrt beenden
warn-key-pause = Pause
warn-key-resume = Weiter
warn-key-marker = Markierung
# Why the meter was off rate: the end of warn-off-rate after its colon.
warn-cause-meter-stopped = die Dosierung stand still. Prüfen Sie den Behälter und den Dosierantrieb
warn-cause-meter-lag = die Dosierung folgte der neuen Ausbringmenge zu langsam. Wenn das bei jedem Wechsel geschieht, ist die Dosierverzögerung des Geräts zu kurz eingestellt
warn-cause-meter-low = weniger als befohlen. Prüfen Sie auf eine Verstopfung oder einen leerlaufenden Behälter und ob die Abdrehprobe aktuell ist
warn-cause-meter-high = mehr als befohlen. Prüfen Sie die Einstellung der Dosierung und ob die Abdrehprobe aktuell ist
warn-outside-field = Außerhalb des Feldes in Überfahrt { $pass } (Zelle { $m }, { $n } laut Zählung): Dort wird nichts ausgebracht. Fahren Sie zurück ins Feld oder drücken Sie „Überfahrt beenden“, wenn die Überfahrt vorbei ist.
warn-seq-gap = Die Nachrichten { $from } bis { $to } der Bridge sind nie angekommen: Es geht keine Strecke verloren, wohl aber eine in dieser Zeit gedrückte Taste. Prüfen Sie, ob die letzten Tasten das bewirkt haben, was Sie gedrückt haben.
warn-implausible-pulses = Der Dosiersensor { $sensor } zählte { $pulses } Impulse pro Sekunde, mehr als die Dosierung drehen kann: Dieser Messwert wurde verworfen. Prüfen Sie den Sensor und sein Kabel.
warn-implausible-pulses-unknown = Der Dosiersensor { $sensor } zählte unmöglich viele Impulse pro Sekunde, mehr als die Dosierung drehen kann: Dieser Messwert wurde verworfen. Prüfen Sie den Sensor und sein Kabel.
warn-implausible-speed = Der Sensor { $sensor } zählte, als führe das Gerät { $speed } km/h: Dieser Messwert wurde verworfen. Prüfen Sie den Sensor und sein Kabel.
warn-implausible-speed-unknown = Der Sensor { $sensor } zählte, als führe das Gerät unmöglich schnell: Dieser Messwert wurde verworfen. Prüfen Sie den Sensor und sein Kabel.
warn-sensor-disagreement-more = Der Sensor { $sensor } hat auf den letzten 20 m { $percent } % mehr Strecke gemessen als der Sensor, nach dem der Auftrag positioniert wird: Ein Rad rutscht oder ein Sensor fällt aus. Prüfen Sie beide Sensoren.
warn-sensor-disagreement-less = Der Sensor { $sensor } hat auf den letzten 20 m { $percent } % weniger Strecke gemessen als der Sensor, nach dem der Auftrag positioniert wird: Ein Rad rutscht oder ein Sensor fällt aus. Prüfen Sie beide Sensoren.
warn-sensor-disagreement-unknown = Der Sensor { $sensor } hat auf den letzten 20 m eine andere Strecke gemessen als der Sensor, nach dem der Auftrag positioniert wird: Ein Rad rutscht oder ein Sensor fällt aus. Prüfen Sie beide Sensoren.
# $key is a warn-key-* name; $reason is the server's own words (English).
warn-key-ignored = „{ $key }“ wurde ignoriert: { $reason }.
warn-rate-refused = Für Zelle { $m }, { $n } in Überfahrt { $pass } sind { $rate } { $unit } vorgegeben, mehr als dieser Auftrag ausbringen darf: Dort wurde nichts ausgebracht. Lassen Sie die Applikationskarte prüfen.
warn-rate-refused-not-number = Für Zelle { $m }, { $n } in Überfahrt { $pass } ist eine Ausbringmenge vorgegeben, die keine Zahl ist und die dieser Auftrag nicht ausbringen darf: Dort wurde nichts ausgebracht. Lassen Sie die Applikationskarte prüfen.
warn-mark-not-found = „Markierung“ in Überfahrt { $pass } ignoriert: Laut Zählung waren Sie bei { $at }, und die nächste Markierungsstange steht bei { $mark }, { $distance } entfernt. Drücken Sie „Markierung“, wenn Sie an einer Markierungsstange vorbeifahren; wenn Sie an einer waren, stimmt die Schlupfkorrektur nicht.
warn-position-uncertain = In Überfahrt { $pass } kann die Position entlang der Reihe um bis zu { $uncertainty } abweichen, mehr als eine halbe Zelle: Ausbringmengen können etwas zu früh oder zu spät wechseln. Drücken Sie „Markierung“ an der nächsten Markierungsstange, falls das Feld eine hat.
warn-pass-length-late = Überfahrt { $pass } hat { $distance } gemessen, die Reihe ist { $row } lang: Wurde „Überfahrt beenden“ zu spät gedrückt? Wenn nicht, hatte das Rad mehr Schlupf, als die Kalibrierung angibt.
warn-pass-length-early = Überfahrt { $pass } hat { $distance } gemessen, die Reihe ist { $row } lang: Wurde „Überfahrt beenden“ zu früh gedrückt? Wenn nicht, hatte das Rad mehr Schlupf, als die Kalibrierung angibt.
warn-command-diverged = Die Bridge hat für Nachricht { $seq } etwas anderes befohlen, als der Server berechnet; die Aufzeichnung folgt der Bridge. Das ist ein Fehler in wheelgrid: Melden Sie ihn mit dem Namen des Auftrags.
# $cause is a warn-cause-* sentence (or the cause's code).
warn-off-rate = In Überfahrt { $pass }, von { $from } bis { $to }, hat der Dosiersensor { $measured } { $unit } gemessen, wo { $rate } befohlen war: { $cause }.
warn-off-rate-section = In Überfahrt { $pass }, Teilbreite { $section }, von { $from } bis { $to }, hat der Dosiersensor { $measured } { $unit } gemessen, wo { $rate } befohlen war: { $cause }.
# $time is the time of day the bridge was last heard from.
warn-bridge-offline = Von der Bridge kam seit { $time } keine Nachricht: Diese Seite kann dem Auftrag nicht folgen. Prüfen Sie die Stromversorgung der Bridge und ihre Verbindung zum Büro.
warn-bridge-offline-since-start = Von der Bridge kam seit Beginn des Auftrags keine Nachricht: Diese Seite kann dem Auftrag nicht folgen. Prüfen Sie die Stromversorgung der Bridge und ihre Verbindung zum Büro.
# A warning this page has no words for: its code, with spaces for the underscores.
warn-unknown = { $code }.
# A warning that came more than once, and one that holds now.
warn-times = { $sentence } (bisher { $count }-mal)
warn-now = Jetzt: { $sentence }
