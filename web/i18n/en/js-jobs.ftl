# js-jobs
# The job form's guard rails (web/static/jobs.js).
# $row, $cell, $supported: lengths in metres, formatted.
jobs-row-warning = This field's rows are { $row } m long; the calibration keeps cells of { $cell } m within 6 % only up to { $supported } m. Farther along a row the implement may be in the next cell: add runs past more poles, or expect the far cells to be less exact.
jobs-note-no-calibration-chosen = No calibration chosen: the job uses the coefficient below.
jobs-note-no-calibration-run = This implement has no calibration with a run yet: the job uses the coefficient below.
# Added after one of the two notes above.
jobs-note-uncorrected = At 0 % the wheel's slip is not corrected.
jobs-confirm-uncorrected = Start without any slip correction? Distances, and so cells, will be off by the wheel's slip (about 4 % in the study).
