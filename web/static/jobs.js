// The job form's guard rails: the chosen implement's latest calibration (one with a
// run) is preselected for it; without one the form says so; a field whose rows are
// longer than the calibration supports for its cells (at 6 %) is warned about; and
// starting a job with no slip correction at all asks for a yes first.
(() => {
  const form = document.querySelector('form[data-api="POST /api/v1/jobs"]');
  if (!form) return;
  const { field_id: field, implement_id: implement, calibration_id: calibration, coefficient_percent: coefficient } = form.elements;
  const note = document.getElementById("correction-note");
  const warning = document.getElementById("row-warning");
  const { rows, supports } = wg.pageData();
  // The options come newest first.
  const usable = () => [...calibration.options].filter((o) => o.dataset.implement === implement.value && o.dataset.usable === "true");

  function rowWarning() {
    const row = rows[field.value];
    const supported = calibration.value ? (supports[calibration.value] || {})[field.value] : undefined;
    warning.hidden = !(row && supported !== undefined && row.row_m > supported + 1e-9);
    if (!warning.hidden) {
      warning.textContent = wg.t("jobs-row-warning", { row: wg.number(row.row_m, 0), cell: wg.number(row.cell_m, 0), supported: wg.number(supported, 0) });
    }
  }

  function explain() {
    rowWarning();
    const uncorrected = !calibration.value && wg.parseNumber(coefficient.value || "0") === 0;
    if (calibration.value) {
      note.hidden = true;
    } else {
      note.textContent = usable().length
        ? wg.t("jobs-note-no-calibration-chosen")
        : wg.t("jobs-note-no-calibration-run");
      if (uncorrected) note.textContent += " " + wg.t("jobs-note-uncorrected");
      note.hidden = false;
    }
    if (uncorrected) form.dataset.confirm = wg.t("jobs-confirm-uncorrected");
    else delete form.dataset.confirm;
  }

  function choose() {
    const latest = usable()[0];
    calibration.value = latest ? latest.value : "";
    explain();
  }

  implement.addEventListener("change", choose);
  field.addEventListener("change", rowWarning);
  calibration.addEventListener("change", explain);
  coefficient.addEventListener("input", explain);
  choose();
})();
