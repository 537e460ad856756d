// The language switch in the header (and on the sign-in page): the choice is kept in a
// cookie the server reads (docs/pages.md, "Languages"), and the page is loaded again in it.
document.addEventListener("DOMContentLoaded", () => {
  const select = document.querySelector("#language select");
  if (!select) return;
  select.addEventListener("change", () => {
    document.cookie = `wg_lang=${encodeURIComponent(select.value)}; path=/; max-age=31536000; samesite=lax`;
    location.reload();
  });
});
