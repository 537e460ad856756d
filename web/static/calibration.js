// The calibration page: typing a run in, recording one live, and the capacity tool.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const data = wg.pageData();
  const base = `/api/v1/calibrations/${data.id}`;

  const table = document.querySelector("#run-table tbody");
  if (table) {
    const addRow = () => {
      const pole = table.rows.length + 1;
      const cells = [wg.element("td", {}, wg.element("input", { inputmode: "numeric", "data-type": "integer", value: String(pole), name: "pole", "aria-label": wg.t("cal-js-pole-of-row", { row: String(pole) }) }))];
      for (const s of data.sensors) {
        cells.push(wg.element("td", {}, wg.element("input", { inputmode: "decimal", "data-type": "number", name: s, "aria-label": wg.t("cal-js-raw-at-pole", { sensor: s, pole: String(pole) }) })));
      }
      table.append(wg.element("tr", {}, ...cells));
    };
    for (let i = 0; i < 6; i++) addRow();
    document.getElementById("add-row").addEventListener("click", addRow);
    // A reading far from its pole's true distance is a typing error more often than
    // slip (2612 for 26.12): such readings are listed and the run is saved only when the
    // button is pressed again with the same figures.
    const check = document.getElementById("run-check");
    const save = document.getElementById("save-run");
    let confirmed = null;
    // The typed readings, and what could not be read, at its pole and sensor.
    const readingsOf = () => {
      const readings = [], unread = [];
      for (const row of table.rows) {
        const inputs = [...row.querySelectorAll("input")];
        const pole = wg.readNumber(inputs[0].value, true);
        const raw_m = {};
        let filled = false;
        for (const input of inputs.slice(1)) {
          const raw = wg.readNumber(input.value);
          if (raw.problem) unread.push(wg.t("cal-js-unread", { pole: inputs[0].value.trim() || "?", sensor: input.name, problem: raw.problem }));
          else if (raw.value !== undefined) { raw_m[input.name] = raw.value; filled = true; }
        }
        if (pole.problem) unread.push(wg.t("cal-js-unread-pole", { row: String(row.sectionRowIndex + 1), problem: pole.problem }));
        else if (filled) readings.push({ pole: pole.value, raw_m });
      }
      return { readings, unread };
    };
    const implausible = (readings) => readings.flatMap((r) => Object.entries(r.raw_m).flatMap(([sensor, raw]) => {
      const truth = r.pole * data.pole_spacing_m;
      const off = Math.abs(raw - truth) / truth;
      return off > data.plausible_deviation ? [{ pole: r.pole, sensor, raw, truth, off }] : [];
    }));
    table.addEventListener("input", () => {
      confirmed = null;
      check.hidden = true;
      save.textContent = wg.t("cal-js-save-run");
    });
    document.getElementById("typed-run").addEventListener("submit", async (event) => {
      event.preventDefault();
      const { readings, unread } = readingsOf();
      if (unread.length) {
        check.replaceChildren(wg.element("p", { text: wg.t("cal-js-not-saved") }), wg.element("ul", {}, ...unread.map((text) => wg.element("li", { text }))));
        check.hidden = false;
        return;
      }
      const odd = implausible(readings);
      const key = JSON.stringify(readings);
      if (odd.length && confirmed !== key) {
        confirmed = key;
        check.replaceChildren(
          wg.element("p", { text: wg.t("cal-js-implausible", { count: odd.length, percent: wg.number(data.plausible_deviation * 100, 0) }) }),
          wg.element("ul", {}, ...odd.map((o) => wg.element("li", {
            text: wg.t("cal-js-implausible-reading", { pole: String(o.pole), sensor: o.sensor, raw: wg.number(o.raw, 2), truth: wg.number(o.truth, 2), off: wg.number(o.off * 100, 0) }),
          }))),
          wg.element("p", { text: wg.t("cal-js-correct-or-save") }),
        );
        check.hidden = false;
        save.textContent = wg.t("cal-js-save-anyway");
        return;
      }
      const result = await wg.api("POST", `${base}/runs`, { readings });
      if (!result.ok) {
        // Beside the table, each problem at its pole and sensor in words.
        const e = wg.errorOf(result);
        const where = (field, message) => {
          const at = /readings\[(\d+)\](?:\.raw_m\.(\w+)|\.(pole))?/.exec(field || "");
          if (!at) return message;
          const reading = readings[Number(at[1])];
          const pole = String(reading ? reading.pole : Number(at[1]) + 1);
          return at[2]
            ? wg.t("cal-js-problem-at-sensor", { pole, sensor: at[2], message })
            : wg.t("cal-js-problem-at-pole", { pole, message });
        };
        check.replaceChildren(wg.element("p", { text: wg.t("cal-js-not-saved") }),
          wg.element("ul", {}, ...e.details.map((d) => wg.element("li", { text: where(d.field, d.message) }))));
        if (!e.details.length) check.replaceChildren(wg.element("p", { text: wg.t("cal-js-not-saved-because", { message: e.message }) }));
        check.hidden = false;
        return;
      }
      location.reload();
    });
  }

  const capacity = document.getElementById("capacity");
  const refresh = async () => {
    const l1 = wg.parseNumber(capacity.elements.cell_length_m.value);
    const tau = wg.parseNumber(capacity.elements.tolerance_percent.value) / 100;
    const statistic = capacity.elements.statistic.value;
    if (!(l1 > 0 && tau > 0 && tau < 1)) return;
    const q = new URLSearchParams({ cell_length_m: l1, tolerance: tau, statistic });
    document.getElementById("capacity-plot").src = `/calibrations/${data.id}/capacity.svg?${q}`;
    const result = await wg.api("GET", `${base}/capacity?${q}`);
    const out = document.getElementById("capacity-result");
    if (!result.ok) { out.textContent = wg.errorOf(result).message; return; }
    const parts = Object.entries(result.data.sensors).map(([s, c]) => wg.t("cal-js-capacity-sensor", { sensor: s, length: wg.number(c.max_row_length_m, 0) }));
    const allowed = Object.values(result.data.sensors)[0]?.allowed_error_m ?? tau * l1;
    out.textContent = parts.length
      ? wg.t("cal-js-capacity", { sensors: parts.join(wg.t("cal-js-list-separator")), allowed: wg.number(allowed, 2) })
      : wg.t("cal-js-no-readings");
  };
  capacity.addEventListener("input", refresh);
  refresh();

  const attach = document.getElementById("attach");
  if (attach) {
    attach.addEventListener("submit", async (event) => {
      event.preventDefault();
      const result = await wg.api("POST", `${base}/attach`, { device_id: parseInt(attach.elements.device_id.value, 10) });
      if (!result.ok) { const e = wg.errorOf(result); wg.flash("error", e.message, e.details); return; }
      location.reload();
    });
  }
  const detach = document.getElementById("detach");
  if (detach) {
    detach.addEventListener("click", async () => {
      const result = await wg.api("POST", `${base}/detach`);
      if (!result.ok) { const e = wg.errorOf(result); wg.flash("error", e.message, e.details); return; }
      location.reload();
    });
    const list = document.getElementById("live-poles");
    let shown = -1;
    const poll = async () => {
      const result = await wg.api("GET", base);
      if (result.ok && result.data.live) {
        const readings = result.data.live.readings;
        if (readings.length !== shown) {
          shown = readings.length;
          list.replaceChildren(...readings.map((r) => wg.element("li", {
            text: wg.t("cal-js-live-pole", {
              pole: String(r.pole),
              distance: String(r.pole * data.pole_spacing_m),
              readings: Object.entries(r.raw_m).map(([s, v]) => wg.t("cal-js-live-reading", { sensor: s, distance: wg.number(v, 2) }))
                .join(wg.t("cal-js-list-separator")),
            }),
          })));
          document.getElementById("errors-plot").src = `/calibrations/${data.id}/errors.svg?${shown}`;
        }
      }
      setTimeout(poll, 1000);
    };
    poll();
  }
});
