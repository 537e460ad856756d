// A job's warnings in words, for the cab page and the live map: each says what happened,
// where, and what to do, from the figures the warning carries (docs/api.md lists them).
"use strict";

const wgWarnings = (() => {
  const metres = (x) => `${wg.number(x, 0)} m`;
  const KEYS = { pass_start: "Pass start", pass_end: "Pass end", pause: "Pause", resume: "Resume", marker: "Marker" };
  const CAUSES = {
    meter_stopped: "the meter stopped. Check the hopper and the metering drive",
    meter_lag: "the meter was slow to follow the new rate. If this happens at every change, the implement's metering delay is too short",
    meter_low: "less than commanded. Check for a blockage or a hopper running empty, and that the catch test is up to date",
    meter_high: "more than commanded. Check the meter's setting and that the catch test is up to date",
  };

  // The sentence of one warning (`latest`, the instance the job keeps), in the job's
  // `unit`.
  function sentence(w, unit) {
    switch (w.code) {
      case "outside_field":
        return `Outside the field in pass ${wg.passNumber(w.pass)} (cell ${w.m}, ${w.n} by the count): nothing is applied there. Drive back in, or press Pass end if the pass is over.`;
      case "seq_gap":
        return `The bridge's messages ${w.after + 1} to ${w.next - 1} never arrived: no distance is lost, but a key pressed then is. Check that the last keys did what you pressed.`;
      case "implausible_count":
        return w.pulses_per_s !== undefined
          ? `The meter sensor ${w.sensor} counted ${w.pulses_per_s === null ? "impossibly many" : wg.number(w.pulses_per_s, 0)} pulses a second, faster than the meter turns: that reading was left out. Check the sensor and its cable.`
          : `The sensor ${w.sensor} counted as if the implement went ${w.speed_m_s === null ? "impossibly fast" : `at ${wg.number(w.speed_m_s * 3.6, 0)} km/h`}: that reading was left out. Check the sensor and its cable.`;
      case "sensor_disagreement":
        return `The sensor ${w.sensor} measured ${w.difference === null ? "another" : `${wg.number(Math.abs(w.difference) * 100, 1)} % ${w.difference > 0 ? "more" : "less"}`} distance than the one that positions the job over the last 20 m: a wheel slipping or a sensor failing. Check both sensors.`;
      case "key_ignored":
        return `${KEYS[w.key] || w.key} was ignored: ${w.reason}.`;
      case "rate_refused":
        return `Cell ${w.m}, ${w.n} in pass ${wg.passNumber(w.pass)} is prescribed ${w.rate === null ? "a rate that is not a number" : `${wg.number(w.rate)} ${unit}`}, more than this job may apply: nothing was applied there. Have the prescription checked.`;
      case "mark_not_found":
        return `Marker ignored in pass ${wg.passNumber(w.pass)}: you were at ${metres(w.at_m)} by the count, and the nearest mark is at ${metres(w.mark_m)}, ${metres(w.distance_m)} away. Press Marker as you pass a mark; if you were at one, the slip correction is off.`;
      case "position_uncertain":
        return `In pass ${wg.passNumber(w.pass)} the position along the row may be off by up to ${metres(w.uncertainty_m)}, more than half a cell: rates may change a little early or late. Press Marker at the next mark, if the field has one.`;
      case "pass_length":
        return `Pass ${wg.passNumber(w.pass)} measured ${metres(w.distance_m)}, and the row is ${metres(w.row_length_m)}: was Pass end pressed ${w.distance_m > w.row_length_m ? "late" : "early"}? If not, the wheel slipped more than the calibration says.`;
      case "command_diverged":
        return `The bridge commanded something other than the server works out for message ${w.seq}; the record follows the bridge. This is a fault in wheelgrid: report it with the job's name.`;
      case "off_rate":
        return `In pass ${wg.passNumber(w.pass)}${w.section === undefined ? "" : `, section ${w.section + 1}`}, from ${metres(w.from_m)} to ${metres(w.to_m)}, the meter put out ${wg.number(w.measured_rate)} ${unit} where ${wg.number(w.rate)} was commanded: ${CAUSES[w.cause] || w.cause}.`;
      case "bridge_offline":
        return `The bridge has not been heard from ${w.last_seen_ms ? `since ${new Date(w.last_seen_ms).toLocaleTimeString()}` : "since the job started"}: this page cannot follow the job. Check the bridge's power and its link to the office.`;
      default:
        return `${w.code.replaceAll("_", " ")}.`;
    }
  }

  // One summary of the job state's `warnings`: the sentence, whether it holds now, and
  // how often it came.
  function words(summary, unit) {
    const now = summary.active ? "Now: " : "";
    const times = summary.count > 1 ? ` (${summary.count} times so far)` : "";
    return `${now}${sentence({ ...summary.latest, code: summary.code }, unit)}${times}`;
  }

  return { sentence, words };
})();
