# Products, the application record, nutrients and notes (issue 30).

## The header
nav-products = Produkte
nav-records = Aufzeichnungen

## Products
prod-title = Produkt { $name }
prod-intro = Was die Aufträge ausbringen, mit seinen Nährstoffen in Massenprozent: Ein Auftrag, der eines nennt, weist in jeder Aufzeichnung Stickstoff, Phosphat, Kali und Schwefel aus, die er ausgebracht hat.
prod-product = Produkt
prod-contents = Gehalte
prod-form = Form
prod-jobs = Aufträge
prod-actions = Aktionen
prod-solid = fest
prod-liquid = flüssig
# $density: kg a litre, as typed.
prod-liquid-density = flüssig, { $density } kg/L
prod-name = Name
prod-n = Stickstoff (N)
prod-p2o5 = Phosphat (P₂O₅)
prod-k2o = Kali (K₂O)
prod-s = Schwefel (S)
prod-density = Dichte
prod-density-hint = (kg/L, nur flüssig)
prod-add = Produkt anlegen
prod-save = Produkt speichern
prod-new = Neues Produkt
prod-none = Noch keine Produkte.
prod-delete = Löschen
prod-delete-confirm = Das Produkt { $name } löschen?
prod-kept = bleibt erhalten: ein Auftrag hat es verwendet
prod-used = Ein Auftrag hat dieses Produkt verwendet, seine Aufzeichnung wird mit diesen Gehalten berechnet: Der Name darf sich ändern, für andere Gehalte legen Sie ein neues Produkt an.

## The application record
rec-title = Düngeaufzeichnung
# $span: the first and the last day.
rec-span = Ausbringungen, beendet { $span }
rec-filter = Welche Ausbringungen
rec-from = Von
rec-to = Bis
rec-all-fields = Alle Schläge
rec-show = Anzeigen
rec-print = Drucken
rec-farm-name = Name des Betriebs
rec-farm-name-save = Namen speichern
rec-none = Kein beendeter Auftrag in diesem Zeitraum.
# $name: the job's name.
rec-job = Auftrag { $name }
rec-archived = archiviert
rec-area = Bearbeitete Fläche
rec-product = Produkt
rec-no-product = keines angegeben
rec-amount = Ausgebrachtes Produkt
rec-from-measured = vom Dosiersensor gemessen
rec-from-commanded = wie vorgegeben
rec-source = Mengen
rec-nutrients = Ausgebrachte Nährstoffe
rec-notes = Notizen
rec-no-notes = Noch keine Notizen.
# $who: the user's name and the time.
rec-notes-by = von { $who }
# $when: the date and time, UTC.
rec-printed = Gedruckt { $when }

## Notes
notes-key = Notiz
notes-heading = Notizen zum Auftrag
notes-placeholder = Wetter, Kultur, wer gefahren ist …
notes-save = Notiz speichern
notes-close = Schließen
notes-edit = Notizen ändern (jede Fassung bleibt erhalten)

## The jobs list's filter
jobs-filter = Aufträge filtern
jobs-filter-from = Begonnen ab
jobs-filter-to = bis
jobs-filter-show = Filtern
jobs-filter-clear = Alle zeigen
jobs-product-none = keines
