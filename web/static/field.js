// The field pages: the grid drawn as one types it, the rate map, prescription uploads.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const form = document.getElementById("field-form");
  if (form) {
    const canvas = document.getElementById("grid-drawing");
    const caption = document.getElementById("grid-caption");
    const redraw = () => {
      const get = (n) => wg.parseNumber(form.elements[n].value);
      const grid = { cell_length_m: get("cell_length_m"), cell_width_m: get("cell_width_m"), lean_deg: get("lean_deg"),
        cells_along: Math.floor(get("cells_along")), cells_across: Math.floor(get("cells_across")),
        marks_m: form.elements.marks_m.value.split(/[\s;]+/).filter(Boolean).map(wg.parseNumber).filter(Number.isFinite) };
      const ok = grid.cell_length_m > 0 && grid.cell_width_m > 0 && Math.abs(grid.lean_deg) <= 80 &&
        grid.cells_along >= 1 && grid.cells_across >= 1 && grid.cells_along * grid.cells_across <= 1e6;
      if (!ok) { caption.textContent = wg.t("field-fill-in-grid"); return; }
      wgMap.drawGrid(canvas, grid);
      const w = grid.cell_width_m * Math.cos(grid.lean_deg * Math.PI / 180);
      const ha = grid.cell_length_m * w * grid.cells_along * grid.cells_across / 10000;
      const marks = grid.marks_m.length ? wg.t("field-grid-caption-marks", { count: grid.marks_m.length }) : "";
      caption.textContent = wg.t("field-grid-caption", { along: String(grid.cells_along), across: String(grid.cells_across),
        length: String(grid.cell_length_m * grid.cells_along), width: wg.number(w, 2), area: wg.number(ha, 2) }) + marks;
    };
    form.addEventListener("input", redraw);
    redraw();
    return;
  }

  const data = wg.pageData();
  const canvas = document.getElementById("rate-map");
  if (!canvas) return;
  const grid = data;
  wgMap.fit(canvas, grid);
  // What the map shows now (the stored prescription or a preview), for its tooltip.
  let shown = { view: null, rates: null, unit: "" };
  const draw = (rates, unit) => { shown = { view: wgMap.drawGrid(canvas, grid, rates, 1, null, data.origin), rates, unit }; };
  wgMap.tooltip(canvas, document.getElementById("map-tip"), () => shown);

  async function showPrescription() {
    const [result, summary] = await Promise.all([wg.api("GET", `/api/v1/fields/${data.id}/prescription/rates`),
      wg.api("GET", `/api/v1/fields/${data.id}/prescription/summary`)]);
    if (!result.ok) {
      draw(null, "");
      document.getElementById("legend").textContent = wg.t("field-no-prescription-yet");
      return;
    }
    const p = result.data;
    document.getElementById("download").hidden = false;
    const rates = wgMap.rates(p);
    draw(rates, p.unit);
    wgMap.legend(document.getElementById("legend"), rates, p.unit);
    if (summary.ok) {
      const s = summary.data;
      document.getElementById("summary").textContent =
        wg.t("field-summary", { cells: String(s.cells), given: String(s.explicit_cells), ...figures(s) });
    }
  }

  // A prescription's summary figures as the user reads them (their units).
  function figures(s) {
    const u = wg.shown(s.unit);
    return { min: wg.number(u.rate(s.min_rate)), max: wg.number(u.rate(s.max_rate)), unit: u.unit,
      mean: wg.number(u.rate(s.mean_rate)), total: wg.number(u.amount(s.total_product)), product_unit: u.product };
  }

  // An upload is checked first (a dry run) and shown as a preview: the rate map, the
  // figures, and how many cells take the default. Only "Store" replaces the field's
  // prescription, with exactly the file and settings that were previewed.
  const upload = document.getElementById("upload");
  const preview = document.getElementById("preview");
  const report = document.getElementById("report");
  let pending = null; // { name, path, text, kind }

  function showErrors(name, e) {
    report.append(wg.element("p", { class: "error", role: "alert", text: `${name}: ${e.message}` }));
    const table = wg.element("table", { class: "report-table" });
    table.append(wg.element("thead", {}, wg.element("tr", {}, wg.element("th", { scope: "col", text: wg.t("field-error-line") }),
      wg.element("th", { scope: "col", text: wg.t("field-error-column") }), wg.element("th", { scope: "col", text: wg.t("field-error-problem") }))));
    const body = wg.element("tbody");
    for (const d of e.details) {
      body.append(wg.element("tr", {}, wg.element("td", { text: d.line ?? "–" }), wg.element("td", { text: d.field ?? "" }),
        wg.element("td", { text: d.message })));
    }
    table.append(body);
    report.append(table);
    // A Shapefile whose rate attribute is not plain: its numeric attributes, offered
    // as choices beside the box; a press fills it in and checks the file again.
    const open = e.details.find((d) => d.field === "rate_field" && d.choices && d.choices.length);
    if (open) {
      const box = upload.elements.rate_field;
      const choices = wg.element("p", { id: "rate-choices" }, wg.t("field-choose-attribute") + " ");
      for (const name of open.choices) {
        const button = wg.element("button", { type: "button", class: "small secondary", text: name });
        button.addEventListener("click", () => { box.value = name; upload.requestSubmit(); });
        choices.append(button, " ");
      }
      document.getElementById("rate-choices")?.remove();
      box.closest("label").after(choices);
      box.setAttribute("aria-invalid", "true");
    }
  }

  function showPreview(answer) {
    const s = answer.summary;
    const rates = wgMap.ratesFromRuns(answer.rate_runs, grid);
    draw(rates, s.unit);
    wgMap.legend(document.getElementById("legend"), rates, s.unit);
    document.getElementById("summary").textContent = wg.t("field-preview-not-stored");
    document.getElementById("preview-title").textContent = wg.t("field-preview-title", { name: pending.name });
    const left = s.cells - s.explicit_cells;
    const from = answer.source;
    document.getElementById("preview-source").textContent = from
      ? from.overlapping_cells
        ? wg.t("field-preview-source-overlapping", { layer: from.layer, attribute: from.attribute,
          coordinates: from.coordinates, cells: String(from.overlapping_cells) })
        : wg.t("field-preview-source", { layer: from.layer, attribute: from.attribute, coordinates: from.coordinates })
      : "";
    document.getElementById("preview-summary").textContent =
      wg.t("field-preview-summary", { given: String(s.explicit_cells), cells: String(s.cells), ...figures(s),
        area: wg.area(s.area_ha, s.unit) });
    const note = document.getElementById("preview-default");
    note.className = left && s.default_rate === 0 ? "loud" : "";
    note.setAttribute("role", left && s.default_rate === 0 ? "alert" : "status");
    note.textContent = !left ? wg.t("field-every-cell-given")
      : s.default_rate === 0
        ? wg.t("field-left-out-zero", { cells: String(left), unit: wg.shown(s.unit).unit })
        : wg.t("field-left-out-default", { cells: String(left), rate: wg.number(wg.shown(s.unit).rate(s.default_rate)), unit: wg.shown(s.unit).unit });
    document.getElementById("preview-store").textContent = data.has_prescription ? wg.t("field-replace-prescription") : wg.t("field-store-prescription");
    preview.hidden = false;
  }

  function dropPreview() {
    if (!pending) return;
    pending = null;
    preview.hidden = true;
    showPrescription();
  }

  if (upload) {
    upload.addEventListener("submit", async (event) => {
      event.preventDefault();
      const file = upload.elements.file.files[0];
      if (!file) return;
      const name = file.name.toLowerCase();
      // A zip (a Shapefile) goes as its bytes; the text formats as text.
      const zipped = name.endsWith(".zip");
      const text = zipped ? file : await file.text();
      const kind = zipped ? "application/zip" : name.endsWith(".xml") ? "application/xml"
        : name.endsWith(".geojson") || /"FeatureCollection"|"Feature"/.test(text.slice(0, 2000))
          ? "application/geo+json" : name.endsWith(".json") ? "application/json" : "text/csv";
      const rate = wg.readNumber(upload.elements.default_rate.value || "0");
      if (rate.problem) { wg.flash("error", wg.t("field-not-checked-default-rate", { problem: rate.problem })); return; }
      const q = new URLSearchParams(kind === "application/json" ? {}
        : { unit: upload.elements.unit.value || "kg/ha", default_rate: rate.value });
      const attribute = upload.elements.rate_field.value.trim();
      if (zipped && attribute) q.set("rate_field", attribute);
      const path = `/api/v1/fields/${data.id}/prescription?${q}`;
      report.replaceChildren();
      document.getElementById("rate-choices")?.remove();
      upload.elements.rate_field.removeAttribute("aria-invalid");
      pending = null;
      preview.hidden = true;
      const result = await wg.api("PUT", `${path}${q.size ? "&" : ""}dry_run=true`, text, kind);
      if (!result.ok) { showErrors(file.name, wg.errorOf(result)); showPrescription(); return; }
      pending = { name: file.name, path, text, kind };
      showPreview(result.data);
    });
    upload.addEventListener("input", dropPreview);
    document.getElementById("preview-cancel").addEventListener("click", dropPreview);
    document.getElementById("preview-store").addEventListener("click", async () => {
      if (!pending) return;
      const { name, path, text, kind } = pending;
      const result = await wg.api("PUT", path, text, kind);
      pending = null;
      preview.hidden = true;
      if (!result.ok) { showErrors(name, wg.errorOf(result)); return; }
      data.has_prescription = true;
      report.append(wg.element("p", { class: "ok", role: "status", text: wg.t("field-stored", { name, cells: String(result.data.summary.cells) }) }));
      await showPrescription();
    });
  }
  showPrescription();
});
