// The slip learned along the row, in the browser: started by tests/tests/browser.rs, which
// runs the server and seeds WG_JOB on a field with a reference mark and a row length.
// Signs in, opens the job's live map, drives two passes with the real bridge's simulator
// (WG_BRIDGE, WG_DEVICE_TOKEN), and checks what a user sees: no slip band before a pass
// has measured anything, then a band beside the field in the colours of the job view's
// `slip_profile` with its legend, the coefficient labelled as the slip learned at the
// implement's place while the second pass runs, and on the report the profile drawn.
// Prints one JSON line of what it saw; exits non-zero on a failed check.
import { chromium } from "playwright-core";
import { spawn } from "node:child_process";
import assert from "node:assert/strict";

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set`);
  return v;
};
const BASE = env("WG_BASE");
const JOB = env("WG_JOB");
const browser = await chromium.launch({
  executablePath: process.env.WG_CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync"],
});
let bridge = null;
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  const problems = [];
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  await page.goto(`${BASE}/login`);
  await page.getByLabel("Username").fill(env("WG_USER"));
  await page.getByLabel("Password").fill(env("WG_PASS"));
  await page.getByRole("button", { name: "Sign in" }).click();
  await page.waitForURL((url) => !url.pathname.startsWith("/login"));
  await page.goto(`${BASE}/jobs/${JOB}`);
  await page.locator("#feed[data-kind='live']").waitFor({ timeout: 20_000 });
  const map = page.locator("#live-map");
  const legend = page.locator("#slip-legend");

  // Nothing learned yet: no band, no legend.
  assert.equal(await map.getAttribute("data-slip-bins"), "0");
  assert.equal(await legend.isHidden(), true, "no slip legend before a profile");
  const before = await page.locator("#coefficient").textContent();
  assert.match(before, /^2\.00 %, in force now$/);

  // Two passes at ten times real time: 16 s a pass, long enough to watch the second.
  bridge = spawn(env("WG_BRIDGE"), ["--server", BASE, "simulate", "--passes", "2", "--pass-length", "396",
    "--row-length", "396", "--marks", "200", "--speedup", "10"],
  { env: { ...process.env, WHEELGRID_DEVICE_TOKEN: env("WG_DEVICE_TOKEN"), WHEELGRID_LOG: "warn" }, stdio: ["ignore", "ignore", "inherit"] });
  const ended = new Promise((resolve) => bridge.on("exit", resolve));

  // Once the first pass ends at the row's end, the band shows what it measured.
  await page.waitForFunction(() => Number(document.getElementById("live-map").dataset.slipBins) > 0, null, { timeout: 60_000 });
  // In the second pass the coefficient is the profile's, and says so.
  const learned = page.locator("#coefficient", { hasText: "the slip learned at this place" });
  await learned.waitFor({ timeout: 60_000 });
  const during = await learned.textContent();
  assert.match(during, /^\d+\.\d{2} %: the slip learned at this place, from pass 1$/);
  assert.equal(await ended, 0, "the bridge drove both passes");

  // Both passes measured: the band's colours are the view's profile, bin by bin.
  const view = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), JOB);
  assert.deepEqual(view.slip_profile.passes, [0, 1]);
  await page.waitForFunction((passes) => document.getElementById("slip-legend").getAttribute("aria-label")?.endsWith(passes), "passes 1–2");
  const band = await page.evaluate((profile) => {
    const canvas = document.getElementById("live-map");
    const [a, b] = canvas.dataset.slipProbe.split(",").map(Number);
    const pixel = [...canvas.getContext("2d").getImageData(a, b, 1, 1).data];
    const range = wgMap.slipRange(profile);
    const first = profile.slip.find((u) => u !== null);
    const want = wgMap.slipColour((first - range.min) / (range.max - range.min || 1)).match(/\d+/g).map(Number);
    // The probe lies left of the field's start column, outside the grid.
    const v = wgMap.view(canvas, JSON.parse(document.getElementById("page-data").textContent).grid);
    return { probe: [a, b], pixel, want: [...want, 255], left_of_field: a < v.px(0, 0)[0], bins: Number(canvas.dataset.slipBins) };
  }, view.slip_profile);
  assert.deepEqual(band.pixel, band.want, JSON.stringify(band));
  assert.ok(band.left_of_field, JSON.stringify(band));
  assert.equal(band.bins, view.slip_profile.slip.filter((u) => u !== null).length);
  const known = view.slip_profile.slip.filter((u) => u !== null);
  const pct = (u) => `${(u * 100).toFixed(2)} %`;
  const legendText = await legend.textContent();
  assert.equal(await legend.isVisible(), true);
  assert.ok(legendText.includes(pct(Math.min(...known))) && legendText.includes(pct(Math.max(...known))), legendText);

  if (process.env.WG_SHOTS) await page.screenshot({ path: `${process.env.WG_SHOTS}/slip-map.png`, fullPage: true });

  // The report draws the profile without a script of its own.
  await page.goto(`${BASE}/jobs/${JOB}/report`);
  assert.equal(await page.locator("#slip-plot").isVisible(), true);
  const box = await page.locator("#slip-plot").boundingBox();
  assert.ok(box.width > 200 && box.height > 60, JSON.stringify(box));
  const placed = await page.locator("#placed").textContent();
  assert.match(placed, /^The record was placed after the fact: \d+ stays moved by \d+\.\d\d m on average, \d+\.\d\d m at most/);
  if (process.env.WG_SHOTS) {
    await page.screenshot({ path: `${process.env.WG_SHOTS}/slip-report.png`, fullPage: true });
    await page.locator("#slip").screenshot({ path: `${process.env.WG_SHOTS}/slip-card.png` });
  }
  assert.deepEqual(problems, []);
  console.log(JSON.stringify({ before, during, band, legend: legendText, placed }));
} finally {
  if (bridge && bridge.exitCode === null) bridge.kill();
  await browser.close();
}
