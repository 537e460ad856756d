# js-warnings

# The driver's keys, as the cab page names them.
warn-key-pass-start = Pass start
warn-key-pass-end = Pass end
warn-key-pause = Pause
warn-key-resume = Resume
warn-key-marker = Marker
# Why the meter was off rate: the end of warn-off-rate after its colon.
warn-cause-meter-stopped = the meter stopped. Check the hopper and the metering drive
warn-cause-meter-lag = the meter was slow to follow the new rate. If this happens at every change, the implement's metering delay is too short
warn-cause-meter-low = less than commanded. Check for a blockage or a hopper running empty, and that the catch test is up to date
warn-cause-meter-high = more than commanded. Check the meter's setting and that the catch test is up to date
warn-outside-field = Outside the field in pass { $pass } (cell { $m }, { $n } by the count): nothing is applied there. Drive back in, or press Pass end if the pass is over.
warn-seq-gap = The bridge's messages { $from } to { $to } never arrived: no distance is lost, but a key pressed then is. Check that the last keys did what you pressed.
warn-implausible-pulses = The meter sensor { $sensor } counted { $pulses } pulses a second, faster than the meter turns: that reading was left out. Check the sensor and its cable.
warn-implausible-pulses-unknown = The meter sensor { $sensor } counted impossibly many pulses a second, faster than the meter turns: that reading was left out. Check the sensor and its cable.
warn-implausible-speed = The sensor { $sensor } counted as if the implement went at { $speed } km/h: that reading was left out. Check the sensor and its cable.
warn-implausible-speed-unknown = The sensor { $sensor } counted as if the implement went impossibly fast: that reading was left out. Check the sensor and its cable.
warn-sensor-disagreement-more = The sensor { $sensor } measured { $percent } % more distance than the one that positions the job over the last 20 m: a wheel slipping or a sensor failing. Check both sensors.
warn-sensor-disagreement-less = The sensor { $sensor } measured { $percent } % less distance than the one that positions the job over the last 20 m: a wheel slipping or a sensor failing. Check both sensors.
warn-sensor-disagreement-unknown = The sensor { $sensor } measured another distance than the one that positions the job over the last 20 m: a wheel slipping or a sensor failing. Check both sensors.
# $key is a warn-key-* name; $reason is the server's own words (English).
warn-key-ignored = { $key } was ignored: { $reason }.
warn-rate-refused = Cell { $m }, { $n } in pass { $pass } is prescribed { $rate } { $unit }, more than this job may apply: nothing was applied there. Have the prescription checked.
warn-rate-refused-not-number = Cell { $m }, { $n } in pass { $pass } is prescribed a rate that is not a number, more than this job may apply: nothing was applied there. Have the prescription checked.
warn-mark-not-found = Marker ignored in pass { $pass }: you were at { $at } by the count, and the nearest mark is at { $mark }, { $distance } away. Press Marker as you pass a mark; if you were at one, the slip correction is off.
warn-position-uncertain = In pass { $pass } the position along the row may be off by up to { $uncertainty }, more than half a cell: rates may change a little early or late. Press Marker at the next mark, if the field has one.
warn-pass-length-late = Pass { $pass } measured { $distance }, and the row is { $row }: was Pass end pressed late? If not, the wheel slipped more than the calibration says.
warn-pass-length-early = Pass { $pass } measured { $distance }, and the row is { $row }: was Pass end pressed early? If not, the wheel slipped more than the calibration says.
warn-command-diverged = The bridge commanded something other than the server works out for message { $seq }; the record follows the bridge. This is a fault in wheelgrid: report it with the job's name.
# $cause is a warn-cause-* sentence (or the cause's code).
warn-off-rate = In pass { $pass }, from { $from } to { $to }, the meter put out { $measured } { $unit } where { $rate } was commanded: { $cause }.
warn-off-rate-section = In pass { $pass }, section { $section }, from { $from } to { $to }, the meter put out { $measured } { $unit } where { $rate } was commanded: { $cause }.
# $time is the time of day the bridge was last heard from.
warn-bridge-offline = The bridge has not been heard from since { $time }: this page cannot follow the job. Check the bridge's power and its link to the office.
warn-bridge-offline-since-start = The bridge has not been heard from since the job started: this page cannot follow the job. Check the bridge's power and its link to the office.
# A warning this page has no words for: its code, with spaces for the underscores.
warn-unknown = { $code }.
# A warning that came more than once, and one that holds now.
warn-times = { $sentence } ({ $count } times so far)
warn-now = Now: { $sentence }
