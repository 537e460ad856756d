# js-implement
imp-js-no-counts = the bridge sends no counts of { $sensor }: name the meter in its sensors
imp-js-no-device = no device to count from: register the bridge first
# $pulses: the pulses counted, a whole number as digits.
imp-js-counting = Counting: { $pulses } pulses so far.
imp-js-restarted = the bridge restarted while counting, so its counts started again: count again
imp-js-counted = { $pulses } pulses counted: weigh what was caught and type it in.
