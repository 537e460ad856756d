# js-field
# The field form's drawing of the grid.
field-fill-in-grid = Füllen Sie ein gültiges Raster aus, um es gezeichnet zu sehen.
field-grid-caption = { $along } × { $across } Zellen, Reihen { $length } m, Spalten { $width } m breit, { $area } ha. Die rote Linie ist die Startkante ab Ecke O.
# After field-grid-caption, when the field has reference marks; $count is their number.
field-grid-caption-marks = { $count ->
    [one] {" "}Die gestrichelte Linie ist die Referenzmarke.
   *[other] {" "}Die gestrichelten Linien sind die { $count } Referenzmarken.
}

# A field's rate map and prescription uploads.
field-no-prescription-yet = Noch keine Applikationskarte: Laden Sie eine hoch, um die Zellen nach Ausbringmenge zu färben.
field-summary = { $cells } Zellen ({ $given } angegeben), { $min }–{ $max } { $unit }, Mittel { $mean }, { $total } { $product_unit } für das Feld
field-error-line = Zeile
field-error-column = Spalte
field-error-problem = Problem
# Followed by a button for each of the Shapefile's numeric attributes.
field-choose-attribute = Wählen Sie das Attribut der Ausbringmenge:
field-preview-not-stored = Vorschau: noch nicht gespeichert.
field-preview-title = Vorschau von { $name } – noch nicht gespeichert
field-preview-source = Gelesen aus { $layer }: Ausbringmengen aus dem Attribut { $attribute }, Koordinaten in { $coordinates }.
field-preview-source-overlapping = Gelesen aus { $layer }: Ausbringmengen aus dem Attribut { $attribute }, Koordinaten in { $coordinates }; { $cells } Zellen liegen unter sich überlappenden Zonen und erhalten die Ausbringmenge der späteren Zone.
field-preview-summary = { $given } von { $cells } Zellen aus der Datei; Ausbringmengen { $min }–{ $max } { $unit }, Mittel { $mean }; { $total } { $product_unit } für die { $area } des Feldes.
field-every-cell-given = Die Datei gibt für jede Zelle eine Ausbringmenge an.
# The quoted label is pages-fields.ftl's field-default-rate.
field-left-out-zero = { $cells } Zellen, die die Datei auslässt, erhalten 0 { $unit }: dort wird gar kein Produkt ausgebracht. Ist das nicht gewollt, setzen Sie „Ausbringmenge der Zellen, die die Datei auslässt“ und prüfen Sie die Datei erneut.
field-left-out-default = { $cells } Zellen, die die Datei auslässt, erhalten die Standardmenge { $rate } { $unit }.
field-replace-prescription = Aktuelle Applikationskarte ersetzen
field-store-prescription = Diese Applikationskarte speichern
field-not-checked-default-rate = Nicht geprüft: die Ausbringmenge der Zellen, die die Datei auslässt: { $problem }
field-stored = { $name } ist gespeichert: { $cells } Zellen.
