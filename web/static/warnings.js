// A job's warnings in words, for the cab page and the live map: each says what happened,
// where, and what to do, from the figures the warning carries (docs/api.md lists them).
"use strict";

const wgWarnings = (() => {
  const metres = (x) => `${wg.number(x, 0)} m`;
  // The driver's keys and the causes of an off rate in words, or the code itself where
  // none are known.
  const KEYS = {
    pass_start: () => wg.t("warn-key-pass-start"),
    pass_end: () => wg.t("warn-key-pass-end"),
    pause: () => wg.t("warn-key-pause"),
    resume: () => wg.t("warn-key-resume"),
    marker: () => wg.t("warn-key-marker"),
  };
  const CAUSES = {
    meter_stopped: () => wg.t("warn-cause-meter-stopped"),
    meter_lag: () => wg.t("warn-cause-meter-lag"),
    meter_low: () => wg.t("warn-cause-meter-low"),
    meter_high: () => wg.t("warn-cause-meter-high"),
  };
  const named = (words, code) => (Object.hasOwn(words, code) ? words[code]() : code);

  // The sentence of one warning (`latest`, the instance the job keeps), its rates in
  // the job's `unit` as the user reads it (their units).
  function sentence(w, given) {
    const u = wg.shown(given);
    const unit = u.unit;
    const pass = String(wg.passNumber(w.pass));
    const cell = { m: String(w.m), n: String(w.n) };
    switch (w.code) {
      case "outside_field":
        return wg.t("warn-outside-field", { pass, ...cell });
      case "seq_gap":
        return wg.t("warn-seq-gap", { from: String(w.after + 1), to: String(w.next - 1) });
      case "implausible_count": {
        const sensor = String(w.sensor);
        if (w.pulses_per_s !== undefined) {
          return w.pulses_per_s === null
            ? wg.t("warn-implausible-pulses-unknown", { sensor })
            : wg.t("warn-implausible-pulses", { sensor, pulses: wg.number(w.pulses_per_s, 0) });
        }
        return w.speed_m_s === null
          ? wg.t("warn-implausible-speed-unknown", { sensor })
          : wg.t("warn-implausible-speed", { sensor, speed: wg.number(w.speed_m_s * 3.6, 0) });
      }
      case "sensor_disagreement": {
        const sensor = String(w.sensor);
        if (w.difference === null) return wg.t("warn-sensor-disagreement-unknown", { sensor });
        const percent = wg.number(Math.abs(w.difference) * 100, 1);
        return wg.t(w.difference > 0 ? "warn-sensor-disagreement-more" : "warn-sensor-disagreement-less", { sensor, percent });
      }
      case "key_ignored":
        // The reason is the server's own words.
        return wg.t("warn-key-ignored", { key: String(named(KEYS, w.key)), reason: String(w.reason) });
      case "rate_refused":
        return w.rate === null
          ? wg.t("warn-rate-refused-not-number", { pass, ...cell })
          : wg.t("warn-rate-refused", { pass, ...cell, rate: wg.number(u.rate(w.rate)), unit: String(unit) });
      case "mark_not_found":
        return wg.t("warn-mark-not-found", { pass, at: metres(w.at_m), mark: metres(w.mark_m), distance: metres(w.distance_m) });
      case "position_uncertain":
        return wg.t("warn-position-uncertain", { pass, uncertainty: metres(w.uncertainty_m) });
      case "pass_length":
        return wg.t(w.distance_m > w.row_length_m ? "warn-pass-length-late" : "warn-pass-length-early",
          { pass, distance: metres(w.distance_m), row: metres(w.row_length_m) });
      case "command_diverged":
        return wg.t("warn-command-diverged", { seq: String(w.seq) });
      case "off_rate": {
        const args = {
          pass, from: metres(w.from_m), to: metres(w.to_m), measured: wg.number(u.rate(w.measured_rate)),
          unit: String(unit), rate: wg.number(u.rate(w.rate)), cause: String(named(CAUSES, w.cause)),
        };
        return w.section === undefined
          ? wg.t("warn-off-rate", args)
          : wg.t("warn-off-rate-section", { ...args, section: String(w.section + 1) });
      }
      case "bridge_offline":
        return w.last_seen_ms
          ? wg.t("warn-bridge-offline", { time: new Date(w.last_seen_ms).toLocaleTimeString() })
          : wg.t("warn-bridge-offline-since-start");
      default:
        return wg.t("warn-unknown", { code: w.code.replaceAll("_", " ") });
    }
  }

  // One summary of the job state's `warnings`: the sentence, whether it holds now, and
  // how often it came.
  function words(summary, unit) {
    let text = sentence({ ...summary.latest, code: summary.code }, unit);
    if (summary.count > 1) text = wg.t("warn-times", { sentence: text, count: String(summary.count) });
    return summary.active ? wg.t("warn-now", { sentence: text }) : text;
  }

  return { sentence, words };
})();
