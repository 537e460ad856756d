// The header's switches. The language (also on the sign-in page) is kept in a cookie the
// server reads (docs/pages.md, "Languages"); the units are the user's own, kept by the
// server (`PUT /api/v1/me`, docs/pages.md, "Units"), so they follow them to the cab's
// phone. Either way the page is loaded again in the new choice.
document.addEventListener("DOMContentLoaded", () => {
  const select = document.querySelector("#language select");
  if (select) {
    select.addEventListener("change", () => {
      document.cookie = `wg_lang=${encodeURIComponent(select.value)}; path=/; max-age=31536000; samesite=lax`;
      location.reload();
    });
  }
  const units = document.querySelector("#units select");
  if (units) {
    units.addEventListener("change", async () => {
      const result = await wg.api("PUT", "/api/v1/me", { units: units.value }).catch(() => null);
      if (result && result.ok) { location.reload(); return; }
      wg.flash("error", result ? wg.errorOf(result).message : wg.t("acct-js-no-answer"));
    });
  }
});
