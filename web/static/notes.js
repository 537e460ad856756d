// A job's notes (the weather, the crop, who drove): a box that saves a new version with
// one press, on the report and on the cab page (where the Note key opens it over the
// keys, big enough for a gloved finger). Every version is kept by the server.
"use strict";

(() => {
  for (const form of document.querySelectorAll("form.notes-box[data-job]")) {
    const box = form.querySelector("textarea");
    const said = form.querySelector(".notes-said");
    const dialog = form.closest("[data-note-dialog]");
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      const button = form.querySelector("button[type=submit]");
      button.disabled = true;
      const result = await wg.api("PUT", `/api/v1/jobs/${form.dataset.job}/notes`, { text: box.value });
      button.disabled = false;
      if (!result.ok) {
        const message = (result.data && result.data.error && (result.data.error.details?.[0]?.message || result.data.error.message)) || wg.t("notes-js-not-saved");
        if (said) said.textContent = message;
        wg.flash("error", message);
        return;
      }
      const latest = document.getElementById("notes-latest");
      if (latest) latest.textContent = result.data.text;
      if (said) said.textContent = wg.t("notes-js-saved", { who: result.data.user_name });
      if (navigator.vibrate) navigator.vibrate(60);
      if (dialog) setTimeout(() => { dialog.hidden = true; }, 600);
    });
  }
  const open = document.getElementById("note-open");
  const dialog = document.querySelector("[data-note-dialog]");
  if (open && dialog) {
    open.addEventListener("click", async () => {
      const said = dialog.querySelector(".notes-said");
      if (said) said.textContent = "";
      dialog.hidden = false;
      const box = dialog.querySelector("textarea");
      // The latest version, which the driver adds to rather than types again.
      const result = await wg.api("GET", `/api/v1/jobs/${dialog.dataset.job}/notes`);
      if (result.ok && Array.isArray(result.data) && result.data.length && !box.value) box.value = result.data[0].text;
      box.focus();
    });
    for (const close of dialog.querySelectorAll("[data-note-close]")) close.addEventListener("click", () => { dialog.hidden = true; });
  }
})();
