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
      warning.textContent = `This field's rows are ${wg.number(row.row_m, 0)} m long; the calibration keeps cells of ${wg.number(row.cell_m, 0)} m within 6 % only up to ${wg.number(supported, 0)} m. Farther along a row the implement may be in the next cell: add runs past more poles, or expect the far cells to be less exact.`;
    }
  }

  function explain() {
    rowWarning();
    const uncorrected = !calibration.value && wg.parseNumber(coefficient.value || "0") === 0;
    if (calibration.value) {
      note.hidden = true;
    } else {
      note.textContent = usable().length
        ? "No calibration chosen: the job uses the coefficient below."
        : "This implement has no calibration with a run yet: the job uses the coefficient below.";
      if (uncorrected) note.textContent += " At 0 % the wheel's slip is not corrected.";
      note.hidden = false;
    }
    if (uncorrected) form.dataset.confirm = "Start without any slip correction? Distances, and so cells, will be off by the wheel's slip (about 4 % in the study).";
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
