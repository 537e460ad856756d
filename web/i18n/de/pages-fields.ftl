# The field pages: the list of fields, the field form, and a field with its prescription.

## The list of fields
field-new = Neues Feld
field-col-field = Feld
field-col-grid = Raster
field-col-area = Fläche
field-prescription = Applikationskarte
field-col-on-map = Auf der Karte
field-prescription-yes = ja
field-prescription-none = keine
field-none-yet = Noch kein Feld.

## The field form
field-name = Name
field-name-placeholder = Nord 12
field-grid = Raster
field-grid-locked = Das Feld hat eine Applikationskarte für dieses Raster, daher kann das Raster nicht geändert werden: Löschen Sie zuerst die Applikationskarte, um ein anderes anzulegen.
field-cell-length = Zellenlänge entlang der Reihen
field-cell-width = Zellenbreite entlang der Startkante
field-lean = Neigung der Startkante gegen den rechten Winkel
field-cells-along = Zellen entlang der Reihen
field-cells-across = Zellen quer über das Feld
field-along-rows = Entlang der Reihen (optional)
field-marks = Referenzmarken
field-marks-hint = m ab der Startkante, durch Leerzeichen getrennt
# Before and after the bridge's key, <b>marker</b>, which stays as it is.
field-marks-help-before = Markierungsstangen oder querende Fahrspuren im Feld. Der Fahrer drückt an jeder davon
field-marks-help-after = und der Auftrag übernimmt seine Position von der Referenzmarke, sodass lange Reihen in ihren Zellen bleiben.
field-row-length = Reihenlänge, gemessen
field-row-length-hint = m von der Startkante bis zum fernen Ende
# Before and after the bridge's key, <b>pass_end</b>, which stays as it is.
field-row-help-before = Ist die tatsächliche Länge der Reihen angegeben, zählt auch ein
field-row-help-after = am fernen Ende als Referenzmarke, und der Auftrag ermittelt den Schlupf des Feldes Überfahrt für Überfahrt, sodass jede Überfahrt mit dem korrigiert wird, was die Überfahrten daneben gemessen haben. Leer lassen, wenn unbekannt: Dann gelten die ganzen Zellen des Rasters als Reihe, nur für die Prüfung der Überfahrten.
field-place = Lage auf der Karte (optional)
field-lat = Breitengrad von Ecke O
field-lon = Längengrad von Ecke O
field-bearing = Richtung der Reihen
field-bearing-hint = ° im Uhrzeigersinn von Norden
field-drawing-label = Zeichnung des Rasters

## A field and its prescription
field-cells = { $cells } Zellen
field-edit = Feld bearbeiten
field-delete-confirm = Das Feld { $name } und seine Applikationskarte löschen? Ein Feld, auf dem Aufträge gearbeitet wurden, bleibt erhalten: Ihre Aufzeichnungen brauchen es.
field-delete = Feld löschen
field-rate-map-label = Das Raster, gefärbt nach vorgegebener Ausbringmenge
# The upload's file label, in three pieces around <code>m,n,rate</code> and <code>rate</code>.
field-file-1 = Datei: CSV
field-file-2 = , JSON, GeoJSON-Polygone mit einem Attribut
field-file-3 = , ein gezipptes Shapefile mit Zonen oder ISOXML-TaskData (gezippt oder TASKDATA.XML)
field-unit = Einheit (für CSV, GeoJSON und Shapefiles)
field-rate-attribute = Attribut der Ausbringmenge
field-rate-attribute-hint = für ein Shapefile; leer wird es gesucht: die einzige Zahl oder eine mit einem Namen wie rate, Tgt_Rate, target
field-default-rate = Ausbringmenge der Zellen, die die Datei auslässt
field-check-file = Datei prüfen
field-cancel = Abbrechen
field-download-csv = Applikationskarte als CSV herunterladen
field-remove-confirm = Die Applikationskarte von { $name } entfernen? Aufträge behalten die Version, mit der sie liefen; ein neuer Auftrag braucht ein neues Hochladen.
field-remove = Applikationskarte entfernen
