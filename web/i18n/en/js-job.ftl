# js-job
# The job pages' script (web/static/job.js): the live map, the cab page and the report.

## The bridge's link, in words. $duration is "40 s" or "3 min".
job-bridge-online = bridge online
job-bridge-out-own = bridge out of reach: it meters on by itself from its copy of the job; these figures are as old and catch up when the link is back
job-bridge-out-own-for = bridge out of reach for { $duration }: it meters on by itself from its copy of the job; these figures are as old and catch up when the link is back
job-bridge-out-held = bridge out of reach: its controller holds the last rate it was sent
job-bridge-out-held-for = bridge out of reach for { $duration }: its controller holds the last rate it was sent
job-bridge-silent = bridge connected, silent
job-bridge-offline = bridge offline

## The slip coefficient in force. $coefficient is "2.50 %"; $passes names passes ("pass 3").
job-coefficient-learned = { $coefficient }: the slip learned at this place, from { $passes }
job-coefficient-now = { $coefficient }, in force now

## The job's figures, live.
job-cell-outside = outside the field
job-not-applying = not applying
job-phase-waiting = at the headland, waiting
job-phase-applying = applying
job-phase-paused = paused
job-phase-turning = turning
job-phase-finished = finished
job-direction-forward = forward
job-direction-reverse = reverse
# $pass is the pass's number, $direction one of the two above.
job-pass-direction = { $pass } ({ $direction })
# $area is "1.234 ha"; $amount a number; $product its unit ("kg").
job-worked = { $area }, { $amount } { $product }
job-no-calibration = no calibration
# A section that is shut, in the list of sections' rates.
job-section-off = off
job-anchors-this-pass = { $count } this pass
job-measured-none = no meter, or no catch test
job-measured = { $rate } { $unit } over the last 5 m; { $amount } { $product } in all
# The cab's status line, after " · ".
job-cab-meter-none = meter –
job-cab-measured = measured { $rate }
job-meter-stopped = Meter stopped: no product is going out (pass { $pass }, since { $from } m). Check the hopper and the metering drive.
job-bearing = North is up the arrow; the rows bear { $bearing }° from north.

## The report's stays, a pass at a time.
# The "commanded" column: a stay whose rate was held rather than sent.
job-stay-held = no: the rate it held
job-stay-commanded = yes
job-stays-count = { $count } stays in pass { $pass }, { $record } in the record
# The report lists a pass's first 200 stays; this button lists the rest.
job-stays-more = Show the other { $count } stays of this pass

## Recomputing the record. $coefficient and $was are "2.50 %"; $cells is $count as shown.
job-recompute-marked = Not recomputed: correct what is marked.
job-recompute-current = as it is
job-recompute-recomputed = recomputed
job-recompute-same = With u = { $coefficient } no cell's product changes by more than 1 %. Replace the record anyway?
job-recompute-changed = With u = { $coefficient } instead of { $was }, { $count ->
        [one] { $cells } cell
       *[other] { $cells } cells
    } would get another amount of product (more than 1 % apart). Replace the record with the recomputed one?

## The feed's banner. $duration is "5 s" or "2 min".
job-feed-live = Live
job-feed-connecting = Connecting to the server…
job-feed-stale = No news from the server
job-feed-unreachable = Cannot reach the server
# After the two above and how long it has been.
job-feed-old = {" "}— the figures below are old
job-feed-for = {" "}for { $duration }
job-feed-finished = The job is finished — these are its last figures
# Signed out: the three parts around the link to sign in.
job-feed-signed-out = Signed out —{" "}
job-feed-sign-in = sign in again
job-feed-to-follow = {" "}to follow the job

## The cab's keys and what became of each press. $key is a key's name.
job-key-pass-start = Pass start
job-key-pass-end = Pass end
job-key-pause = Pause
job-key-resume = Resume
job-key-marker = Marker
job-press-question = { $key } was pressed { $minutes } min { $seconds } s ago and has not reached the job yet. Keep it (it counts where you pressed it) or drop it?
job-press-ignored = { $key } reached the job but was not used: { $reason }
job-press-where = pass { $pass }
job-press-where-end = pass { $done } done, pass { $next } next
# $where is one of the two above.
job-press-confirmed = { $key } confirmed — { $where }
job-press-confirmed-late = { $key } confirmed — { $where }; it reached the job { $seconds } s late, { $metres } m on, and counts where you pressed it
job-press-dropped = { $key } dropped
job-press-dropped-more = { $key } dropped (and the { $count } pressed after it)
job-press-refused = { $key } refused: { $reason }
job-press-refused-more = { $key } refused: { $reason } (the { $count } queued after it were not sent)
job-press-cancelled = { $key } cancelled: it may have reached the server, check the pass before pressing again
# Why a press is being sent again.
job-problem-unreachable = cannot reach the server
job-problem-busy = the server is busy
job-problem-status = the server answered { $status }
job-press-retrying = { $problem }, trying again ({ $attempt })…
job-press-sending = sending…
# $doing is one of the two above; $queued the keys waiting, separated by commas.
job-press-line = { $key } — { $doing }
job-press-line-queued = { $key } — { $doing } Queued: { $queued }.

## The screen's wake lock.
# Before a link "serve https", then job-awake-end.
job-awake-sleeps = The screen will sleep ({ $why }): set its timeout to never, or{" "}
job-awake-https = serve https
job-awake-end = .
job-awake-no-api = this browser cannot keep it on
job-awake-http = plain http
job-awake-refused = the browser refused: { $reason }
job-awake-on = The screen stays on while the job runs.
