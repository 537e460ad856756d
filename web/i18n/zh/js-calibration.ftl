# js-calibration
# The typed-run table's boxes, for screen readers.
cal-js-pole-of-row = 第 { $row } 行的标杆
cal-js-raw-at-pole = { $sensor } 在标杆 { $pole } 处的原始距离 (m)
# A reading that could not be read: its pole (as typed), sensor, and what is wrong.
cal-js-unread = 标杆 { $pole }，{ $sensor }：{ $problem }
cal-js-unread-pole = 第 { $row } 行的标杆：{ $problem }
cal-js-save-run = 保存行驶
cal-js-not-saved = 未保存：
cal-js-not-saved-because = 未保存：{ $message }
# $count: how many readings (for the plural); $percent: the deviation slip explains, formatted.
cal-js-implausible = { $count ->
       *[other] 以下读数
    }与标杆的偏差超出车轮滑移所能解释的范围（超过 { $percent } %）。请检查是否输入错误：
cal-js-implausible-reading = 标杆 { $pole }，{ $sensor }：读数为 { $raw } m，而标杆位于 { $truth } m（偏差 { $off } %）
cal-js-correct-or-save = 请更正，或按“仍然保存”按输入内容保留此次行驶。
cal-js-save-anyway = 仍然保存
# A problem the server found with the run, at its pole (and sensor).
cal-js-problem-at-pole = 标杆 { $pole }：{ $message }
cal-js-problem-at-sensor = 标杆 { $pole }，{ $sensor }：{ $message }
# Between the items of a list ("encoder: 650 m, proximity: 720 m").
cal-js-list-separator = {"，"}
cal-js-capacity-sensor = { $sensor }：{ $length } m
cal-js-capacity = 支持的行长 — { $sensors }（允许误差 { $allowed } m）
cal-js-no-readings = 尚无读数。
# A pole recorded live: its number, its true distance, and each sensor's reading.
cal-js-live-pole = 标杆 { $pole }，位于 { $distance } m：{ $readings }
cal-js-live-reading = { $sensor } { $distance } m
