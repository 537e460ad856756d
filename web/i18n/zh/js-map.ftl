# js-map

# The letter on the north arrow.
map-north = 北
# The rate legend: the low end of the ramp, then (in the script) the high end.
map-legend-prescribed = 处方 { $rate } { $unit }
map-key-worked = 已作业
map-key-held = 非指令（控制器保持的施用量）
map-key-implement = 农具
map-legend-label = 处方施用量从 { $min } 到 { $max } { $unit }
# The tooltip over a cell, its parts joined by " · ".
map-tip-cell = 网格 ({ $m }, { $n })
map-tip-prescribed = 处方 { $rate } { $unit }
map-tip-applied = 实施 { $rate } { $unit }，面积 { $area }
map-tip-not-worked = 尚未作业
# The passes a slip profile was learned from, inside a sentence: "pass 4", "passes 1–6", "passes 1, 3, 4".
map-pass = 第 { $pass } 趟
map-passes-run = 第 { $first }–{ $last } 趟
map-passes-list = 第 { $passes } 趟
# Between the pass numbers of map-passes-list.
map-passes-separator = {"、"}
# The slip band's legend: its low end, then (in the script) the high end.
map-slip-legend = 沿行学习的滑移（地块左侧的色带）{ $min }
map-slip-unknown = 尚未测量
map-slip-label = 沿行学习的滑移从 { $min } 到 { $max }，来自{ $passes }
