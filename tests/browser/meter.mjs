// The cab page when the meter stops: started by tests/tests/metering.rs, which runs the
// server and a bridge whose hopper runs empty. Signs in, opens the cab page of WG_JOB and
// prints one JSON line when the meter alarm shows: {"alarm_ms": <Date.now()>, "text": ...}.
import { chromium } from "playwright-core";

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set`);
  return v;
};
const BASE = env("WG_BASE");
const browser = await chromium.launch({
  executablePath: process.env.WG_CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage({ viewport: { width: 412, height: 860 } });
  await page.goto(`${BASE}/login`);
  await page.getByLabel("Username").fill(env("WG_USER"));
  await page.getByLabel("Password").fill(env("WG_PASS"));
  await page.getByRole("button", { name: "Sign in" }).click();
  await page.waitForURL((url) => !url.pathname.startsWith("/login"));
  await page.goto(`${BASE}/jobs/${env("WG_JOB")}/cab`);
  await page.locator("#feed[data-kind='live']").waitFor({ timeout: 20_000 });
  // Ready: the Rust side lets the meter run dry from here.
  console.log(JSON.stringify({ ready_ms: Date.now() }));
  // Read in the page the moment the alarm shows: the list is drawn again with each state.
  const seen = await page.waitForFunction(() => {
    const e = document.getElementById("meter-alarm");
    if (!e) return null;
    return {
      alarm_ms: Date.now(), text: e.textContent, first: e.parentElement.firstElementChild.id,
      loud: getComputedStyle(e).fontWeight, role: e.getAttribute("role"),
    };
  }, null, { timeout: 60_000, polling: 50 });
  console.log(JSON.stringify(await seen.jsonValue()));
} finally {
  await browser.close();
}
