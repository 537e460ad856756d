# js-map

# The letter on the north arrow.
map-north = N
# The rate legend: the low end of the ramp, then (in the script) the high end.
map-legend-prescribed = prescribed { $rate } { $unit }
map-key-worked = worked
map-key-held = not commanded (the rate the controller held)
map-key-implement = implement
map-legend-label = Prescribed rates from { $min } to { $max } { $unit }
# The tooltip over a cell, its parts joined by " · ".
map-tip-cell = Cell ({ $m }, { $n })
map-tip-prescribed = prescribed { $rate } { $unit }
map-tip-applied = applied { $rate } { $unit } over { $area }
map-tip-not-worked = not worked yet
# The passes a slip profile was learned from, inside a sentence: "pass 4", "passes 1–6", "passes 1, 3, 4".
map-pass = pass { $pass }
map-passes-run = passes { $first }–{ $last }
map-passes-list = passes { $passes }
# Between the pass numbers of map-passes-list.
map-passes-separator = {", "}
# The slip band's legend: its low end, then (in the script) the high end.
map-slip-legend = slip learned along the row (the band left of the field) { $min }
map-slip-unknown = not measured yet
map-slip-label = Slip learned along the row from { $min } to { $max }, from { $passes }
