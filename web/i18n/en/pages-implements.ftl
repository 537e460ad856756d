# The implements list, the implement form and an implement's page with its meter.

## Shared: the list's columns and the implement page's facts
imp-implement = Implement
imp-working-width = Working width
imp-wheel = Wheel
imp-sensors = Sensors
imp-positions-by = Positions by
imp-metering-delay = Metering delay
imp-sections = Sections
imp-actions = Actions
imp-delete = Delete
imp-delete-confirm = Delete the implement { $name }? One that jobs or calibrations used is kept.
imp-new = New implement

## The implement form
imp-name = Name
imp-wheel-diameter = Ground wheel diameter
imp-sensors-on-wheel = Sensors on the wheel
# $n: the sensor's number, from 1.
imp-sensor-name = Sensor { $n } name
imp-optional = (optional)
imp-sensor-counts = Sensor { $n } counts
imp-counts-wheel = the ground wheel
imp-counts-meter = the metering drive (a meter)
imp-sensor-pulses = Sensor { $n } pulses per revolution
imp-sensor-pulses-hint = (P; none for a meter)
imp-primary-sensor = Sensor that positions the implement
imp-metering-delay-hint = (s from a rate command to the new rate on the ground: a spinner disc, an air boom; 0 to 30)
imp-section-widths = Section widths
imp-section-widths-hint = (m, left to right in the driving direction, separated by spaces, together the working width; empty when it meters as one)

## The implement page: its meter
imp-meter = Meter
imp-meter-sensor = Meter sensor
imp-product-per-pulse = Product per pulse
# After the product per pulse ("0.0084 kg"); $count: how many catch tests count.
imp-per-pulse-mean = a pulse, the mean of { $count } { $count ->
        [one] catch test
       *[other] catch tests
    }
# Around how far apart the catch tests are ("2.1 %"), after the mean.
imp-spread-before = ,
imp-spread-after = apart
imp-per-pulse-unknown = not known yet: record a catch test below (jobs measure what the meter put out only with one)
imp-measured-delay = Measured delay
# Right after the delay in seconds ("1.4 s").
imp-measured-delay-median = , the median response time (T50) of { $changes } rate changes its latest jobs measured
imp-measured-delay-in-use = : the metering delay in use
imp-use-as-delay = Use as metering delay
imp-measured-delay-unknown = not measured yet: finished jobs with a catch test measure it at each rate change, and 5 are needed
imp-catch-tests = Catch tests
imp-no-catch-tests = None recorded yet.
imp-test-made = made
imp-test-pulses = pulses
imp-test-caught = caught
imp-test-per-pulse = per pulse
imp-test-counts = counts
imp-test-remove = remove
imp-test-counts-yes = yes
imp-test-counts-no = no: made with the meter sensor as it was
imp-test-remove-confirm = Remove this catch test? The product per pulse is worked out again without it; jobs keep the value they started with.
imp-test-remove-button = Remove

## Recording a catch test
imp-record-title = Record a catch test
# The paragraph is: imp-record-intro-press [imp-start-counting] imp-record-intro-starts [imp-stop] imp-record-intro-stops
imp-record-intro-press = Catch the product the meter puts out while it turns, and weigh it. The bridge can count the meter's pulses: press
imp-record-intro-starts = as the meter starts and
imp-record-intro-stops = as it stops; or type the pulses in.
imp-start-counting = Start counting
imp-stop = Stop
imp-count-from-bridge = Count from a bridge
imp-device = Device
imp-device-online = (online)
imp-pulses = Pulses
imp-pulses-hint = (the meter's while product was caught, 1 to 1,000,000,000)
imp-product-caught = Product caught
imp-product-caught-hint = (more than 0, at most 10,000)
imp-measured-in = Measured in
imp-unit-kg = kg (weighed)
imp-unit-litres = litres (a liquid)
imp-record-submit = Record the catch test

## Changing an implement
imp-change-title = Change it
imp-calibrations-notice = { $count } { $count ->
        [one] calibration setup was
       *[other] calibration setups were
    } measured with this wheel and these sensors, so its wheel and sensors cannot change (their readings would mean other distances); a new wheel or sensor is a new implement.
imp-delete-implement = Delete implement
imp-all = All implements
