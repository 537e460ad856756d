// The new-calibration form: a validation asks for the coefficient of each sensor of the
// chosen implement, one box a sensor; a calibration measures them and asks for none.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const form = document.querySelector('form[data-api="POST /api/v1/calibrations"]');
  if (!form) return;
  const show = () => {
    const validation = form.elements.kind.value === "validation";
    const implement = form.elements.implement_id.value;
    for (const set of form.querySelectorAll("fieldset.coefficients")) {
      const on = validation && set.dataset.implement === implement;
      set.hidden = !on;
      for (const input of set.querySelectorAll("input")) input.disabled = !on;
    }
  };
  form.addEventListener("change", show);
  show();
});
