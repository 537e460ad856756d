# js-jobs
# The job form's guard rails (web/static/jobs.js).
# $row, $cell, $supported: lengths in metres, formatted.
jobs-row-warning = 该地块的行长 { $row } m；此标定只能在 { $supported } m 以内将 { $cell } m 的网格误差保持在 6 % 以内。沿行再往前，农具可能已进入下一个网格：请增加经过更多标杆的行驶，或接受远端网格精度较低。
jobs-note-no-calibration-chosen = 未选择标定：作业使用下面的系数。
jobs-note-no-calibration-run = 该农具还没有带行驶记录的标定：作业使用下面的系数。
# Added after one of the two notes above.
jobs-note-uncorrected = 系数为 0 % 时不校正车轮滑移。
jobs-confirm-uncorrected = 不做任何滑移校正就开始？距离以及网格都会因车轮滑移而产生偏差（研究中约为 4 %）。
