// Opens a field page, a job's live map and its report in headless Chromium and prints
// how long each takes, from the navigation to its map drawn, and the bytes it fetched.
// Run by the bench crate's `pages` part (docs/benchmarks.md), which sets up the server:
// WG_BASE, WG_COOKIE (a signed-in session's cookie), WG_FIELD, WG_JOB, WG_REPEATS.
import { chromium } from "playwright-core";

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set`);
  return v;
};
const BASE = env("WG_BASE");
const REPEATS = Number(process.env.WG_REPEATS || 5);

const browser = await chromium.launch({
  executablePath: process.env.WG_CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"],
});
const context = await browser.newContext({ viewport: { width: 1440, height: 900 } });
await context.addCookies(env("WG_COOKIE").split("; ").map((pair) => {
  const [name, ...value] = pair.split("=");
  return { name, value: value.join("="), url: BASE };
}));
const page = await context.newPage();
const errors = [];
page.on("pageerror", (e) => errors.push(e.message));

const pages = [
  ["field page", `/fields/${env("WG_FIELD")}`, '#rate-map[data-cells="1000000"]'],
  ["live map", `/jobs/${env("WG_JOB")}`, "#live-map[data-worked]:not([data-worked='0'])"],
  ["report", `/jobs/${env("WG_JOB")}/report`, '#report-map[data-cells="1000000"]'],
];
for (const [name, path, drawn] of pages) {
  const times = [];
  let bytes = 0;
  for (let i = 0; i < REPEATS; i++) {
    const start = Date.now();
    await page.goto(`${BASE}${path}`);
    await page.locator(drawn).waitFor({ timeout: 60000 });
    times.push(Date.now() - start);
    bytes = await page.evaluate(() => [performance.getEntriesByType("navigation")[0], ...performance.getEntriesByType("resource")]
      .reduce((sum, e) => sum + (e.encodedBodySize || 0), 0));
  }
  const sorted = [...times].sort((a, b) => a - b);
  console.log(`pages: ${name} in the browser: median ${sorted[Math.floor(sorted.length / 2)]} ms, ` +
    `best ${sorted[0]} ms, worst ${sorted.at(-1)} ms over ${REPEATS}; ${(bytes / 1e6).toFixed(2)} MB fetched`);
}
// At whole-field zoom the finished job's map is the record, the worked lines over every cell.
const worked = await page.goto(`${BASE}/jobs/${env("WG_JOB")}`).then(() => page.locator("#live-map[data-worked]:not([data-worked='0'])").getAttribute("data-worked"));
console.log(`pages: the live map drew a record of ${worked} stays`);
await browser.close();
if (errors.length) {
  console.error(errors.join("\n"));
  process.exit(1);
}
