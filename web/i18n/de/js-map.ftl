# js-map

# The letter on the north arrow.
map-north = N
# The rate legend: the low end of the ramp, then (in the script) the high end.
map-legend-prescribed = vorgegeben { $rate } { $unit }
map-key-worked = bearbeitet
map-key-held = nicht befohlen (die vom Regler gehaltene Ausbringmenge)
map-key-implement = Gerät
map-legend-label = Vorgegebene Ausbringmengen von { $min } bis { $max } { $unit }
# The tooltip over a cell, its parts joined by " · ".
map-tip-cell = Zelle ({ $m }, { $n })
map-tip-prescribed = vorgegeben { $rate } { $unit }
map-tip-applied = ausgebracht { $rate } { $unit } auf { $area }
map-tip-not-worked = noch nicht bearbeitet
# The passes a slip profile was learned from, inside a sentence: "pass 4", "passes 1–6", "passes 1, 3, 4".
map-pass = Überfahrt { $pass }
map-passes-run = Überfahrten { $first }–{ $last }
map-passes-list = Überfahrten { $passes }
# Between the pass numbers of map-passes-list.
map-passes-separator = {", "}
# The slip band's legend: its low end, then (in the script) the high end.
map-slip-legend = entlang der Reihe gelernter Schlupf (das Band links vom Feld) { $min }
map-slip-unknown = noch nicht gemessen
map-slip-label = Entlang der Reihe gelernter Schlupf von { $min } bis { $max }, aus { $passes }
