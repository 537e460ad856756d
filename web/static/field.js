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
      if (!ok) { caption.textContent = "Fill in a valid grid to see it drawn."; return; }
      wgMap.drawGrid(canvas, grid);
      const w = grid.cell_width_m * Math.cos(grid.lean_deg * Math.PI / 180);
      const ha = grid.cell_length_m * w * grid.cells_along * grid.cells_across / 10000;
      const marks = grid.marks_m.length ? ` The dashed lines are the ${grid.marks_m.length} reference marks.` : "";
      caption.textContent = `${grid.cells_along} × ${grid.cells_across} cells, rows ${grid.cell_length_m * grid.cells_along} m, ` +
        `columns ${wg.number(w, 2)} m wide, ${wg.number(ha, 2)} ha. The red line is the start edge from corner O.${marks}`;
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
      document.getElementById("legend").textContent = "No prescription yet: upload one to colour the cells by rate.";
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
        `${s.cells} cells (${s.explicit_cells} given), ${wg.number(s.min_rate)}–${wg.number(s.max_rate)} ${s.unit}, mean ${wg.number(s.mean_rate)}, ` +
        `${wg.number(s.total_product)} ${s.product_unit} for the field`;
    }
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
    table.append(wg.element("thead", {}, wg.element("tr", {}, wg.element("th", { scope: "col", text: "line" }),
      wg.element("th", { scope: "col", text: "column" }), wg.element("th", { scope: "col", text: "problem" }))));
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
      const choices = wg.element("p", { id: "rate-choices" }, "Choose the rate attribute: ");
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
    document.getElementById("summary").textContent = "Preview: not stored yet.";
    document.getElementById("preview-title").textContent = `Preview of ${pending.name} — not stored yet`;
    const left = s.cells - s.explicit_cells;
    const from = answer.source;
    document.getElementById("preview-source").textContent = from
      ? `Read from ${from.layer}: rates from the attribute ${from.attribute}, coordinates in ${from.coordinates}` +
        (from.overlapping_cells ? `; ${from.overlapping_cells} cells lie under overlapping zones and take the later zone's rate.` : ".")
      : "";
    document.getElementById("preview-summary").textContent =
      `${s.explicit_cells} of ${s.cells} cells from the file; rates ${wg.number(s.min_rate)}–${wg.number(s.max_rate)} ${s.unit}, ` +
      `mean ${wg.number(s.mean_rate)}; ${wg.number(s.total_product)} ${s.product_unit} for the field's ${wg.area(s.area_ha, s.unit)}.`;
    const note = document.getElementById("preview-default");
    note.className = left && s.default_rate === 0 ? "loud" : "";
    note.setAttribute("role", left && s.default_rate === 0 ? "alert" : "status");
    note.textContent = !left ? "The file gives a rate for every cell."
      : s.default_rate === 0
        ? `${left} cells the file leaves out get 0 ${s.unit}: no product at all there. If that is not meant, set “Rate of cells the file leaves out” and check the file again.`
        : `${left} cells the file leaves out get the default ${wg.number(s.default_rate)} ${s.unit}.`;
    document.getElementById("preview-store").textContent = data.has_prescription ? "Replace the current prescription" : "Store this prescription";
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
      if (rate.problem) { wg.flash("error", `Not checked: the rate of cells the file leaves out: ${rate.problem}`); return; }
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
      report.append(wg.element("p", { class: "ok", role: "status", text: `${name} is stored: ${result.data.summary.cells} cells.` }));
      await showPrescription();
    });
  }
  showPrescription();
});
