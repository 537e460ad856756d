# js-job
# The job pages' script (web/static/job.js): the live map, the cab page and the report.

## The bridge's link, in words. $duration is "40 s" or "3 min".
job-bridge-online = Bridge verbunden
job-bridge-out-own = Bridge nicht erreichbar: sie dosiert mit ihrer Kopie des Auftrags selbstständig weiter; diese Werte sind entsprechend alt und holen auf, sobald die Verbindung zurück ist
job-bridge-out-own-for = Bridge seit { $duration } nicht erreichbar: sie dosiert mit ihrer Kopie des Auftrags selbstständig weiter; diese Werte sind entsprechend alt und holen auf, sobald die Verbindung zurück ist
job-bridge-out-held = Bridge nicht erreichbar: ihre Steuerung hält die zuletzt gesendete Ausbringmenge
job-bridge-out-held-for = Bridge seit { $duration } nicht erreichbar: ihre Steuerung hält die zuletzt gesendete Ausbringmenge
job-bridge-silent = Bridge angeschlossen, meldet sich nicht
job-bridge-offline = Bridge offline

## The slip coefficient in force. $coefficient is "2.50 %"; $passes names passes ("pass 3").
job-coefficient-learned = { $coefficient }: der an dieser Stelle gelernte Schlupf, aus { $passes }
job-coefficient-now = { $coefficient }, derzeit gültig

## The job's figures, live.
job-cell-outside = außerhalb des Felds
job-not-applying = keine Ausbringung
job-phase-waiting = am Vorgewende, wartet
job-phase-applying = bringt aus
job-phase-paused = pausiert
job-phase-turning = wendet
job-phase-finished = beendet
job-direction-forward = vorwärts
job-direction-reverse = rückwärts
# $pass is the pass's number, $direction one of the two above.
job-pass-direction = { $pass } ({ $direction })
# $area is "1.234 ha"; $amount a number; $product its unit ("kg").
job-worked = { $area }, { $amount } { $product }
job-no-calibration = keine Kalibrierung
# A section that is shut, in the list of sections' rates.
job-section-off = aus
job-anchors-this-pass = { $count } in dieser Überfahrt
job-measured-none = kein Dosiersensor oder keine Abdrehprobe
job-measured = { $rate } { $unit } auf den letzten 5 m; { $amount } { $product } insgesamt
# The cab's status line, after " · ".
job-cab-meter-none = Dosiersensor –
job-cab-measured = gemessen { $rate }
job-meter-stopped = Dosierung steht: es wird kein Produkt ausgebracht (Überfahrt { $pass }, seit { $from } m). Behälter und Dosierantrieb prüfen.
job-bearing = Norden ist oben in Pfeilrichtung; die Reihen verlaufen in { $bearing }° zu Norden.

## The report's stays, a pass at a time.
# The "commanded" column: a stay whose rate was held rather than sent.
job-stay-held = nein: die gehaltene Ausbringmenge
job-stay-commanded = ja
job-stays-count = Aufenthalte in Überfahrt { $pass }: { $count }, in der Aufzeichnung: { $record }
# The report lists a pass's first 200 stays; this button lists the rest.
job-stays-more = Die übrigen { $count } Aufenthalte dieser Überfahrt zeigen

## Recomputing the record. $coefficient and $was are "2.50 %"; $cells is $count as shown.
job-recompute-marked = Nicht neu berechnet: bitte das Markierte korrigieren.
job-recompute-current = wie sie ist
job-recompute-recomputed = neu berechnet
job-recompute-same = Mit u = { $coefficient } ändert sich die Produktmenge keiner Zelle um mehr als 1 %. Die Aufzeichnung trotzdem ersetzen?
job-recompute-changed = Mit u = { $coefficient } statt { $was } { $count ->
        [one] bekäme { $cells } Zelle
       *[other] bekämen { $cells } Zellen
    } eine andere Produktmenge (mehr als 1 % Unterschied). Die Aufzeichnung durch die neu berechnete ersetzen?

## The feed's banner. $duration is "5 s" or "2 min".
job-feed-live = Live
job-feed-connecting = Verbindung zum Server wird aufgebaut…
job-feed-stale = Keine Nachricht vom Server
job-feed-unreachable = Server nicht erreichbar
# After the two above and how long it has been.
job-feed-old = {" "}— die Werte unten sind veraltet
job-feed-for = {" "}seit { $duration }
job-feed-finished = Der Auftrag ist beendet — dies sind seine letzten Werte
# Signed out: the three parts around the link to sign in.
job-feed-signed-out = Abgemeldet —{" "}
job-feed-sign-in = erneut anmelden
job-feed-to-follow = , um dem Auftrag weiter zu folgen

## The cab's keys and what became of each press. $key is a key's name.
job-key-pass-start = Überfahrt beginnen
job-key-pass-end = Überfahrt beenden
job-key-pause = Pause
job-key-resume = Weiter
job-key-marker = Markierung
job-press-question = { $key } wurde vor { $minutes } min { $seconds } s gedrückt und hat den Auftrag noch nicht erreicht. Behalten (es zählt dort, wo Sie gedrückt haben) oder verwerfen?
job-press-ignored = { $key } hat den Auftrag erreicht, wurde aber nicht verwendet: { $reason }
job-press-where = Überfahrt { $pass }
job-press-where-end = Überfahrt { $done } fertig, als Nächstes Überfahrt { $next }
# $where is one of the two above.
job-press-confirmed = { $key } bestätigt — { $where }
job-press-confirmed-late = { $key } bestätigt — { $where }; es hat den Auftrag { $seconds } s verspätet erreicht, { $metres } m weiter, und zählt dort, wo Sie gedrückt haben
job-press-dropped = { $key } verworfen
job-press-dropped-more = { $key } verworfen (ebenso die { $count } danach gedrückten)
job-press-refused = { $key } abgelehnt: { $reason }
job-press-refused-more = { $key } abgelehnt: { $reason } (die { $count } danach eingereihten wurden nicht gesendet)
job-press-cancelled = { $key } abgebrochen: es hat den Server vielleicht erreicht, vor erneutem Drücken die Überfahrt prüfen
# Why a press is being sent again.
job-problem-unreachable = Server nicht erreichbar
job-problem-busy = der Server ist ausgelastet
job-problem-status = der Server antwortete { $status }
job-press-retrying = { $problem }, neuer Versuch ({ $attempt })…
job-press-sending = wird gesendet…
# $doing is one of the two above; $queued the keys waiting, separated by commas.
job-press-line = { $key } — { $doing }
job-press-line-queued = { $key } — { $doing } Wartend: { $queued }.

## The screen's wake lock.
# Before a link "serve https", then job-awake-end.
job-awake-sleeps = Der Bildschirm wird sich abschalten ({ $why }): stellen Sie seine Abschaltzeit auf „nie“ oder{" "}
job-awake-https = stellen Sie auf https um
job-awake-end = .
job-awake-no-api = dieser Browser kann ihn nicht anlassen
job-awake-http = einfaches http
job-awake-refused = der Browser hat abgelehnt: { $reason }
job-awake-on = Der Bildschirm bleibt an, solange der Auftrag läuft.
