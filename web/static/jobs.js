// The job form's guard rails: the chosen implement's latest calibration (one with a
// run) is preselected for it; without one the form says so, and starting a job with no
// slip correction at all asks for a yes first.
(() => {
  const form = document.querySelector('form[data-api="POST /api/v1/jobs"]');
  if (!form) return;
  const { implement_id: implement, calibration_id: calibration, coefficient_percent: coefficient } = form.elements;
  const note = document.getElementById("correction-note");
  // The options come newest first.
  const usable = () => [...calibration.options].filter((o) => o.dataset.implement === implement.value && o.dataset.usable === "true");

  function explain() {
    const uncorrected = !calibration.value && Number(coefficient.value || 0) === 0;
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
  calibration.addEventListener("change", explain);
  coefficient.addEventListener("input", explain);
  choose();
})();
