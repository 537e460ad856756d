// Browser tests of wheelgrid's pages in headless Chromium (Debian's), driven by
// playwright-core. Started by tests/tests/browser.rs, which runs the server and seeds
// what the pages need; see its environment variables below. Prints one line per step
// and a closing "N passed, N failed" line; exits non-zero on any failure.
import { chromium } from "playwright-core";
import { spawn, spawnSync } from "node:child_process";
import { mkdirSync, readFileSync } from "node:fs";
import net from "node:net";
import assert from "node:assert/strict";

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set`);
  return v;
};
const BASE = env("WG_BASE");
const USER = env("WG_USER");
const PASS = env("WG_PASS");
const NEW_PASS = "browser-test-password-1";
const ADMIN = env("WG_ADMIN");
const ADMIN_PASS = env("WG_ADMIN_PASS");
const LIVE_JOB = env("WG_LIVE_JOB");
const CAB_JOB = env("WG_CAB_JOB");
const BRIDGE = env("WG_BRIDGE");
const DEVICE_TOKEN = env("WG_DEVICE_TOKEN");
const FREE_DEVICE_TOKEN = env("WG_FREE_DEVICE_TOKEN");
const BOOM_JOB = env("WG_BOOM_JOB");
const BOOM_TOKEN = env("WG_BOOM_TOKEN");
const DIP_JOB = env("WG_DIP_JOB");
const DIP_TOKEN = env("WG_DIP_TOKEN");
const LONG_JOB = env("WG_LONG_JOB");
const SHOTS = process.env.WG_SHOTS || "screenshots";
mkdirSync(SHOTS, { recursive: true });

const browser = await chromium.launch({
  executablePath: process.env.WG_CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync"],
});
const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
const page = await context.newPage();
const problems = [];
page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
// Failed requests (a 404 for a field with no prescription yet, the 422 of a bad upload)
// are answers the pages handle; script errors are what must not happen.
page.on("console", (m) => { if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) problems.push(`console: ${m.text()}`); });

let passed = 0, failed = 0;
async function step(name, body) {
  const began = Date.now();
  const took = () => `${((Date.now() - began) / 1000).toFixed(1)} s`;
  try {
    await body();
    passed++;
    console.log(`ok - ${name} (${took()})`);
  } catch (e) {
    failed++;
    console.log(`FAILED - ${name} (${took()}): ${e.stack || e}`);
  } finally {
    await page.screenshot({ path: `${SHOTS}/${String(passed + failed).padStart(2, "0")}-${name.replace(/\W+/g, "-")}.png`, fullPage: true }).catch(() => {});
  }
}

await step("signing in, then changing the one-time password", async () => {
  await page.goto(`${BASE}/`);
  assert.match(page.url(), /\/login\?next=/);
  await page.getByLabel("Username").fill(USER);
  await page.getByLabel("Password").fill("not the password");
  await page.getByRole("button", { name: "Sign in" }).click();
  await page.getByText("Wrong username or password").waitFor();
  await page.getByLabel("Username").fill(USER);
  await page.getByLabel("Password").fill(PASS);
  await page.getByRole("button", { name: "Sign in" }).click();
  await page.waitForURL(/\/password$/);
  await page.getByText("one-time password").first().waitFor();
  await page.getByLabel("Current password").fill(PASS);
  await page.getByLabel("New password").fill(NEW_PASS);
  await page.getByRole("button", { name: "Change password" }).click();
  await page.getByText("Your password is changed").waitFor();
  await page.goto(`${BASE}/`);
  await page.getByRole("heading", { name: "Dashboard" }).waitFor();
  await page.getByText("Running jobs").waitFor();
});

// The administrator's own browser, kept for the season: it adds the driver first.
let office, admin;
const DRIVER = "driver", DRIVER_PASS = "season-rain-gauge-9";
await step("an administrator adds a user for the driver, with a one-time password", async () => {
  office = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  admin = await office.newPage();
  admin.on("pageerror", (e) => problems.push(`admin page error: ${e.message}`));
  admin.on("console", (m) => { if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) problems.push(`admin console: ${m.text()}`); });
  await admin.goto(`${BASE}/login`);
  await admin.getByLabel("Username").fill(ADMIN);
  await admin.getByLabel("Password").fill(ADMIN_PASS);
  await admin.getByRole("button", { name: "Sign in" }).click();
  await admin.waitForURL(/\/password$/);
  await admin.getByLabel("Current password").fill(ADMIN_PASS);
  await admin.getByLabel("New password").fill("harvest-moon-ledger-5");
  await admin.getByRole("button", { name: "Change password" }).click();
  await admin.getByText("Your password is changed").waitFor();
  await admin.getByRole("link", { name: "Users" }).click();
  await admin.waitForURL(`${BASE}/users`);
  await admin.getByText("within 72 hours, and must choose their own first").waitFor();
  await admin.getByLabel("Username").fill(DRIVER);
  await admin.getByLabel("One-time password", { exact: true }).fill("first-day-barley-1");
  await admin.getByLabel("Role", { exact: true }).selectOption("operator");
  await admin.getByRole("button", { name: "Add user" }).click();
  const row = admin.locator("tbody tr", { hasText: DRIVER });
  await row.waitFor();
  assert.match(await row.textContent(), /one-time, expires in 7[12] h/);
});

let fieldUrl, calibrationUrl;
await step("setting up a field and seeing its drawing as one types", async () => {
  await page.goto(`${BASE}/fields/new`);
  const canvas = page.locator("#grid-drawing");
  await page.getByLabel("Name").fill("Browser field");
  await page.getByLabel(/Cells along the rows/).fill("7");
  await page.getByLabel(/Cells across/).fill("4");
  await page.getByLabel(/Cell width along the start edge/).fill("18");
  await page.getByLabel(/Lean of the start edge/).fill("10");
  assert.equal(await canvas.getAttribute("data-cells"), "28");
  await page.getByText("7 × 4 cells").waitFor();
  await page.getByLabel(/Cells across/).fill("5");
  assert.equal(await canvas.getAttribute("data-cells"), "35", "the drawing follows the typing");
  await page.getByLabel(/Cells across/).fill("4");
  // Reference marks, typed in one box: a list out of order is refused under the box,
  // naming the mark; the drawing shows them as they are typed.
  const marks = page.getByLabel(/Reference marks/);
  await marks.fill("150 60");
  assert.equal(await canvas.getAttribute("data-marks"), "2");
  await page.getByText("The dashed lines are the 2 reference marks").waitFor();
  await page.getByRole("button", { name: "Create field" }).click();
  await page.locator("label:has(input[name=marks_m]) + .field-error", { hasText: "number 2: must be at least 1 m past the mark before it (150 m)" }).waitFor();
  assert.equal(await marks.getAttribute("aria-invalid"), "true");
  await marks.fill("60 150");
  await page.getByRole("button", { name: "Create field" }).click();
  await page.waitForURL(/\/fields\/\d+$/);
  fieldUrl = page.url();
  await page.getByRole("heading", { name: "Browser field" }).waitFor();
  await page.getByText("reference marks at 60, 150 m").waitFor();
  // The map is drawn once the page has asked for the field's prescription (none yet).
  await page.locator('#rate-map[data-marks="2"]').waitFor({ timeout: 5000 }).catch(() => {});
  assert.equal(await page.locator("#rate-map").getAttribute("data-marks"), "2", "the field's map draws its marks");
});

await step("editing a field: a name another field has is refused beside its box, a new one is saved", async () => {
  await page.getByRole("link", { name: "Edit field" }).click();
  await page.waitForURL(/\/fields\/\d+\/edit$/);
  const name = page.getByLabel("Name");
  assert.equal(await name.inputValue(), "Browser field");
  assert.equal(await page.getByLabel(/Cells across/).inputValue(), "4", "the form holds the field as it is");
  await name.fill("strip");
  await page.getByRole("button", { name: "Save changes" }).click();
  await page.locator("label:has(input[name=name]) + .field-error", { hasText: "another field is already called “strip”" }).waitFor();
  assert.equal(await name.getAttribute("aria-invalid"), "true");
  assert.match(await page.locator("#flash").textContent(), /Name: another field/);
  assert.doesNotMatch(await page.locator("#flash").textContent(), /name:/, "the label's words, not the field path");
  await name.fill("Browser field, east");
  await page.getByRole("button", { name: "Save changes" }).click();
  await page.waitForURL(fieldUrl);
  await page.getByRole("heading", { name: "Browser field, east" }).waitFor();
});

await step("uploading a bad prescription shows every bad line, then a good one a rate map", async () => {
  await page.goto(fieldUrl);
  await page.locator('input[type=file]').setInputFiles({ name: "bad.csv", mimeType: "text/csv",
    buffer: Buffer.from("m,n,rate\n1,1,180\n9,1,100\n1,1,120\n2,2,-5\n") });
  await page.getByRole("button", { name: "Check the file" }).click();
  const report = page.locator("#report");
  await report.getByText("nothing was stored").waitFor();
  const rows = await report.locator("tbody tr").allTextContents();
  assert.equal(rows.length, 3, rows.join(" | "));
  assert.match(rows[0], /^3/);
  assert.match(rows[1], /^4.*line 2/);
  assert.match(rows[2], /^5.*negative/);
  assert.equal(await page.locator("#preview").isHidden(), true, "a bad file has no preview");
});

await step("a good prescription is previewed with its default called out, and stored only on confirmation", async () => {
  await page.locator('input[type=file]').setInputFiles({ name: "good.csv", mimeType: "text/csv",
    buffer: Buffer.from("m,n,rate\n1,1,180\n2,1,200\n7,4,120\n") });
  await page.getByRole("button", { name: "Check the file" }).click();
  const preview = page.locator("#preview");
  await preview.getByText("Preview of good.csv — not stored yet").waitFor();
  await page.locator("#preview-default.loud", { hasText: "25 cells the file leaves out get 0 kg/ha: no product at all there" }).waitFor();
  assert.equal(await page.locator("#download").isHidden(), true, "nothing is stored by a preview");
  const stored = await page.evaluate(async (id) => (await fetch(`/api/v1/fields/${id}/prescription`)).status, fieldUrl.split("/").pop());
  assert.equal(stored, 404, "the API has no prescription either");
  await page.getByLabel(/Rate of cells the file leaves out/).fill("150");
  assert.equal(await preview.isHidden(), true, "changing the settings drops the preview of the old ones");
  await page.getByRole("button", { name: "Check the file" }).click();
  await page.locator("#preview-default", { hasText: "25 cells the file leaves out get the default 150.0 kg/ha" }).waitFor();
  assert.equal(await page.locator("#preview-default.loud").count(), 0);
  assert.match(await page.locator("#preview-summary").textContent(), /3 of 28 cells from the file; rates 120\.0–200\.0 kg\/ha/);
  await page.locator("#legend").getByText("kg/ha").first().waitFor();
  await page.getByRole("button", { name: "Store this prescription" }).click();
  await page.locator("#report").getByText("is stored").waitFor();
  await page.locator("#summary").getByText("28 cells (3 given)").waitFor();
  assert.equal(await page.locator("#download").isHidden(), false);
  // A second upload now replaces one, and says so on its button; cancelling keeps the first.
  await page.locator('input[type=file]').setInputFiles({ name: "other.csv", mimeType: "text/csv",
    buffer: Buffer.from("m,n,rate\n1,1,90\n") });
  await page.getByRole("button", { name: "Check the file" }).click();
  await page.getByRole("button", { name: "Replace the current prescription" }).waitFor();
  await page.getByRole("button", { name: "Cancel" }).click();
  await page.locator("#summary").getByText("28 cells (3 given)").waitFor();
});

await step("a zipped Shapefile of zones, written by pyshp, is previewed with where its rates came from", async () => {
  const fields = await page.evaluate(async () => (await fetch("/api/v1/fields")).json());
  const strip = fields.find((f) => f.name === "Strip");
  // One zone well round the whole strip, in longitude and latitude.
  const ring = [[125.34, 43.82], [125.36, 43.82], [125.36, 43.84], [125.34, 43.84], [125.34, 43.82]];
  const out = `${SHOTS}/zones.zip`;
  const wrote = spawnSync("python3", [new URL("../formats/write_shapefile.py", import.meta.url).pathname], {
    input: JSON.stringify({ out, name: "zones", prj: null, fields: [["Tgt_Rate", "N", 10, 2]], records: [{ rings: [ring], values: [135] }] }),
  });
  assert.equal(wrote.status, 0, String(wrote.stderr));
  await page.goto(`${BASE}/fields/${strip.id}`);
  await page.locator('input[type=file]').setInputFiles({ name: "zones.zip", mimeType: "application/zip", buffer: readFileSync(out) });
  await page.getByRole("button", { name: "Check the file" }).click();
  await page.locator("#preview").getByText("Preview of zones.zip — not stored yet").waitFor();
  await page.locator("#preview-source", { hasText: "Read from zones.shp: rates from the attribute Tgt_Rate, coordinates in WGS84 longitude/latitude." }).waitFor();
  assert.match(await page.locator("#preview-summary").textContent(), /14 of 14 cells from the file; rates 135\.0–135\.0 kg\/ha/);
  await page.getByRole("button", { name: "Cancel" }).click();
  // Two numeric attributes, neither named like a rate: the page offers both as choices.
  const two = `${SHOTS}/two-rates.zip`;
  const wroteTwo = spawnSync("python3", [new URL("../formats/write_shapefile.py", import.meta.url).pathname], {
    input: JSON.stringify({ out: two, name: "two", prj: null, fields: [["N_kg", "N", 10, 2], ["P_kg", "N", 10, 2]], records: [{ rings: [ring], values: [135, 40] }] }),
  });
  assert.equal(wroteTwo.status, 0, String(wroteTwo.stderr));
  await page.locator('input[type=file]').setInputFiles({ name: "two.zip", mimeType: "application/zip", buffer: readFileSync(two) });
  await page.getByRole("button", { name: "Check the file" }).click();
  await page.locator("#report", { hasText: "which attribute is the rate? its numeric attributes are N_kg, P_kg; choose one as the rate attribute" }).first().waitFor();
  await page.locator("#rate-choices").getByRole("button", { name: "P_kg" }).click();
  await page.locator("#preview-source", { hasText: "rates from the attribute P_kg" }).waitFor();
  assert.match(await page.locator("#preview-summary").textContent(), /rates 40\.0–40\.0 kg\/ha/);
  assert.equal(await page.locator("#rate-choices").count(), 0);
  await page.getByRole("button", { name: "Cancel" }).click();
});

await step("a prescription in pounds an acre is previewed in pounds over acres", async () => {
  await page.getByLabel("Unit (for CSV, GeoJSON and Shapefiles)").fill("lb/ac");
  await page.locator('input[type=file]').setInputFiles({ name: "pounds.csv", mimeType: "text/csv",
    buffer: Buffer.from("m,n,rate\n1,1,90.1\n7,2,150.5\n") });
  await page.getByRole("button", { name: "Check the file" }).click();
  await page.locator("#preview").getByText("Preview of pounds.csv — not stored yet").waitFor();
  // 240.6 lb/ac over two cells of 40 m x 3.6 m (0.0356 ac each), on a 0.2016 ha strip.
  assert.match(await page.locator("#preview-summary").textContent(),
    /2 of 14 cells from the file; rates 0\.0–150\.5 lb\/ac, mean 17\.2; 8\.6 lb for the field's 0\.50 ac \(0\.20 ha\)\./);
  await page.locator("#legend").getByText("lb/ac").first().waitFor();
  await page.getByRole("button", { name: "Cancel" }).click();
  await page.getByLabel("Unit (for CSV, GeoJSON and Shapefiles)").fill("kg/ha");
});

await step("typing the paper's run into a calibration gives its u", async () => {
  await page.goto(`${BASE}/calibrations`);
  await page.getByLabel("Name").fill("The paper's run");
  await page.getByRole("button", { name: "Create" }).click();
  await page.waitForURL(/\/calibrations\/\d+$/);
  calibrationUrl = page.url();
  const run = [[26.12, 26.14], [51.96, 52.02], [77.66, 77.65], [103.80, 103.81], [129.26, 129.24], [155.50, 155.50]];
  for (let i = 0; i < run.length; i++) {
    await page.getByLabel(`encoder raw distance at pole ${i + 1} (m)`).fill(String(run[i][0]));
    await page.getByLabel(`proximity raw distance at pole ${i + 1} (m)`).fill(String(run[i][1]));
  }
  await page.getByRole("button", { name: "Save the run" }).click();
  await page.locator('output[data-sensor="encoder"]', { hasText: "3.8036 %" }).waitFor();
  await page.locator('output[data-sensor="proximity"]', { hasText: "3.8337 %" }).waitFor();
  await page.locator("#capacity-result", { hasText: "encoder: 150 m" }).waitFor();
  await page.getByLabel(/^Tolerance/).fill("1");
  await page.locator("#capacity-result", { hasText: "encoder: 100 m" }).waitFor();
  const plot = await page.locator("#errors-plot").evaluate((img) => img.naturalWidth);
  assert.ok(plot > 0, "the error plot renders");
});

await step("a typed run with a typing error is questioned before it is saved, and can be removed", async () => {
  const run = [[26.12, 26.14], [5196, 52.02], [77.66, 77.65]];
  for (let i = 0; i < run.length; i++) {
    await page.getByLabel(`encoder raw distance at pole ${i + 1} (m)`).fill(String(run[i][0]));
    await page.getByLabel(`proximity raw distance at pole ${i + 1} (m)`).fill(String(run[i][1]));
  }
  await page.getByRole("button", { name: "Save the run" }).click();
  const check = page.locator("#run-check");
  await check.getByText("further from the pole than wheel slip explains").waitFor();
  assert.match(await check.textContent(), /pole 2, encoder: 5,196\.00 m read where the pole is at 50\.00 m/);
  assert.equal(await page.locator("#runs tbody tr").count(), 1, "nothing is saved before the question is answered");
  await page.getByRole("button", { name: "Save anyway" }).click();
  await page.locator("#runs tbody tr.implausible").getByText("a typing error?").waitFor();
  assert.doesNotMatch(await page.locator('output[data-sensor="encoder"]').textContent(), /^3\.8036 %$/);
  page.once("dialog", (dialog) => dialog.accept());
  await page.getByRole("button", { name: "Remove run 2" }).click();
  await page.locator('output[data-sensor="encoder"]', { hasText: "3.8036 %" }).waitFor();
  assert.equal(await page.locator("#runs tbody tr").count(), 1);
  assert.equal(await page.locator("#runs tr.implausible").count(), 0);
});

await step("a validation asks for each sensor's coefficient in its own box", async () => {
  await page.goto(`${BASE}/calibrations`);
  const boxes = page.locator("fieldset.coefficients:not([hidden])");
  assert.equal(await boxes.count(), 0, "a calibration measures u: no boxes");
  await page.getByLabel("Kind").selectOption("validation");
  assert.equal(await boxes.count(), 1, "the chosen implement's sensors only");
  await page.getByLabel("Name").fill("Check at 3.39 %");
  await boxes.getByLabel(/^encoder/).fill("3.39");
  // The proximity box left empty: the browser asks for it before anything is sent.
  await page.getByRole("button", { name: "Create" }).click();
  assert.equal(await boxes.getByLabel(/^proximity/).evaluate((i) => i.validity.valueMissing), true);
  await boxes.getByLabel(/^proximity/).fill("3.39");
  await page.getByRole("button", { name: "Create" }).click();
  await page.waitForURL(/\/calibrations\/\d+$/);
  await page.getByText("validation · poles every 25 m").waitFor();
  const id = page.url().split("/").pop();
  const setup = await page.evaluate(async (id) => (await fetch(`/api/v1/calibrations/${id}`)).json(), id);
  assert.equal(setup.sensors.encoder.coefficient, 0.0339);
  assert.equal(setup.sensors.proximity.coefficient, 0.0339);
});

await step("the job form preselects the implement's latest calibration, warns of rows longer than it supports, and asks before starting uncorrected", async () => {
  await page.goto(`${BASE}/jobs`);
  const calibration = page.getByLabel("Correction from a calibration");
  const chosen = await calibration.evaluate((s) => s.options[s.selectedIndex].textContent);
  assert.match(chosen, /^The paper's run \(implement \d+, 1 run\)$/);
  assert.equal(await page.locator("#correction-note").isHidden(), true);
  // The paper's run reached 155 m: 40 m cells stay within 6 % to 150 m, and Strip's rows are 280 m.
  await page.getByLabel("Field", { exact: true }).selectOption({ label: "Strip" });
  await page.locator("#row-warning", { hasText: "rows are 280 m long" }).waitFor();
  assert.match(await page.locator("#row-warning").textContent(), /only up to 150 m/);
  await calibration.selectOption("");
  assert.equal(await page.locator("#row-warning").isHidden(), true, "no calibration, no row length to judge");
  await page.locator("#correction-note", { hasText: "At 0 % the wheel's slip is not corrected" }).waitFor();
  await page.getByLabel("Name").fill("Uncorrected");
  let asked = null;
  page.once("dialog", (dialog) => { asked = dialog.message(); dialog.dismiss(); });
  await page.getByRole("button", { name: "Start" }).click();
  assert.match(asked || "", /without any slip correction/);
  assert.equal(page.url(), `${BASE}/jobs`, "a dismissed start starts nothing");
  await page.getByLabel(/^Or one slip coefficient for every sensor/).fill("3.8");
  assert.doesNotMatch(await page.locator("#correction-note").textContent(), /At 0 %/);
  assert.equal(await page.locator('form[data-api="POST /api/v1/jobs"]').getAttribute("data-confirm"), null, "a coefficient is a correction: no question");
});

await step("a job started from the form runs with the preselected calibration, driven by the simulated bridge", async () => {
  await page.goto(`${BASE}/jobs`);
  await page.getByLabel("Name").fill("Strip, spring urea");
  await page.getByLabel("Field", { exact: true }).selectOption({ label: "Strip" });
  await page.locator("#row-warning", { hasText: "rows are 280 m long" }).waitFor();
  await page.getByLabel("Device", { exact: true }).selectOption({ label: "field-bridge" });
  assert.match(await page.getByLabel("Correction from a calibration").evaluate((s) => s.options[s.selectedIndex].textContent), /^The paper's run/);
  await page.getByLabel("Product", { exact: true }).selectOption({ label: "Urea 46 (46 N · 0 P₂O₅ · 0 K₂O · 0 S (%))" });
  await page.getByRole("button", { name: "Start" }).click();
  await page.waitForURL(/\/jobs\/\d+$/);
  await page.getByRole("heading", { name: "Strip, spring urea" }).waitFor();
  const job = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), page.url().split("/").pop());
  assert.ok(job.calibration_id > 0, "the job runs with the calibration");
  assert.ok(Math.abs(job.coefficients.encoder - 0.038036) < 1e-6, JSON.stringify(job.coefficients));
  assert.equal(job.product.name, "Urea 46", "the job spreads the product chosen");
  assert.equal(job.nutrients.from, "commanded");
  const bridge = spawn(BRIDGE, ["--server", BASE, "simulate", "--passes", "1", "--pass-length", "100", "--speedup", "20"],
    { env: { ...process.env, WHEELGRID_DEVICE_TOKEN: FREE_DEVICE_TOKEN, WHEELGRID_LOG: "warn" }, stdio: ["ignore", "ignore", "inherit"] });
  try {
    await page.locator("#cell", { hasText: /^\(2, 1\)$/ }).waitFor({ timeout: 40000 });
    assert.match(await page.locator("#band").textContent(), /^± \d+\.\d{2} m$/, "the calibration's uncertainty band is shown");
  } finally {
    bridge.kill();
  }
});

await step("the live map follows a simulated job's current cell", async () => {
  await page.goto(`${BASE}/jobs/${LIVE_JOB}`);
  await page.locator("#bridge").waitFor();
  const bridge = spawn(BRIDGE, ["--server", BASE, "simulate", "--passes", "2", "--pass-length", "279", "--speedup", "15"],
    { env: { ...process.env, WHEELGRID_DEVICE_TOKEN: DEVICE_TOKEN, WHEELGRID_LOG: "warn" }, stdio: ["ignore", "ignore", "inherit"] });
  try {
    const seen = new Set();
    const start = Date.now();
    while (seen.size < 4 && Date.now() - start < 40000) {
      const cell = await page.locator("#cell").textContent();
      if (/^\(\d+, \d+\)$/.test(cell)) seen.add(cell);
      await page.waitForTimeout(100);
    }
    assert.ok(seen.size >= 4, `the cell changed on the map: ${[...seen].join(" ")}`);
    assert.equal(await page.locator("#bridge").textContent(), "bridge online");
    const mapped = await page.locator("#live-map").getAttribute("data-cell");
    assert.match(mapped, /^\d+,\d+$/);
  } finally {
    bridge.kill();
  }
});

// Pixels of the worked area's blue on a canvas: it is the only blue the maps draw.
const workedPixels = (canvas) => canvas.evaluate((c) => {
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let blue = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i + 2] > d[i] + 40 && d[i + 2] > d[i + 1] + 20) blue++;
  return blue;
});

await step("the live map fits the field, zooms, numbers its cells and names the cell under the pointer", async () => {
  const map = page.locator("#live-map");
  const box = await map.boundingBox();
  assert.ok(box.height > box.width * 1.4, `a long strip is drawn tall, not in a square: ${JSON.stringify(box)}`);
  assert.ok(await workedPixels(map) > 0, "the worked area is drawn");
  assert.equal(await map.getAttribute("data-numbered"), "false", "cells 3.6 m wide are too small to number at the whole field");
  await page.getByRole("button", { name: "Zoom in" }).click();
  await page.getByRole("button", { name: "Zoom in" }).click();
  await page.getByRole("button", { name: "Zoom in" }).click();
  assert.equal(await map.getAttribute("data-zoom"), "8");
  assert.equal(await map.getAttribute("data-numbered"), "true", "zoomed in, each cell shows its number");
  await page.getByRole("button", { name: "Whole field" }).click();
  assert.equal(await map.getAttribute("data-zoom"), "1");
  // The first column's bottom cell: just left of the middle (the strip is centred), near the bottom.
  // The strip is 7.2 m wide on 280 m: a few pixels, so 2 px left of the middle.
  await map.hover({ position: { x: box.width / 2 - 2, y: box.height - 30 } });
  const tip = page.locator("#map-tip");
  await tip.waitFor();
  assert.match(await tip.textContent(), /^Cell \(1, 1\) · prescribed 101\.0 kg\/ha · applied [\d.,]+ kg\/ha over [\d.,]+ ha$/);
  await page.locator("#legend").getByText("worked").waitFor();
  await page.locator("#bearing", { hasText: "the rows bear 12.5° from north" }).waitFor();
  // Cell (1, 1) is worked, and its rate's colour shows between the worked area's lines.
  const patch = await map.evaluate((c, [x, y]) => {
    const k = c.width / c.getBoundingClientRect().width;
    const d = c.getContext("2d").getImageData(Math.round((x - 6) * k), Math.round((y - 6) * k), Math.round(12 * k), Math.round(12 * k)).data;
    let rate = 0, lines = 0, n = 0;
    for (let i = 0; i < d.length; i += 4) {
      n++;
      if (d[i + 1] > d[i + 2] + 20) rate++;
      if (d[i + 2] > d[i] + 40 && d[i + 2] > d[i + 1] + 20) lines++;
    }
    return { rate, lines, n };
  }, [box.width / 2 - 4, box.height - 30]);
  assert.ok(patch.lines > 0 && patch.rate > patch.n * 0.3, `the worked cell (1, 1) shows its rate between the lines: ${JSON.stringify(patch)}`);
  await page.screenshot({ path: `${SHOTS}/live-map.png`, fullPage: true });
  // On an office screen the whole field, its start edge and the legend are in view.
  await page.setViewportSize({ width: 1440, height: 900 });
  await page.reload();
  await page.locator("#legend").getByText("worked").waitFor();
  for (const id of ["#live-map", "#legend"]) {
    const b = await page.locator(id).boundingBox();
    assert.ok(b.y + b.height <= 900, `${id} ends ${Math.round(b.y + b.height)} px down a 1440 x 900 screen`);
  }
  await page.screenshot({ path: `${SHOTS}/live-map-1440x900.png` });
  await page.setViewportSize({ width: 1280, height: 800 });
  await page.goto(`${BASE}/`);
  assert.match(await page.locator(`.progress[data-job="${LIVE_JOB}"]`).textContent(), /^pass \d+, \w+ · \d+ of 14 cells · \d+\.\d{3} ha · \d+\.\d kg$/);
});

await step("the live map says its figures are old when it has no feed", async () => {
  await page.goto(`${BASE}/jobs/${LIVE_JOB}`);
  await page.locator("#feed", { hasText: /^Live$/ }).waitFor();
  await page.route("**/live", (route) => route.abort());
  await page.reload();
  await page.locator("#feed", { hasText: "No news from the server" }).waitFor({ timeout: 4000 });
  assert.equal(await page.locator(".live").evaluate((e) => e.classList.contains("stale")), true);
  await page.screenshot({ path: `${SHOTS}/live-map-stale.png`, fullPage: true });
  await page.unroute("**/live");
  await page.locator("#feed", { hasText: /^Live$/ }).waitFor({ timeout: 8000 });
  assert.equal(await page.locator(".live").evaluate((e) => e.classList.contains("stale")), false);
});

// The cab page's link to the server, which a step can cut (every connection closed and
// new ones refused, as when the router is gone) or stall (nothing passes either way, as
// when the tractor leaves the Wi-Fi's reach; what was sent arrives when it mends).
// Chromium's own offline mode would not do: it leaves an open event stream flowing.
const link = await new Promise((resolve) => {
  const { hostname, port } = new URL(BASE);
  const pipes = new Set();
  let mode = "up";
  const server = net.createServer((client) => {
    if (mode === "cut") { client.destroy(); return; }
    const pipe = { client, upstream: net.connect(Number(port), hostname), held: [] };
    pipes.add(pipe);
    const forward = (to) => (chunk) => { if (mode === "up") to.write(chunk); else pipe.held.push([to, chunk]); };
    const close = () => { pipes.delete(pipe); pipe.client.destroy(); pipe.upstream.destroy(); };
    for (const [from, to] of [[pipe.client, pipe.upstream], [pipe.upstream, pipe.client]]) {
      from.on("data", forward(to));
      from.on("close", close);
      from.on("error", close);
    }
  });
  server.listen(0, "127.0.0.1", () => resolve({
    url: `http://127.0.0.1:${server.address().port}`,
    cut() { mode = "cut"; for (const p of pipes) { p.client.destroy(); p.upstream.destroy(); } },
    stall() { mode = "stalled"; },
    mend() {
      mode = "up";
      for (const p of pipes) { for (const [to, chunk] of p.held) to.write(chunk); p.held = []; }
    },
    close() { server.close(); },
  }));
});

// The cab page on a phone, in its own context (and session), through the link.
let phone, cab;
const cabShot = (name) => cab.screenshot({ path: `${SHOTS}/cab-${name}.png`, fullPage: true });
// The job's state as the server has it, asked with the cab page's own session.
const cabJob = () => cab.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), CAB_JOB);
// A key applied twice, or out of order, is ignored with this warning: counting it shows
// that each press was applied once.
const ignoredKeys = (state) => state.warnings.find((w) => w.code === "key_ignored")?.count ?? 0;
const isStale = () => cab.locator(".cab").evaluate((e) => e.classList.contains("stale"));
const keysUrl = "**/api/v1/jobs/*/keys";

await step("an implement's sections are typed in one box, and a boom's live map shows each section", async () => {
  await page.goto(`${BASE}/implements`);
  await page.getByLabel("Name", { exact: true }).fill("Boom 12 m (form)");
  await page.getByLabel(/Working width/).fill("12");
  await page.getByLabel(/Ground wheel diameter/).fill("0.62");
  const widths = page.getByLabel(/Section widths/);
  await widths.fill("4 4");
  await page.getByRole("button", { name: "Add implement" }).click();
  await page.locator("label:has(input[name=sections]) + .field-error", { hasText: "the widths must sum to working_width_m (12 m), got 8 m" }).waitFor();
  assert.equal(await widths.getAttribute("aria-invalid"), "true");
  await widths.fill("4 0 8");
  await page.getByRole("button", { name: "Add implement" }).click();
  await page.locator("label:has(input[name=sections]) + .field-error", { hasText: /^number 2: / }).waitFor();
  await widths.fill("4 4 4");
  await page.getByRole("button", { name: "Add implement" }).click();
  await page.getByRole("link", { name: "Boom 12 m (form)" }).click();
  await page.getByText("3: 4 + 4 + 4 m").waitFor();

  await page.goto(`${BASE}/jobs/${BOOM_JOB}`);
  await page.locator("#bridge").waitFor();
  // Slow enough that the feed shows the pass under way (at 4x, 100 m take 10 s).
  const bridge = spawn(BRIDGE, ["--server", BASE, "simulate", "--passes", "1", "--pass-length", "100", "--speedup", "4"],
    { env: { ...process.env, WHEELGRID_DEVICE_TOKEN: BOOM_TOKEN, WHEELGRID_LOG: "warn" }, stdio: ["ignore", "ignore", "inherit"] });
  try {
    // The boom's centres on pass 0 are at 2, 6 and 10 m over 6 m columns: the two left
    // sections meter column 1's rate, the right one column 2's.
    await page.locator("#sections", { hasText: /^1: 110\.0 · 2: 110\.0 · 3: 120\.0$/ }).waitFor({ timeout: 40000 });
    await page.locator("#live-map[data-sections='on on on']").waitFor();
    // The pass ends at 100 m: its record is the sections'.
    await page.locator("#pass", { hasText: /^2 / }).waitFor({ timeout: 40000 });
  } finally {
    bridge.kill();
  }
  const stays = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied`)).json(), BOOM_JOB);
  assert.ok(stays.length > 0 && stays.every((s) => [0, 1, 2].includes(s.section)), "every stay is a section's");
});

await step("an implement with a meter takes a catch test on its page, and shows the product per pulse", async () => {
  await page.goto(`${BASE}/implements`);
  await page.getByLabel("Name", { exact: true }).fill("Spinner (catch test)");
  await page.getByLabel("Sensor 3 name (optional)").fill("roller");
  await page.getByLabel("Sensor 3 counts").selectOption("meter");
  await page.getByRole("button", { name: "Add implement" }).click();
  await page.getByRole("link", { name: "Spinner (catch test)" }).click();
  await page.getByLabel(/^Pulses/).fill("2500");
  await page.getByLabel(/^Product caught/).fill("21");
  await page.getByRole("button", { name: "Record the catch test" }).click();
  await page.locator("#catch-tests tbody tr").waitFor();
  // The page writes the figure in the reader's locale once it has loaded.
  await page.waitForFunction(() => document.readyState !== "loading");
  assert.match(await page.locator("#kg-per-pulse").textContent(), /^0\.008400 kg a pulse, the mean of 1 catch test$/);
});

await step("pressing pass end on the cab page changes the pass", async () => {
  phone = await browser.newContext({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true });
  cab = await phone.newPage();
  cab.on("pageerror", (e) => problems.push(`cab page error: ${e.message}`));
  cab.on("console", (m) => { if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) problems.push(`cab console: ${m.text()}`); });
  // The driver's first sign-in, on the phone, from the cab page's link: the one-time
  // password is changed first, and the page then leads back to the cab page.
  await cab.goto(`${link.url}/jobs/${CAB_JOB}/cab`);
  await cab.waitForURL(/\/login\?next=/);
  await cab.getByLabel("Username").fill(DRIVER);
  await cab.getByLabel("Password").fill("first-day-barley-1");
  await cab.getByRole("button", { name: "Sign in" }).click();
  await cab.waitForURL(`${link.url}/password?next=/jobs/${CAB_JOB}/cab`);
  await cab.getByLabel("Current password").fill("first-day-barley-1");
  await cab.getByLabel("New password").fill(DRIVER_PASS);
  await cab.getByRole("button", { name: "Change password" }).click();
  await cab.getByText("Your password is changed").waitFor();
  await cab.getByRole("link", { name: "Go on to the page you opened" }).click();
  await cab.waitForURL(`${link.url}/jobs/${CAB_JOB}/cab`);
  await cab.locator("#feed", { hasText: /^Live$/ }).waitFor();
  assert.equal(await isStale(), false);
  // At the headland the one large key is Pass start; Pause and Marker do not fit yet.
  const next = cab.locator("#next-key"), hold = cab.locator("#hold-key");
  assert.equal(await next.textContent(), "Pass start");
  assert.equal(await next.isEnabled(), true);
  assert.equal(await hold.isDisabled(), true, "nothing to pause at the headland");
  assert.equal(await cab.getByRole("button", { name: "Marker" }).isDisabled(), true);
  assert.equal(await cab.getByRole("button", { name: "Finish job" }).count(), 1, "the job can be finished from the cab");
  await cab.screenshot({ path: `${SHOTS}/cab-390x844.png` });
  const place = await next.boundingBox();
  await next.click();
  await cab.locator("#pass", { hasText: "1 (forward)" }).waitFor();
  await cab.locator("#cell", { hasText: "(1, 1)" }).waitFor();
  await cab.locator("#press", { hasText: "Pass start confirmed — pass 1" }).waitFor();
  // In the pass the same key, in the same place, is Pass end; Pause and Resume are one key.
  await cab.locator("#next-key:enabled", { hasText: "Pass end" }).waitFor();
  assert.deepEqual(await next.boundingBox(), place, "the key did not move");
  await hold.click();
  await cab.locator("#phase", { hasText: "paused" }).waitFor();
  await cab.locator("#hold-key:enabled", { hasText: "Resume" }).waitFor();
  await hold.click();
  await cab.locator("#phase", { hasText: "applying" }).waitFor();
  await cab.locator("#hold-key:enabled", { hasText: "Pause" }).waitFor();
  // A slow link, so the press is seen waiting for its answer.
  await cab.route(keysUrl, async (route) => { await new Promise((r) => setTimeout(r, 800)); await route.continue(); });
  await cab.getByRole("button", { name: "Pass end" }).click();
  await cab.locator("#press", { hasText: "Pass end — sending…" }).waitFor();
  assert.equal(await cab.getByRole("button", { name: "Pass end" }).getAttribute("data-press"), "sending");
  await cabShot("pending");
  await cab.locator("#press", { hasText: "Pass end confirmed — pass 1 done, pass 2 next" }).waitFor();
  await cab.locator("#pass", { hasText: "2 (reverse)" }).waitFor();
  await cab.locator("#next-key:enabled", { hasText: "Pass start" }).waitFor();
  assert.equal(await next.getAttribute("data-press"), null);
  const fits = await cab.evaluate(() => document.documentElement.scrollHeight <= innerHeight && document.documentElement.scrollWidth <= innerWidth);
  assert.ok(fits, "the cab page fits a phone held upright without scrolling");
  assert.match(await cab.locator("#awake").textContent(), /screen/, "the page says whether it keeps the screen on");
  await cab.unroute(keysUrl);
  await cab.screenshot({ path: `${SHOTS}/cab.png`, fullPage: true });
});

await step("cab presses made with the link down wait in order, say so, and count once when it is back", async () => {
  const before = await cabJob();
  link.cut();
  await cab.getByRole("button", { name: "Pass start" }).click();
  await cab.getByRole("button", { name: "Pass end" }).click();
  await cab.locator("#press", { hasText: "Pass start — cannot reach the server, trying again" }).waitFor();
  await cab.locator("#press", { hasText: "Queued: Pass end." }).waitFor();
  assert.equal(await cab.getByRole("button", { name: "Pass end" }).getAttribute("data-press"), "queued");
  await cab.locator("#feed", { hasText: "Cannot reach the server" }).waitFor();
  assert.equal(await isStale(), true, "the figures are marked old");
  await cabShot("unreachable");
  link.mend();
  await cab.locator("#press", { hasText: "Pass end confirmed — pass 2 done, pass 3 next" }).waitFor();
  await cab.locator("#feed", { hasText: /^Live$/ }).waitFor();
  assert.equal(await isStale(), false);
  const after = await cabJob();
  assert.equal(after.pass, before.pass + 1, "the pass advanced by exactly one");
  assert.equal(after.phase, "turning");
  assert.equal(ignoredKeys(after), ignoredKeys(before), "no key was applied twice or out of order");
});

await step("a cab press whose answer is lost is sent again with its id and applied once", async () => {
  await cab.getByRole("button", { name: "Pass start" }).click();
  await cab.locator("#press", { hasText: "Pass start confirmed — pass 3" }).waitFor();
  const before = await cabJob();
  const sent = [];
  await cab.route(keysUrl, async (route) => {
    sent.push(route.request().postDataJSON());
    // The first attempt reaches the server, which applies it; its answer never returns.
    if (sent.length === 1) { await route.fetch(); await route.abort(); } else await route.continue();
  });
  await cab.getByRole("button", { name: "Pass end" }).click();
  await cab.locator("#press", { hasText: "Pass end confirmed — pass 3 done, pass 4 next" }).waitFor();
  await cab.unroute(keysUrl);
  assert.equal(sent.length, 2, JSON.stringify(sent));
  assert.equal(sent[1].id, sent[0].id, "the retry carries the first attempt's id");
  assert.equal(sent[1].key, "pass_end");
  const after = await cabJob();
  assert.equal(after.pass, before.pass + 1, "the pass advanced by exactly one");
  assert.equal(ignoredKeys(after), ignoredKeys(before), "the server applied the press once");
});

await step("a cab page whose feed goes silent says its figures are old, then live again", async () => {
  link.stall();
  const lost = Date.now();
  await cab.locator("#feed", { hasText: "No news from the server for 2 s — the figures below are old" }).waitFor({ timeout: 3500 });
  assert.ok(Date.now() - lost < 3500, `the warning took ${Date.now() - lost} ms`);
  assert.equal(await isStale(), true, "the figures are marked old");
  await cab.locator("#feed", { hasText: "No news from the server for 3 s" }).waitFor();
  await cabShot("stale");
  link.mend();
  await cab.locator("#feed", { hasText: /^Live$/ }).waitFor({ timeout: 8000 });
  assert.equal(await isStale(), false);
});

await step("the cab keys fit a phone on its side", async () => {
  await cab.setViewportSize({ width: 844, height: 390 });
  const fits = await cab.evaluate(() => document.documentElement.scrollHeight <= innerHeight && document.documentElement.scrollWidth <= innerWidth);
  assert.ok(fits, "no scrolling on its side either");
  for (const key of await cab.locator("[data-key]").all()) {
    const box = await key.boundingBox();
    assert.ok(box.y >= 0 && box.y + box.height <= 390 && box.x + box.width <= 844, `${await key.textContent()} is at ${JSON.stringify(box)}`);
  }
  await cab.screenshot({ path: `${SHOTS}/cab-landscape.png` });
  // Keys pressed on its side work as upright.
  const pass = (await cabJob()).pass;
  await cab.locator("#next-key:enabled", { hasText: "Pass start" }).click();
  await cab.locator("#press", { hasText: `Pass start confirmed — pass ${pass + 1}` }).waitFor();
  await cab.locator("#next-key:enabled", { hasText: "Pass end" }).click();
  await cab.locator("#press", { hasText: `Pass end confirmed — pass ${pass + 1} done, pass ${pass + 2} next` }).waitFor();
  await cab.setViewportSize({ width: 390, height: 844 });
});

await step("where the browser cannot keep the screen on (plain http), the cab page says so loudly and links to setting up https", async () => {
  const context = await browser.newContext({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true, storageState: await phone.storageState() });
  // What a cab page from a farm PC on plain http sees: no secure context, no screen wake lock.
  await context.addInitScript(() => {
    delete Navigator.prototype.wakeLock;
    Object.defineProperty(window, "isSecureContext", { get: () => false });
  });
  const plain = await context.newPage();
  await plain.goto(`${BASE}/jobs/${CAB_JOB}/cab`);
  const awake = plain.locator('#awake[data-kind="sleeps"]');
  await awake.waitFor();
  assert.equal(await awake.textContent(), "The screen will sleep (plain http): set its timeout to never, or serve https.");
  assert.equal(await awake.evaluate((e) => getComputedStyle(e).fontWeight), "700", "said in bold, in the warnings' red");
  for (const [width, height] of [[390, 844], [844, 390]]) {
    await plain.setViewportSize({ width, height });
    const fits = await plain.evaluate(() => document.documentElement.scrollHeight <= innerHeight && document.documentElement.scrollWidth <= innerWidth);
    assert.ok(fits, `the cab page still fits ${width} x ${height} without scrolling`);
    const box = await awake.boundingBox();
    assert.ok(box.y + box.height <= height, `the warning is in view at ${width} x ${height}: ${JSON.stringify(box)}`);
  }
  await plain.screenshot({ path: `${SHOTS}/cab-plain-http.png` });
  await awake.getByRole("link", { name: "serve https" }).click();
  await plain.waitForURL(`${BASE}/help/https`);
  await plain.getByRole("heading", { name: "Keeping the cab's screen on: https" }).waitFor();
  await plain.getByText("--tls-cert cert.pem --tls-key key.pem").waitFor();
  await context.close();
});

await step("every warning reads as a sentence on the cab page and the live map: what happened, where, what to do", async () => {
  await cab.setViewportSize({ width: 390, height: 844 });
  await cab.goto(`${link.url}/jobs/${CAB_JOB}/cab`);
  await cab.locator("#feed", { hasText: /^Live$/ }).waitFor();
  // Every kind a job raises, with the figures it carries, in the cab page's own words.
  const said = await cab.evaluate(() => [
    { code: "outside_field", pass: 2, m: 8, n: 3 },
    { code: "seq_gap", after: 41, next: 45 },
    { code: "implausible_count", sensor: "encoder", seq: 9, speed_m_s: 41.7 },
    { code: "implausible_count", sensor: "meter", seq: 9, speed_m_s: null, pulses_per_s: 9000 },
    { code: "sensor_disagreement", sensor: "encoder", difference: -0.031 },
    { code: "key_ignored", key: "pause", reason: "not applying" },
    { code: "rate_refused", pass: 1, m: 4, n: 2, rate: 9000 },
    { code: "mark_not_found", pass: 3, mark_m: 100, distance_m: 12, at_m: 88 },
    { code: "position_uncertain", pass: 4, uncertainty_m: 21.5 },
    { code: "pass_length", pass: 0, distance_m: 425, row_length_m: 300 },
    { code: "command_diverged", seq: 77, bridge: {}, server: {} },
    { code: "off_rate", pass: 2, section: 1, from_m: 40, to_m: 62, cells: [[2, 3]], cause: "meter_low", rate: 150, measured_rate: 118 },
    { code: "bridge_offline", last_seen_ms: Date.now() - 60000 },
  ].map((w) => wgWarnings.sentence(w, "kg/ha")));
  for (const sentence of said) {
    assert.doesNotMatch(sentence, /_|undefined|NaN/, sentence);
    assert.match(sentence, /^[A-Z].*[.?]$/, sentence);
  }
  assert.equal(said[7], "Marker ignored in pass 4: you were at 88 m by the count, and the nearest mark is at 100 m, 12 m away. Press Marker as you pass a mark; if you were at one, the slip correction is off.");
  assert.equal(said[9], "Pass 1 measured 425 m, and the row is 300 m: was Pass end pressed late? If not, the wheel slipped more than the calibration says.");
  assert.match(said[11], /^In pass 3, section 2, from 40 m to 62 m, the meter put out 118\.0 kg\/ha where 150\.0 was commanded: less than commanded\./);
  // The job's own: a key that does not fit is said as a sentence on both pages.
  const state = await cabJob();
  const key = state.phase === "applying" ? "resume" : "pause";
  await cab.evaluate(async ([id, key]) => {
    const csrf = document.querySelector('meta[name="csrf"]').content;
    await fetch(`/api/v1/jobs/${id}/keys`, { method: "POST", headers: { "Content-Type": "application/json", "X-CSRF-Token": csrf },
      body: JSON.stringify({ key, id: `warning-${Date.now()}` }) });
  }, [CAB_JOB, key]);
  const words = key === "resume" ? /^Resume was ignored: not paused\.( \(\d+ times so far\))?$/ : /^Pause was ignored: not applying\.( \(\d+ times so far\))?$/;
  await cab.locator("#warnings li[data-code=key_ignored]", { hasText: words }).waitFor();
  await page.goto(`${BASE}/jobs/${CAB_JOB}`);
  await page.locator("#warnings li[data-code=key_ignored]", { hasText: words }).waitFor();
  for (const p of [cab, page]) {
    for (const line of await p.locator("#warnings li").allTextContents()) assert.doesNotMatch(line, /_/, line);
  }
});

await step("cab presses made in a dead spot count where they were pressed, and the page says how late they came", async () => {
  // The implement's bridge (protocol 2), reading the counter this step prints: 10 Hz, real
  // time, 2.5 m/s, no slip, on the study's wheel (0.62 m, 360 and 30 pulses a turn).
  const bridge = spawn(BRIDGE, ["--server", BASE, "--max-backoff", "1", "stdin"],
    { env: { ...process.env, WHEELGRID_DEVICE_TOKEN: DIP_TOKEN, WHEELGRID_LOG: "warn" }, stdio: ["pipe", "pipe", "inherit"] });
  let lines = "";
  let holds = false;
  bridge.stdout.on("data", (chunk) => {
    lines += chunk;
    if (lines.includes(`"job_id":${DIP_JOB}`)) holds = true;
  });
  const perMetre = (pulses) => pulses / (Math.PI * 0.62);
  const SPEED = 2.5, ROW = 80, TURN = 12;
  // The tractor waits at the headland until its Pass start is confirmed (at `go` s), then
  // drives: pass 0 from the start edge, a 12 m turn, pass 1 back. `along(t)`: metres
  // driven at `t` s.
  let go = Infinity;
  const along = (t) => Math.min(SPEED * Math.max(0, t - go), 2 * ROW + TURN);
  const started = Date.now();
  const now = () => (Date.now() - started) / 1000;
  const m1 = (x) => x.toFixed(1);
  let stop = false;
  const counter = (async () => {
    for (let tick = 0; !stop; tick++) {
      const t = tick / 10;
      const wait = started + t * 1000 - Date.now();
      if (wait > 0) await new Promise((r) => setTimeout(r, wait));
      const d = along(t);
      bridge.stdin.write(`S ${Math.round(t * 1000)} ${Math.floor(d * perMetre(360))} ${Math.floor(d * perMetre(30))}\n`);
    }
  })();
  // Waits until `t` s after the tractor set off.
  const at = (t) => new Promise((r) => setTimeout(r, Math.max(0, started + (go + t) * 1000 - Date.now())));
  const dip = await phone.newPage();
  dip.on("pageerror", (e) => problems.push(`dip cab page error: ${e.message}`));
  try {
    await dip.goto(`${link.url}/jobs/${DIP_JOB}/cab`);
    await dip.locator("#feed", { hasText: /^Live$/ }).waitFor();
    for (let i = 0; i < 100 && !holds; i++) await new Promise((r) => setTimeout(r, 100));
    assert.ok(holds, "the bridge holds the job");
    await dip.getByRole("button", { name: "Pass start" }).click();
    await dip.locator("#press", { hasText: "Pass start confirmed — pass 1" }).waitFor();
    go = now();
    await dip.locator("#bridge", { hasText: "bridge online" }).waitFor();
    // 13 s on the phone's link goes: from here on the page hears nothing, says so, and
    // the bridge goes on metering by itself.
    await at(13);
    link.cut();
    // At the row's end (80 m on), Pass end; after the 12 m turn, Pass start: both wait.
    await at(ROW / SPEED);
    await dip.getByRole("button", { name: "Pass end" }).click();
    const pressedEnd = along(now());
    await at((ROW + TURN) / SPEED);
    await dip.getByRole("button", { name: "Pass start" }).click();
    const pressedStart1 = along(now());
    await dip.locator("#press", { hasText: "Queued: Pass start." }).waitFor();
    await dip.screenshot({ path: `${SHOTS}/cab-dead-spot-waiting.png` });
    // 40 s after it went, the link is back: both are sent, in order, with when they were made.
    await at(53);
    link.mend();
    const confirmed = dip.locator("#press", { hasText: /^Pass start confirmed — pass 2; it reached the job \d+ s late, \d+ m on, and counts where you pressed it$/ });
    await confirmed.waitFor({ timeout: 15000 });
    const words = await confirmed.textContent();
    await dip.screenshot({ path: `${SHOTS}/cab-dead-spot-confirmed.png` });
    const before = along(now());
    const state = await dip.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), DIP_JOB);
    const after = along(now());
    // Both were placed where they were pressed, within a metre. The latest of each key:
    // the first Pass start, pressed at the headland, may itself have reached the job a
    // sample or two late (placed back where the tractor stood).
    const [end, start] = ["pass_end", "pass_start"].map((k) => state.late_keys.findLast((l) => l.key === k));
    assert.ok(end && start, JSON.stringify(state.late_keys));
    assert.equal(end.pass, 0);
    assert.ok(Math.abs(end.distance_m - pressedEnd) <= 1, `pass end placed at ${end.distance_m} m, pressed at ${pressedEnd} m`);
    assert.equal(start.pass, 1, JSON.stringify(state.late_keys));
    assert.ok(Math.abs(start.distance_m - (pressedStart1 - ROW - TURN)) <= 1, `pass start placed at ${start.distance_m} m, pressed ${pressedStart1 - ROW - TURN} m into the pass`);
    assert.match(words, /late/);
    // The next pass runs on from where its Pass start was made: its distance is the tractor's.
    assert.equal(state.pass, 1);
    assert.equal(state.direction, "reverse");
    assert.ok(state.distance_m >= before - ROW - TURN - 1 && state.distance_m <= after - ROW - TURN + 1,
      `pass 1 at ${state.distance_m} m, the tractor ${before - ROW - TURN} to ${after - ROW - TURN} m in`);
    // Drive pass 1 to its end, press Pass end with the link up, and read the record.
    await at((2 * ROW + TURN) / SPEED + 0.5);
    await dip.getByRole("button", { name: "Pass end" }).click();
    await dip.locator("#press", { hasText: "Pass end confirmed — pass 2 done, pass 3 next" }).waitFor();
    const stays = await dip.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied`)).json(), DIP_JOB);
    const pass0 = stays.filter((s) => s.pass === 0), pass1 = stays.filter((s) => s.pass === 1);
    const end0 = Math.max(...pass0.map((s) => s.to_m));
    assert.ok(Math.abs(end0 - pressedEnd) <= 1, `pass 0 is recorded to ${end0} m, its end was pressed at ${pressedEnd} m`);
    assert.equal(pass0[0].from_m, 0, "pass 0 is recorded from its start");
    // Pass 1 is column 2, driven back, recorded from where its Pass start reached the
    // bridge (the controller put nothing down before: the cells there show as missed) to
    // its end.
    assert.ok(pass1.length > 0 && pass1.every((s) => s.n === 2), JSON.stringify(pass1));
    const from1 = Math.min(...pass1.map((s) => s.from_m));
    const arrived = start.distance_m + start.late_m;
    assert.ok(Math.abs(from1 - arrived) <= 1.5, `pass 1 is recorded from ${from1} m; its start reached the bridge ${arrived} m in`);
    assert.ok(Math.abs(Math.max(...pass1.map((s) => s.to_m)) - ROW) <= 1, "to its end");
    console.log(`  dead spot: pass end placed at ${m1(end.distance_m)} m (pressed at ${m1(pressedEnd)} m), pass start at ${m1(start.distance_m)} m (pressed at ${m1(pressedStart1 - ROW - TURN)} m); "${words}"`);
  } finally {
    stop = true;
    await counter;
    bridge.stdin.end();
    await new Promise((r) => { bridge.on("exit", r); setTimeout(r, 30000); });
    bridge.kill();
    await dip.close();
  }
});

await step("a cab page signed out elsewhere stops and says to sign in again", async () => {
  const other = await phone.newPage();
  await other.goto(`${link.url}/`);
  await other.getByRole("button", { name: "Sign out" }).click();
  await other.waitForURL(/\/login/);
  await other.close();
  await cab.locator("#feed", { hasText: "Signed out — sign in again to follow the job" }).waitFor({ timeout: 6000 });
  const href = await cab.getByRole("link", { name: "sign in again" }).getAttribute("href");
  assert.equal(href, `/login?next=${encodeURIComponent(`/jobs/${CAB_JOB}/cab`)}`);
  assert.equal(await isStale(), true, "the figures are marked old");
  await cabShot("signed-out");
  await cab.getByRole("link", { name: "sign in again" }).click();
  await cab.getByLabel("Username").fill(DRIVER);
  await cab.getByLabel("Password").fill(DRIVER_PASS);
  await cab.getByRole("button", { name: "Sign in" }).click();
  await cab.waitForURL(`${link.url}/jobs/${CAB_JOB}/cab`);
  await cab.locator("#feed", { hasText: /^Live$/ }).waitFor();
});

await step("the cab page's Note key opens a big box over the keys and saves the note in one press", async () => {
  const keysAt = await cab.locator("#next-key").boundingBox();
  const open = cab.getByRole("button", { name: "Note", exact: true });
  const key = await open.boundingBox();
  // The slim bar's whole height, so nothing below it moves; the box it opens is the big part.
  assert.ok(key.height >= 30 && key.width >= 44, `the Note key is ${key.width} x ${key.height} px`);
  await open.click();
  const box = cab.getByRole("dialog", { name: "Notes on the job" }).locator("textarea");
  await box.waitFor();
  const size = await box.boundingBox();
  assert.ok(size.height >= 120 && size.width >= 300, `the note box is ${size.width} x ${size.height} px`);
  await box.fill("Dry, 12 °C, wind W\nDriver: Hans");
  const save = cab.getByRole("button", { name: "Save note", exact: true });
  assert.ok((await save.boundingBox()).height >= 50, "Save is a big key");
  await save.click();
  await cab.getByText(/^Saved \(by /).waitFor();
  await cabShot("note");
  await cab.getByRole("dialog").waitFor({ state: "hidden" });
  assert.deepEqual(await cab.locator("#next-key").boundingBox(), keysAt, "the keys did not move");
  const notes = await cab.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/notes`)).json(), CAB_JOB);
  assert.equal(notes[0].text, "Dry, 12 °C, wind W\nDriver: Hans");
  assert.equal(notes[0].user_name, DRIVER);
});

await step("a job is finished from its live map, and then the cab keys are disabled while its figures stand as its last", async () => {
  await page.goto(`${BASE}/jobs/${CAB_JOB}`);
  page.once("dialog", (dialog) => dialog.accept());
  await page.getByRole("button", { name: "Finish job" }).click();
  await page.waitForURL(`${BASE}/jobs/${CAB_JOB}/report`);
  await page.goto(`${BASE}/jobs/${CAB_JOB}`);
  assert.equal(await page.getByRole("button", { name: "Finish job" }).count(), 0, "a finished job offers no Finish");
  await page.goto(`${BASE}/jobs`);
  const rowOf = (id) => page.locator("tbody tr", { has: page.locator(`a[href="/jobs/${id}"]`) }).first();
  assert.match(await rowOf(CAB_JOB).textContent(), /finished/);
  assert.equal(await rowOf(CAB_JOB).getByRole("button", { name: "Finish" }).count(), 0);
  assert.equal(await rowOf(LIVE_JOB).getByRole("button", { name: "Finish" }).count(), 1, "a running job can be finished from the list");
  await cab.locator("#feed", { hasText: "The job is finished" }).waitFor();
  assert.equal(await isStale(), false, "a finished job's figures are final, not old");
  for (const key of await cab.locator("[data-key]").all()) {
    assert.equal(await key.isDisabled(), true, `${await key.textContent()} does not fit a finished job`);
  }
  await cabShot("finished");
  await phone.close();
  link.close();
});

await step("the as-applied report shows totals and downloads", async () => {
  await page.goto(`${BASE}/jobs/${LIVE_JOB}/report`);
  await page.getByRole("link", { name: "CSV" }).waitFor();
  await page.locator("#stays tbody tr").first().waitFor();
  const area = await page.locator("#total-area").textContent();
  assert.match(area, /^\d+\.\d{3} ha$/);
  // The agronomic summary: product against the prescription, coverage, the correction.
  assert.match(await page.locator("#difference").textContent(), /^[+-]\d+\.\d %$/);
  assert.match(await page.locator("#cells-worked").textContent(), /^\d+ of 14$/);
  assert.match(await page.locator("#coverage").textContent(), /^\d+\.\d{3} of 0\.202 ha, \d+\.\d %$/);
  assert.match(await page.locator("#cells-missed").textContent(), /^\d+ due product and never worked: \(\d+, \d+\)/);
  assert.match(await page.locator("#correction").textContent(), /^a coefficient given by hand \(encoder u = 3\.80 %, proximity u = 3\.80 %\)$/);
  assert.ok(await page.locator("#cells tbody tr").count() > 0, "cell by cell, prescribed against applied");
  const saved = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied?format=csv`)).headers.get("content-disposition"), LIVE_JOB);
  assert.match(saved, /^attachment; filename="Strip_\d{4}-\d{2}-\d{2}_as-applied\.csv"$/);
  // Finished, its live map still shows what was worked (it used to show none).
  await page.goto(`${BASE}/jobs`);
  page.once("dialog", (dialog) => dialog.accept());
  await page.locator("tbody tr", { has: page.locator(`a[href="/jobs/${LIVE_JOB}"]`) }).first().getByRole("button", { name: "Finish" }).click();
  await page.locator("tbody tr", { has: page.locator(`a[href="/jobs/${LIVE_JOB}"]`) }).first().getByText("finished").waitFor();
  await page.goto(`${BASE}/jobs/${LIVE_JOB}`);
  await page.locator("#feed", { hasText: "The job is finished" }).waitFor();
  await page.waitForFunction(() => Number(document.getElementById("live-map").dataset.worked) > 0);
  assert.ok(await workedPixels(page.locator("#live-map")) > 0, "a finished job's map shows its worked area");
});

await step("the report lists a long pass's first 200 stays and the rest when asked, and outlines all of them", async () => {
  const stays = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied?pass=0`)).json(), LONG_JOB);
  assert.ok(stays.length > 200, `${stays.length} stays in the pass`);
  await page.goto(`${BASE}/jobs/${LONG_JOB}/report`);
  await page.locator("#report-map[data-pass='0']").waitFor();
  assert.equal(await page.locator("#stays tbody tr").count(), 200);
  assert.match(await page.locator("#stays-count").textContent(), new RegExp(`^${stays.length} stays in pass 1, \\d+ in the record$`));
  await page.getByRole("button", { name: `Show the other ${stays.length - 200} stays of this pass` }).click();
  assert.equal(await page.locator("#stays tbody tr").count(), stays.length);
  assert.equal(await page.locator("#stays tbody tr").last().locator("td").nth(1).textContent(), String(stays.at(-1).m));
  assert.ok(await page.locator("#stays-more").isHidden());
  // A short pass lists all its stays and offers nothing more.
  await page.goto(`${BASE}/jobs/${LIVE_JOB}/report`);
  await page.locator("#stays tbody tr").first().waitFor();
  assert.ok(await page.locator("#stays-more").isHidden());
});

await step("a user who reads US units sees pounds and acres on the field page, the live map and the report; the record keeps kg/ha", async () => {
  const job = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), LIVE_JOB);
  const summary = async () => {
    await page.goto(`${BASE}/fields/${job.field_id}`);
    await page.locator("#summary", { hasText: "for the field" }).waitFor();
    return page.locator("#summary").textContent();
  };
  const choose = (units) => Promise.all([page.waitForNavigation(), page.locator("#units select").selectOption(units)]);
  const before = /–([\d.]+) kg\/ha, mean ([\d.]+), ([\d.]+) kg for the field/.exec(await summary());
  assert.ok(before, "the field's prescription in its own kg/ha");
  await choose("us");
  assert.equal(await page.getAttribute('meta[name="units"]', "content"), "us");
  const after = /–([\d.]+) lb\/ac, mean ([\d.]+), ([\d.]+) lb for the field/.exec(await summary());
  assert.ok(after, await page.locator("#summary").textContent());
  // 1 kg/ha is 0.40468564224 / 0.45359237 lb/ac, exactly; the page rounds to 0.1.
  const perAcre = 0.40468564224 / 0.45359237;
  for (const i of [1, 2]) assert.ok(Math.abs(Number(after[i]) - Number(before[i]) * perAcre) <= 0.06, `${after[i]} lb/ac against ${before[i]} kg/ha`);
  assert.ok(Math.abs(Number(after[3]) - Number(before[3]) / 0.45359237) <= 0.06 / 0.45359237 + 0.06, `${after[3]} lb against ${before[3]} kg`);
  await page.locator("#legend").getByText("lb/ac").first().waitFor();
  // The live map's legend and the report's figures, in pounds over acres.
  await page.goto(`${BASE}/jobs/${LIVE_JOB}`);
  await page.locator("#legend").getByText("lb/ac").first().waitFor();
  await page.goto(`${BASE}/jobs/${LIVE_JOB}/report`);
  await page.locator("#stays tbody tr").first().waitFor();
  assert.match(await page.locator("#total-amount").textContent(), /^\d+\.\d lb$/);
  assert.match(await page.locator("#total-area").textContent(), /^\d+\.\d{3} ac \(\d+\.\d{3} ha\)$/);
  const shownRate = Number(await page.locator("#stays tbody tr").first().locator("td").nth(7).textContent());
  const stays = await page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied?pass=0`)).json(), LIVE_JOB);
  assert.ok(Math.abs(shownRate - stays[0].rate * perAcre) <= 0.06, `the first stay: ${shownRate} lb/ac shown, ${stays[0].rate} kg/ha stored`);
  await page.screenshot({ path: `${SHOTS}/units-us-report.png`, fullPage: true });
  // Back to each prescription's own units: kg/ha again.
  await choose("as_given");
  assert.ok(/–[\d.]+ kg\/ha/.test(await summary()));
});

await step("products are listed, added, edited and deleted on their page, and offered to a new job", async () => {
  await page.goto(`${BASE}/`);
  await page.locator("nav").getByRole("link", { name: "Products" }).click();
  await page.waitForURL(`${BASE}/products`);
  const add = async (name, n, s) => {
    await page.getByLabel("Name", { exact: true }).fill(name);
    await page.getByLabel(/^Nitrogen/).fill(n);
    await page.getByLabel(/^Sulphur/).fill(s);
    await page.getByRole("button", { name: "Add product" }).click();
    await page.locator("tbody tr", { hasText: name }).waitFor();
  };
  await add("CAN 27", "27", "4");
  // A sum over 100 % is refused under its box, nothing stored.
  await page.getByLabel("Name", { exact: true }).fill("Too rich");
  await page.getByLabel(/^Nitrogen/).fill("80");
  await page.getByLabel(/^Phosphate/).fill("40");
  await page.getByRole("button", { name: "Add product" }).click();
  await page.locator(".field-error", { hasText: "add up to 120 %" }).waitFor();
  await page.goto(`${BASE}/products`);
  await add("Spare", "10", "0");
  assert.match(await page.locator("tbody tr", { hasText: "CAN 27" }).textContent(), /27 N · 0 P₂O₅ · 0 K₂O · 4 S/);
  await page.locator("tbody tr", { hasText: "CAN 27" }).getByRole("link", { name: "CAN 27" }).click();
  await page.getByLabel("Name", { exact: true }).fill("CAN 27 (KAS)");
  await page.getByRole("button", { name: "Save product" }).click();
  await page.waitForURL(`${BASE}/products`);
  await page.locator("tbody tr", { hasText: "CAN 27 (KAS)" }).waitFor();
  page.once("dialog", (dialog) => dialog.accept());
  await page.locator("tbody tr", { hasText: "Spare" }).getByRole("button", { name: "Delete" }).click();
  await page.waitForFunction(() => ![...document.querySelectorAll("tbody tr")].some((r) => r.textContent.includes("Spare")));
  await page.goto(`${BASE}/jobs`);
  const options = await page.getByLabel("Product", { exact: true }).locator("option").allTextContents();
  assert.ok(options.some((o) => o.startsWith("CAN 27 (KAS)")), `the job form offers the product: ${options}`);
  mkdirSync(`${SHOTS}/pages`, { recursive: true });
  await page.goto(`${BASE}/products`);
  await page.screenshot({ path: `${SHOTS}/pages/products.png`, fullPage: true });
});

await step("the jobs list filters by field and day", async () => {
  await page.goto(`${BASE}/jobs`);
  const all = await page.locator("table").first().locator("tbody tr").count();
  await page.locator("#jobs-filter").getByLabel("Field").selectOption({ label: "Cab field" });
  await page.locator("#jobs-filter").getByRole("button", { name: "Filter" }).click();
  await page.waitForURL(/field_id=/);
  const rows = page.locator("table").first().locator("tbody tr");
  assert.ok(await rows.count() < all, "fewer jobs on one field");
  for (const row of await rows.all()) assert.match(await row.textContent(), /Cab field/);
  await page.goto(`${BASE}/jobs?from=2000-01-01&to=2000-12-31`);
  assert.equal(await page.locator("table").first().locator("tbody tr").count(), 0, "no job started in 2000");
});

await step("the application record prints on A4 upright: the farm's name on top, one application a block, no navigation", async () => {
  await admin.goto(`${BASE}/records`);
  await admin.getByLabel("Farm name").fill("Hof Sonnenfeld");
  await admin.getByRole("button", { name: "Save the name" }).click();
  await admin.locator("#farm-name", { hasText: "Hof Sonnenfeld" }).waitFor();
  const print = await browser.newPage({ viewport: { width: 794, height: 1123 } });
  print.on("pageerror", (e) => problems.push(`print page error: ${e.message}`));
  await print.goto(`${BASE}/login`);
  await print.getByLabel("Username").fill(USER);
  await print.getByLabel("Password").fill(NEW_PASS);
  await print.getByRole("button", { name: "Sign in" }).click();
  await print.waitForURL(`${BASE}/`);
  await print.goto(`${BASE}/records`);
  assert.ok(await print.locator("article.application").count() >= 1, "the finished jobs are listed");
  assert.equal(await print.locator("#farm-name").textContent(), "Hof Sonnenfeld");
  await print.emulateMedia({ media: "print" });
  assert.equal(await print.locator("header.top nav").isVisible(), false, "no navigation on paper");
  assert.equal(await print.locator("form").first().isVisible(), false, "no forms on paper");
  assert.equal(await print.locator("#farm-name").isVisible(), true);
  const width = await print.evaluate(() => document.documentElement.scrollWidth);
  assert.ok(width <= 794, `the record is ${width} px wide, more than A4 upright at 96 dpi`);
  const avoid = await print.evaluate(() => getComputedStyle(document.querySelector("article.application")).breakInside);
  assert.equal(avoid, "avoid");
  mkdirSync(`${SHOTS}/pages`, { recursive: true });
  await print.screenshot({ path: `${SHOTS}/pages/records-print-a4.png`, fullPage: true });
  await print.pdf({ path: `${SHOTS}/pages/records.pdf`, format: "A4" }).catch(() => {});
  await print.close();
});

await step("recompute starts from the job's correction, shows what would change, and replaces the record only when asked", async () => {
  const job = () => page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}`)).json(), LIVE_JOB);
  const record = () => page.evaluate(async (id) => (await fetch(`/api/v1/jobs/${id}/as-applied`)).text(), LIVE_JOB);
  const before = await record();
  await page.goto(`${BASE}/jobs/${LIVE_JOB}/report`);
  const form = page.locator("#recompute");
  // The job ran with 3.8 % given by hand: that is where the form starts, not at u = 0.
  assert.equal(await form.getByLabel("Calibration").inputValue(), "");
  assert.equal(await form.getByLabel(/Or one slip coefficient/).inputValue(), "3.8");
  const box = page.locator("#recompute-preview");
  await page.getByRole("button", { name: "Show what would change" }).click();
  await box.locator("#recompute-words", { hasText: "With u = 3.80 % no cell's product changes by more than 1 %" }).waitFor();
  // Uncorrected: the difference, side by side, and nothing replaced until asked.
  await form.getByLabel(/Or one slip coefficient/).fill("0");
  assert.equal(await box.isHidden(), true, "a changed form hides the old preview");
  await page.getByRole("button", { name: "Show what would change" }).click();
  await box.locator("#recompute-words", { hasText: /^With u = 0\.00 % instead of 3\.80 %, \d+ cells? would get another amount of product/ }).waitFor();
  const rows = await box.locator("tbody tr").allTextContents();
  assert.match(rows[0], /^as it is3\.80 %/);
  assert.match(rows[1], /^recomputed0\.00 %/);
  await page.getByRole("button", { name: "Keep it as it is" }).click();
  assert.equal(await box.isHidden(), true);
  assert.equal(await record(), before, "keeping it changed the record");
  assert.equal((await job()).coefficients.proximity, 0.038);
  // Typed the European way and replaced: the job keeps 3.8 %, its record the same.
  await form.getByLabel(/Or one slip coefficient/).fill("3,8");
  await page.getByRole("button", { name: "Show what would change" }).click();
  await box.locator("#recompute-words", { hasText: "no cell's product changes" }).waitFor();
  const reloaded = page.waitForEvent("load");
  await page.getByRole("button", { name: "Replace the record" }).click();
  await reloaded;
  await page.locator("#stays tbody tr").first().waitFor();
  assert.equal((await job()).coefficients.proximity, 0.038);
  assert.equal(await record(), before);
});

await step("a finished job is archived out of the list and brought back; a device and a calibration are renamed", async () => {
  await page.goto(`${BASE}/jobs`);
  await page.getByRole("button", { name: "Archive Cab job" }).click();
  const archived = page.locator("#archived");
  await archived.locator("summary", { hasText: "Archived jobs (1)" }).waitFor();
  assert.equal(await page.locator("table:not(#archived table) a", { hasText: "Cab job" }).count(), 0, "out of the list");
  await archived.locator("summary").click();
  await archived.getByRole("button", { name: "Bring back Cab job" }).click();
  await page.locator("#archived").waitFor({ state: "detached" });
  await page.getByRole("link", { name: "Cab job", exact: true }).first().waitFor();

  await page.goto(`${BASE}/devices`);
  assert.equal(await page.getByLabel("Name of device cab-phone").count(), 0, "only an administrator renames devices");

  await page.goto(`${BASE}/implements`);
  await page.getByRole("link", { name: "2BFJ-6", exact: true }).click();
  await page.getByRole("button", { name: "Save changes" }).waitFor();
  assert.match(await page.locator(".notice").textContent(), /\d+ calibration setups? (was|were) measured with this wheel/);
});

// A field of a million cells (1,000 x 1,000 of 2 m: 400 ha) with a zone map of 1,600
// zones: each page opens with its map drawn, and the time it takes is printed (the
// figures in docs/benchmarks.md). The rates reach the pages as a RateRaster.
await step("a 1,000 x 1,000-cell field opens its field page, live map and report, the implement marked", async () => {
  const origin = { lat: 52.1, lon: 5.1, bearing_deg: 0 };
  const bigField = await page.evaluate(async (origin) => {
    const call = async (method, path, body, kind) => {
      const r = await wg.api(method, path, body, kind);
      if (!r.ok) throw new Error(`${method} ${path}: ${r.status} ${JSON.stringify(r.data)}`);
      return r.data;
    };
    const field = await call("POST", "/api/v1/fields", { name: "Big field", cell_length_m: 2, cell_width_m: 2, cells_along: 1000, cells_across: 1000, origin });
    // 40 x 40 square zones of 50 m, rates 80 to 200: metres east and north of O in degrees.
    const east = 1 / (111320 * Math.cos(origin.lat * Math.PI / 180)), north = 1 / 110574;
    const features = [];
    for (let i = 0; i < 40; i++) for (let j = 0; j < 40; j++) {
      const [x0, x1, y0, y1] = [i * 50, i * 50 + 50, j * 50, j * 50 + 50];
      const ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]].map(([x, y]) => [origin.lon + x * east, origin.lat + y * north]);
      features.push({ type: "Feature", properties: { rate: 80 + ((i * 7 + j * 13) % 121) }, geometry: { type: "Polygon", coordinates: [ring] } });
    }
    await call("PUT", `/api/v1/fields/${field.id}/prescription?default_rate=100`, JSON.stringify({ type: "FeatureCollection", features }), "application/geo+json");
    return field.id;
  }, origin);
  // Devices are an administrator's to add.
  await admin.goto(`${BASE}/devices`);
  const device = await admin.evaluate(async () => (await wg.api("POST", "/api/v1/devices", { name: "big-field-bridge" })).data.id);
  const made = await page.evaluate(async ([field, device]) => {
    const implement = (await (await fetch("/api/v1/implements")).json())[0].id;
    const job = await wg.api("POST", "/api/v1/jobs", { name: "Big field job", field_id: field, implement_id: implement, device_id: device, coefficient: 0.0339 });
    if (!job.ok) throw new Error(`POST /api/v1/jobs: ${job.status} ${JSON.stringify(job.data)}`);
    return { field, job: job.data.id };
  }, [bigField, device]);
  // From the start of the navigation to the map drawn, and the bytes the page fetched.
  const open = async (path, drawn) => {
    const start = Date.now();
    await page.goto(`${BASE}${path}`);
    await page.locator(drawn).waitFor();
    const ms = Date.now() - start;
    const bytes = await page.evaluate(() => [performance.getEntriesByType("navigation")[0], ...performance.getEntriesByType("resource")]
      .reduce((sum, e) => sum + (e.encodedBodySize || 0), 0));
    return `${ms} ms, ${(bytes / 1e6).toFixed(2)} MB`;
  };
  const field = await open(`/fields/${made.field}`, '#rate-map[data-cells="1000000"]');
  assert.match(await page.locator("#legend").textContent(), /^prescribed 80 kg\/ha.*200 kg\/ha$/);
  const live = await open(`/jobs/${made.job}`, "#live-map[data-zoom]");
  // Waiting at the head of pass 1, at whole-field zoom: the marker, not a 1-pixel tick.
  await page.locator("#live-map:not([data-implement=''])[data-implement]").waitFor();
  const [a, b] = (await page.locator("#live-map").getAttribute("data-implement")).split(",").map(Number);
  const pixel = await page.evaluate(([a, b]) => [...document.getElementById("live-map").getContext("2d").getImageData(a, b, 1, 1).data], [a, b]);
  assert.deepEqual(pixel.slice(0, 3), [255, 255, 255], "the marker's hollow disc, between passes");
  await page.getByRole("button", { name: "Go to the implement" }).click();
  assert.ok(Number(await page.locator("#live-map").getAttribute("data-zoom")) > 1, "zoomed in");
  const [x, y] = (await page.locator("#live-map").getAttribute("data-implement")).split(",").map(Number);
  const [w, h] = await page.locator("#live-map").evaluate((c) => [c.width, c.height]);
  assert.ok(Math.abs(x - w / 2) <= 1 && Math.abs(y - h / 2) <= 1, `the implement in the middle: ${x},${y} of ${w}x${h}`);
  const report = await open(`/jobs/${made.job}/report`, '#report-map[data-cells="1000000"]');
  console.log(`# a 1,000 x 1,000-cell field: field page ${field}; live map ${live}; report ${report}`);
  // The worst case the format allows: a rate for every cell, 121 rates, packed a byte a
  // cell; read and drawn as the pages do.
  const worst = await page.evaluate(() => {
    const grid = { cell_length_m: 2, cell_width_m: 2, lean_deg: 0, cells_along: 1000, cells_across: 1000 };
    const packed = new Uint8Array(1e6).map((_, i) => (i * 7 + Math.floor(i / 1000) * 13) % 121);
    let text = "";
    for (let i = 0; i < packed.length; i += 8192) text += String.fromCharCode(...packed.subarray(i, i + 8192));
    const raster = { cells_along: 1000, cells_across: 1000, values: Array.from({ length: 121 }, (_, i) => 80 + i), index: btoa(text), bytes: 1 };
    const json = JSON.stringify(raster);
    const canvas = document.getElementById("report-map");
    const start = performance.now();
    wgMap.drawGrid(canvas, grid, wgMap.rates(JSON.parse(json)));
    return { ms: performance.now() - start, mb: json.length / 1e6 };
  });
  console.log(`# a rate for every one of 1,000,000 cells: ${worst.mb.toFixed(2)} MB, parsed and drawn in ${worst.ms.toFixed(0)} ms`);
});

await step("a 200 x 200-cell field draws smoothly", async () => {
  await page.goto(`${BASE}/fields/new`);
  await page.getByLabel(/Cells along the rows/).fill("200");
  await page.getByLabel(/Cells across/).fill("200");
  // Draw it twenty times over, as the live map redraws its base layer at most once; each
  // time from the rates as the server sends them, so the first drawing's work is in it.
  const ms = await page.evaluate(() => {
    const canvas = document.getElementById("grid-drawing");
    const grid = { cell_length_m: 10, cell_width_m: 10, lean_deg: 5, cells_along: 200, cells_across: 200 };
    const runs = Array.from({ length: 40000 }, (_, i) => [1, 100 + (i % 97)]);
    const start = performance.now();
    for (let i = 0; i < 20; i++) wgMap.drawGrid(canvas, grid, wgMap.ratesFromRuns(runs, grid));
    return (performance.now() - start) / 20;
  });
  assert.equal(await page.locator("#grid-drawing").getAttribute("data-cells"), "40000");
  console.log(`# drawing a 200 x 200 grid with rates: ${ms.toFixed(1)} ms`);
});

// Every page at the office's, a tablet's and a phone's size, and the cab page on a phone
// on its side too: none may scroll sideways.
const VIEWPORTS = [[1440, 900], [1024, 768], [390, 844]];
async function everySize(p, name, path, extra = []) {
  mkdirSync(`${SHOTS}/pages`, { recursive: true });
  for (const [width, height] of [...VIEWPORTS, ...extra]) {
    await p.setViewportSize({ width, height });
    await p.goto(`${BASE}${path}`);
    await p.waitForTimeout(250);
    const over = await p.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
    assert.ok(over <= 0, `${path} at ${width} x ${height} scrolls sideways by ${over} px`);
    await p.screenshot({ path: `${SHOTS}/pages/${name}-${width}x${height}.png`, fullPage: true });
  }
  await p.setViewportSize({ width: 1280, height: 800 });
}

await step("every page fits the office, a tablet and a phone without scrolling sideways", async () => {
  const field = new URL(fieldUrl).pathname;
  const pages = [["dashboard", "/"], ["fields", "/fields"], ["field-new", "/fields/new"], ["field", field],
    ["field-edit", `${field}/edit`], ["implements", "/implements"], ["devices", "/devices"],
    ["calibrations", "/calibrations"], ["calibration", new URL(calibrationUrl).pathname], ["jobs", "/jobs"],
    ["job", `/jobs/${LIVE_JOB}`], ["report", `/jobs/${LIVE_JOB}/report`], ["tokens", "/tokens"], ["password", "/password"],
    ["products", "/products"], ["records", "/records"]];
  for (const [name, path] of pages) await everySize(page, name, path);
  const implement = await page.evaluate(async () => (await (await fetch("/api/v1/implements")).json())[0].id);
  await everySize(page, "implement", `/implements/${implement}`);
  await everySize(page, "cab", `/jobs/${LIVE_JOB}/cab`, [[844, 390]]);
  const signedOut = await browser.newPage();
  await everySize(signedOut, "login", "/login");
  await signedOut.close();
  // A German office reads decimal commas (here with the words in English, as chosen).
  const german = await browser.newContext({ locale: "de-DE" });
  await german.addCookies([{ name: "wg_lang", value: "en", url: BASE }]);
  const de = await german.newPage();
  await de.goto(`${BASE}/login`);
  await de.getByLabel("Username").fill(USER);
  await de.getByLabel("Password").fill(NEW_PASS);
  await de.getByRole("button", { name: "Sign in" }).click();
  await de.waitForURL(`${BASE}/`);
  await de.goto(calibrationUrl);
  await de.locator('output[data-sensor="encoder"]', { hasText: "3,8036 %" }).waitFor();
  assert.equal(await de.locator("table.numbers tbody tr").first().locator("td").nth(2).textContent(), "26,12");
  await german.close();
});

// German and Chinese farms read the pages in their language: the browser's by default,
// switched in the header. Every page is screenshot in both, and none may show a message
// the catalogue lacks.
await step("the pages read in German and Chinese, as the browser asks, and switch back to English", async () => {
  const field = new URL(fieldUrl).pathname;
  const implement = await page.evaluate(async () => (await (await fetch("/api/v1/implements")).json())[0].id);
  const pages = [["dashboard", "/"], ["fields", "/fields"], ["field-new", "/fields/new"], ["field", field],
    ["implements", "/implements"], ["implement", `/implements/${implement}`], ["devices", "/devices"],
    ["calibrations", "/calibrations"], ["calibration", new URL(calibrationUrl).pathname], ["jobs", "/jobs"],
    ["job", `/jobs/${LIVE_JOB}`], ["cab", `/jobs/${LIVE_JOB}/cab`], ["report", `/jobs/${LIVE_JOB}/report`],
    ["tokens", "/tokens"], ["password", "/password"], ["products", "/products"], ["records", "/records"]];
  const words = { "de-DE": { lang: "de", fields: "Felder", signIn: "Anmelden" }, "zh-CN": { lang: "zh", fields: "地块", signIn: "登录" } };
  mkdirSync(`${SHOTS}/languages`, { recursive: true });
  for (const [locale, w] of Object.entries(words)) {
    const context = await browser.newContext({ locale, viewport: { width: 1280, height: 800 } });
    const p = await context.newPage();
    p.on("pageerror", (e) => problems.push(`${locale} page error: ${e.message}`));
    await p.goto(`${BASE}/login`);
    assert.equal(await p.getAttribute("html", "lang"), w.lang);
    await p.screenshot({ path: `${SHOTS}/languages/${w.lang}-login.png`, fullPage: true });
    await p.locator("input[name=username]").fill(USER);
    await p.locator("input[name=password]").fill(NEW_PASS);
    await p.getByRole("button", { name: w.signIn }).click();
    await p.waitForURL(`${BASE}/`);
    for (const [name, path] of pages) {
      await p.goto(`${BASE}${path}`);
      await p.waitForLoadState("load");
      await p.waitForTimeout(300);
      assert.equal(await p.getAttribute("html", "lang"), w.lang, path);
      const text = await p.locator("body").innerText();
      assert.ok(!text.includes("Unknown localization key"), `${locale} ${path}: a message the catalogue lacks`);
      await p.screenshot({ path: `${SHOTS}/languages/${w.lang}-${name}.png`, fullPage: true });
    }
    await p.goto(`${BASE}/fields`);
    await p.locator("nav a", { hasText: w.fields }).waitFor();
    // The switch in the header: English, kept for the next page.
    await p.locator("#language select").selectOption("en");
    await p.locator("nav a", { hasText: "Fields" }).waitFor();
    assert.equal(await p.getAttribute("html", "lang"), "en");
    await p.goto(`${BASE}/jobs`);
    await p.getByRole("heading", { name: "Jobs" }).waitFor();
    await context.close();
  }
});

// Chromium's own number boxes read "1,5" as 15 in an English browser: the pages' boxes
// are text read by wg.readNumber, the same in every locale.
await step("every number box reads 1,5 and 1.5 alike in de-DE and en-US, and refuses 1,500 in words", async () => {
  for (const locale of ["de-DE", "en-US"]) {
    const context = await browser.newContext({ locale, viewport: { width: 1280, height: 800 } });
    // The words in English, as a German who chose them reads them: the numbers are the
    // browser's locale's either way.
    await context.addCookies([{ name: "wg_lang", value: "en", url: BASE }]);
    const p = await context.newPage();
    p.on("pageerror", (e) => problems.push(`${locale} page error: ${e.message}`));
    await p.goto(`${BASE}/login`);
    await p.getByLabel("Username").fill(USER);
    await p.getByLabel("Password").fill(NEW_PASS);
    await p.getByRole("button", { name: "Sign in" }).click();
    await p.waitForURL(`${BASE}/`);
    const get = (path) => p.evaluate(async (path) => (await fetch(path)).json(), path);
    for (const separator of [",", "."]) {
      const typed = (text) => text.replaceAll(".", separator);
      const name = `Typed in ${locale} with "${separator}"`;
      await p.goto(`${BASE}/implements`);
      await p.getByLabel("Name", { exact: true }).fill(name);
      await p.getByLabel(/Working width/).fill(typed("12.5"));
      await p.getByLabel(/Ground wheel diameter/).fill(typed("0.62"));
      await p.getByLabel(/Metering delay/).fill(typed("1.5"));
      await p.getByLabel(/Section widths/).fill(typed("6.25 6.25"));
      await p.getByRole("button", { name: "Add implement" }).click();
      // The list shows what a job computes with: the delay and the sections.
      const row = p.locator("tbody tr", { hasText: name });
      await row.waitFor();
      assert.match(await row.textContent(), /12\.5 m.*1\.5 s2: 6\.25 \+ 6\.25 m/);
      const implement = (await get("/api/v1/implements")).find((i) => i.name === name);
      assert.deepEqual([implement.working_width_m, implement.wheel_diameter_m, implement.metering_delay_s, implement.sections.map((s) => s.width_m)],
        [12.5, 0.62, 1.5, [6.25, 6.25]], `${name}: ${JSON.stringify(implement)}`);

      await p.goto(`${BASE}/fields/new`);
      await p.getByLabel("Name").fill(name);
      await p.getByLabel(/Cell length along the rows/).fill(typed("40.5"));
      await p.getByLabel(/Cell width along the start edge/).fill(typed("3.6"));
      await p.getByLabel(/Lean of the start edge/).fill(typed("-2.5"));
      await p.getByLabel(/Cells along the rows/).fill("7");
      await p.getByLabel(/Cells across/).fill("4");
      await p.getByLabel(/Reference marks/).fill(typed("60.5 150"));
      await p.getByLabel(/Row length, measured/).fill(typed("280.5"));
      await p.getByLabel(/Latitude of corner O/).fill(typed("52.1"));
      await p.getByLabel(/Longitude of corner O/).fill(typed("4.35"));
      await p.getByLabel(/Bearing of the rows/).fill(typed("12.5"));
      await p.getByRole("button", { name: "Create field" }).click();
      await p.waitForURL(/\/fields\/\d+$/);
      const field = await get(`/api/v1${new URL(p.url()).pathname}`);
      assert.deepEqual([field.cell_length_m, field.cell_width_m, field.lean_deg, field.marks_m, field.row_length_m, field.origin],
        [40.5, 3.6, -2.5, [60.5, 150], 280.5, { lat: 52.1, lon: 4.35, bearing_deg: 12.5 }], `${name}: ${JSON.stringify(field)}`);
    }

    // What two readers would read apart is refused under its box, and nothing is stored.
    await p.goto(`${BASE}/fields/new`);
    await p.getByLabel("Name").fill(`Ambiguous in ${locale}`);
    await p.getByLabel(/Cell length along the rows/).fill("1,500");
    await p.getByLabel(/Cell width along the start edge/).fill("3.6");
    await p.getByLabel(/Cells along the rows/).fill("1.000");
    await p.getByLabel(/Cells across/).fill("4");
    await p.getByRole("button", { name: "Create field" }).click();
    await p.locator("label:has(input[name=cell_length_m]) + .field-error",
      { hasText: "“1,500” could be 1500 (with a thousands separator) or 1,5 (with a decimal comma): write 1500 for the first, 1,5 for the second" }).waitFor();
    await p.locator("label:has(input[name=cells_along]) + .field-error", { hasText: "“1.000” is not a whole number as written" }).waitFor();
    await p.locator("#flash .error", { hasText: "Cells along the rows" }).waitFor();
    assert.match(p.url(), /\/fields\/new$/);
    assert.equal((await get("/api/v1/fields")).filter((f) => f.name.startsWith("Ambiguous")).length, 0);

    // Every number box of every page says so as soon as it is left.
    const implements_ = await get("/api/v1/implements");
    const calibration = new URL(calibrationUrl).pathname;
    const paths = ["/fields/new", new URL(fieldUrl).pathname, "/implements", ...implements_.map((i) => `/implements/${i.id}`),
      "/calibrations", calibration, "/jobs", `/jobs/${LIVE_JOB}/report`];
    let boxes = 0;
    for (const path of paths) {
      await p.goto(`${BASE}${path}`);
      const all = p.locator("input[data-type]:not([type=hidden]):not([disabled]):not([readonly])");
      for (let i = 0; i < await all.count(); i++) {
        const box = all.nth(i);
        if (!(await box.isVisible())) continue;
        await box.fill("2,500");
        await box.press("Tab");
        const note = await box.evaluate((e) => (e.closest("label") || e).nextElementSibling?.textContent || "");
        assert.match(note, /^(number 1: )?“2,500” (could be 2500 \(with a thousands separator\)|is not a whole number as written).*2500/, `${path}: ${await box.getAttribute("name")} said "${note}"`);
        boxes++;
      }
    }
    console.log(`  ${locale}: ${boxes} number boxes on ${paths.length} pages refuse "2,500" in words`);
    await context.close();
  }
});

// axe-core, the accessibility engine, run in the page on every kind of page: an
// operator's, an administrator's, the driver's cab page, signed out, and an error.
const AXE = readFileSync(new URL("./node_modules/axe-core/axe.min.js", import.meta.url), "utf8");
async function axeScan(p, path) {
  await p.goto(`${BASE}${path}`);
  await p.waitForLoadState("networkidle").catch(() => {});
  // Evaluated by the browser's debugger, which the pages' script-src 'self' does not bar.
  await p.evaluate(AXE);
  const found = await p.evaluate(async () => (await axe.run(document, { resultTypes: ["violations"] })).violations
    .map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.slice(0, 3).map((n) => n.target.join(" ")) })));
  return found.map((v) => ({ path, ...v }));
}

await step("axe-core finds no serious or critical accessibility problem on any page", async () => {
  const field = new URL(fieldUrl).pathname;
  const implement = await page.evaluate(async () => (await (await fetch("/api/v1/implements")).json())[0].id);
  const paths = ["/", "/fields", "/fields/new", field, `${field}/edit`, "/implements", `/implements/${implement}`, "/devices",
    "/calibrations", new URL(calibrationUrl).pathname, "/jobs", `/jobs/${LIVE_JOB}`, `/jobs/${LIVE_JOB}/report`, "/tokens", "/password", "/help/https", "/nope", "/products", "/records"];
  const found = [];
  for (const path of paths) found.push(...await axeScan(page, path));
  for (const path of ["/users", "/devices"]) found.push(...await axeScan(admin, path));
  found.push(...await axeScan(page, `/jobs/${CAB_JOB}/cab`));
  const signedOut = await browser.newPage();
  found.push(...await axeScan(signedOut, "/login"));
  await signedOut.close();
  const scans = paths.length + 4;
  const bad = found.filter((v) => v.impact === "serious" || v.impact === "critical");
  const counts = ["critical", "serious", "moderate", "minor"].map((i) => `${found.filter((v) => v.impact === i).length} ${i}`).join(", ");
  console.log(`  axe-core on ${scans} pages: ${counts}`);
  for (const v of found.filter((v) => !bad.includes(v))) console.log(`  (${v.impact}) ${v.path}: ${v.id}: ${v.help} — ${v.nodes.join("; ")}`);
  assert.deepEqual(bad.map((v) => `${v.path}: ${v.id} (${v.impact}): ${v.help} — ${v.nodes.join("; ")}`), []);
});

await step("what may be deleted goes, and what a job's record needs is refused in words", async () => {
  const accept = () => page.once("dialog", (dialog) => dialog.accept());
  // A page's buttons act once its scripts have run: wait for them after each link.
  const open = async (name) => {
    await page.getByRole("link", { name, exact: true }).click();
    await page.waitForLoadState("load");
  };
  // Strip carries a job: it stays, and the page says why.
  await page.goto(`${BASE}/fields`);
  await open("Strip");
  accept();
  await page.getByRole("button", { name: "Delete field" }).click();
  await page.locator("#flash .error", { hasText: "is in a job's record, and a job's record is kept whole (jobs are never deleted), so the field stays" }).waitFor();
  // The field set up in the browser has no job: it goes.
  await page.goto(`${BASE}/fields`);
  await open("Browser field, east");
  accept();
  await page.getByRole("button", { name: "Remove the prescription" }).click();
  await page.locator("#legend", { hasText: "No prescription yet" }).waitFor();
  assert.equal(await page.locator("#download").isHidden(), true);
  accept();
  await page.getByRole("button", { name: "Delete field" }).click();
  await page.waitForURL(`${BASE}/fields`);
  assert.equal(await page.getByRole("link", { name: "Browser field, east", exact: true }).count(), 0);
  // The implement has jobs and a calibration: it stays.
  await page.goto(`${BASE}/implements`);
  accept();
  await page.getByRole("button", { name: "Delete" }).first().click();
  await page.locator("#flash .error", { hasText: /implement \d+ (has|is in a job's record)/ }).waitFor();
  // A job ran with the paper's run: it stays, and says so beside the button. The list shows its u.
  await page.goto(`${BASE}/calibrations`);
  const listed = page.locator("tbody tr", { hasText: "The paper's run" });
  assert.match(await listed.textContent(), /encoder 3\.8036 %, proximity 3\.8337 %/);
  await open("The paper's run");
  accept();
  await page.getByRole("button", { name: "Delete setup" }).click();
  await page.locator("button:has-text('Delete setup') + .refusal", { hasText: "is used by a job; it stays with the job's record" }).waitFor();
  // No job ran with the validation: it goes.
  await page.goto(`${BASE}/calibrations`);
  await open("Check at 3.39 %");
  accept();
  await page.getByRole("button", { name: "Delete setup" }).click();
  await page.waitForURL(`${BASE}/calibrations`);
  assert.equal(await page.getByRole("link", { name: "Check at 3.39 %", exact: true }).count(), 0);
});

await step("a user makes an API token, shown once, that works until it is revoked", async () => {
  await page.goto(`${BASE}/`);
  await page.getByRole("link", { name: "API tokens" }).click();
  await page.waitForURL(`${BASE}/tokens`);
  await page.getByLabel("What it is for").fill("agronomy software");
  await page.getByRole("button", { name: "Make a token" }).click();
  await page.locator("#token").waitFor();
  const token = (await page.locator("#token-value").textContent()).trim();
  assert.match(token, /^wgu_/);
  const me = (t) => page.evaluate(async (t) => {
    const r = await fetch("/api/v1/me", { headers: { Authorization: `Bearer ${t}` }, credentials: "omit" });
    return [r.status, r.ok ? (await r.json()).username : null];
  }, t);
  assert.deepEqual(await me(token), [200, USER]);
  await page.getByRole("link", { name: "Done" }).click();
  const row = page.locator("tbody tr", { hasText: "agronomy software" });
  assert.match(await row.textContent(), /in use/);
  // When it was made: in words, and as a date and time in the browser's own zone. The
  // "Done" link reloads this same address, so wait for the page's script to add the date
  // rather than read the words the server wrote before it ran.
  const made = row.locator("time[data-ms]", { hasText: /\(/ });
  await made.waitFor();
  assert.match(await made.textContent(), /^\d+ s ago \(.*\d{4}.*\d{1,2}:\d{2}.*\)$/);
  const at = Date.parse(await made.getAttribute("datetime"));
  assert.ok(Math.abs(Date.now() - at) < 120000, `made at ${await made.getAttribute("datetime")}`);
  assert.doesNotMatch(await page.content(), new RegExp(token), "the secret is not shown again");
  page.once("dialog", (dialog) => dialog.accept());
  await row.getByRole("button", { name: "Revoke" }).click();
  await page.locator("tbody tr", { hasText: "agronomy software" }).filter({ hasText: "revoked" }).waitFor();
  assert.equal((await me(token))[0], 401);
});

await step("an administrator adds a helper, changes their role, resets their password and removes them; an operator has no users page", async () => {
  const response = await page.goto(`${BASE}/users`);
  assert.equal(response.status(), 403, "an operator is refused the users page");
  assert.equal(await page.getByRole("link", { name: "Users" }).count(), 0);
  await admin.goto(`${BASE}/users`);
  await admin.getByLabel("Username").fill("helper");
  await admin.getByLabel("One-time password", { exact: true }).fill("spare-key-oak-2");
  await admin.getByLabel("Role", { exact: true }).selectOption("operator");
  await admin.getByRole("button", { name: "Add user" }).click();
  const row = admin.locator("tbody tr", { hasText: "helper" });
  await row.waitFor();
  assert.match(await row.textContent(), /one-time, expires in 7[12] h/);
  await admin.getByLabel("Role of helper").selectOption("viewer");
  await row.getByRole("button", { name: "Change role" }).click();
  await admin.waitForLoadState("load");
  await admin.waitForFunction(() => [...document.querySelectorAll("tbody tr")].some((r) => r.textContent.includes("helper") && r.querySelector("select").value === "viewer"));
  await admin.getByLabel("New one-time password for helper").fill("short");
  await row.getByRole("button", { name: "Set one-time password" }).click();
  assert.equal(await admin.getByLabel("New one-time password for helper").evaluate((i) => i.validity.valid), false, "too short to send");
  await admin.getByLabel("New one-time password for helper").fill("spare-key-elm-3");
  // The page reloads once the password is set: wait for that, or the Remove below may
  // be pressed on the page that is going away.
  await Promise.all([admin.waitForEvent("load"), row.getByRole("button", { name: "Set one-time password" }).click()]);
  admin.once("dialog", (dialog) => dialog.accept());
  await admin.locator("tbody tr", { hasText: "helper" }).getByRole("button", { name: "Remove" }).click();
  await admin.locator("tbody tr", { hasText: "helper" }).waitFor({ state: "detached" });
  assert.equal(await admin.locator("tbody tr", { hasText: DRIVER }).count(), 1, "the driver stays");
  await admin.screenshot({ path: `${SHOTS}/users.png`, fullPage: true });
  await everySize(admin, "users", "/users");
  // An administrator renames a device; a name another device has is refused beside it.
  await admin.goto(`${BASE}/devices`);
  await admin.getByLabel("Name of device cab-phone").fill("Cab-Pi");
  await admin.locator("tr", { has: admin.getByLabel("Name of device cab-phone") }).getByRole("button", { name: "Rename" }).click();
  await admin.locator(".field-error", { hasText: "another device is already called “Cab-Pi”" }).waitFor();
  await admin.getByLabel("Name of device cab-phone").fill("cab phone, tractor 2");
  await admin.locator("tr", { has: admin.getByLabel("Name of device cab-phone") }).getByRole("button", { name: "Rename" }).click();
  await admin.getByLabel("Name of device cab phone, tractor 2").waitFor();
  await office.close();
});

await step("a sign-in link crafted to send the user off-site keeps them here", async () => {
  // Chromium drops a tab from a URL, so /<tab>/evil.example would become //evil.example.
  const context = await browser.newContext();
  const p = await context.newPage();
  await p.goto(`${BASE}/login?next=/%09/evil.example`);
  await p.getByLabel("Username").fill(USER);
  await p.getByLabel("Password").fill(NEW_PASS);
  await p.getByRole("button", { name: "Sign in" }).click();
  await p.waitForURL(`${BASE}/`);
  assert.equal(new URL(p.url()).origin, new URL(BASE).origin);
  await context.close();
});

await step("no page had a script error", async () => {
  assert.deepEqual(problems, []);
});

await browser.close();
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
