// The pages' shared helpers: API calls with the session's CSRF token, messages, and
// forms that submit to the REST API (data-api="METHOD /path").
"use strict";

const wg = (() => {
  const csrf = () => document.querySelector('meta[name="csrf"]')?.content || "";

  // The page's words: the scripts' catalogue of the page's language (English under it),
  // from /static/i18n/<lang>.js, read with Project Fluent's own library (docs/pages.md,
  // "Languages").
  const bundle = (() => {
    const F = window.FluentBundle;
    const b = new F.FluentBundle(window.WG_LANG || "en", { useIsolating: false });
    for (const text of window.WG_MESSAGES || []) b.addResource(new F.FluentResource(text), { allowOverrides: true });
    return b;
  })();

  // Message `id` in the page's language, with its variables: wg.t("acct-js-saved"),
  // wg.t("acct-js-item", { n: "2", message: "…" }). Numbers the text shows are
  // passed formatted (wg.number); a bare number is for choosing a plural form.
  function t(id, args) {
    const message = bundle.getMessage(id);
    if (!message || !message.value) return id;
    return bundle.formatPattern(message.value, args);
  }

  // Answers { ok, status, data, headers }; rejects only when no answer came (a dropped
  // link, or `signal` aborted), which callers that retry tell apart from an answer.
  async function api(method, path, body, contentType, signal) {
    const headers = { "X-CSRF-Token": csrf() };
    let payload = undefined;
    if (body !== undefined) {
      headers["Content-Type"] = contentType || "application/json";
      payload = contentType ? body : JSON.stringify(body);
    }
    const response = await fetch(path, { method, headers, body: payload, credentials: "same-origin", signal });
    const text = await response.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch { data = text; }
    return { ok: response.ok, status: response.status, data, headers: response.headers };
  }

  // A random id of 128 bits. `crypto.randomUUID` exists only in a secure context, and a
  // farm LAN is plain http, so the fallback is what most cabs will use.
  function uniqueId() {
    if (crypto.randomUUID) return crypto.randomUUID();
    return Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join("");
  }

  function element(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
    }
    for (const c of children) e.append(c);
    return e;
  }

  function flash(kind, message, details) {
    const box = document.getElementById("flash");
    if (!box) return;
    box.replaceChildren();
    const p = element("div", { class: kind, role: kind === "error" ? "alert" : "status" }, element("p", { text: message }));
    if (details && details.length) {
      const list = element("ul");
      for (const d of details) {
        const where = [d.line ? wg.t("acct-js-line", { line: String(d.line) }) : null, d.field].filter(Boolean).join(", ");
        list.append(element("li", { text: where ? wg.t("acct-js-where", { where, message: d.message }) : d.message }));
      }
      p.append(list);
    }
    box.append(p);
  }

  function errorOf(result) {
    const e = result.data && result.data.error;
    return e ? { message: e.message, details: e.details || [] } : { message: wg.t("acct-js-server-answered", { status: String(result.status) }), details: [] };
  }

  // Builds the JSON body of a form: dotted names nest (origin.lat, sensors.0.name),
  // data-type numbers are read as typed (and "numbers", a list separated by spaces),
  // empty optional fields are left out. Answers the body and the problems of boxes
  // whose number could not be read, each with the box's name as its field.
  function formBody(form) {
    const body = {}, problems = [];
    for (const input of form.querySelectorAll("input[name], select[name]")) {
      if (input.type === "file" || input.disabled) continue;
      let value = input.value.trim();
      if (value === "") continue;
      const type = input.dataset.type;
      if (type === "number" || type === "integer") {
        const read = readNumber(value, type === "integer");
        if (read.problem) { problems.push({ field: input.name, message: read.problem }); continue; }
        value = read.value;
      }
      if (type === "numbers") {
        const items = value.split(/[\s;]+/).filter(Boolean).map((item) => readNumber(item));
        items.forEach((r, i) => { if (r.problem) problems.push({ field: `${input.name}[${i}]`, message: r.problem }); });
        value = items.map((r) => r.value);
      }
      const path = input.name.split(".");
      let at = body;
      path.forEach((key, i) => {
        const last = i === path.length - 1;
        const nextIsIndex = !last && /^\d+$/.test(path[i + 1]);
        if (last) at[key] = value;
        else at = at[key] ??= nextIsIndex ? [] : {};
      });
    }
    if (Array.isArray(body.sensors)) body.sensors = body.sensors.filter((s) => s && s.name);
    return { body, problems };
  }

  const transforms = {
    // A validation's coefficients are typed in percent, one box a sensor.
    calibration(body) {
      if (body.coefficients) for (const name of Object.keys(body.coefficients)) body.coefficients[name] /= 100;
      return body;
    },
    // Sections are typed as their widths, one list in one box.
    implement(body) {
      if (body.sections) body.sections = body.sections.map((width_m) => ({ width_m }));
      return body;
    },
    job(body) {
      if (body.calibration_id === undefined) body.coefficient = Number(body.coefficient_percent || 0) / 100;
      delete body.coefficient_percent;
      return body;
    },
  };

  // The control a problem's field path (`origin.lat`, `sensors[1].name`) is about.
  function controlOf(form, field) {
    if (!field) return null;
    const name = field.replace(/\[(\d+)\]/g, ".$1");
    // One item of a list typed in one box (`marks_m[2]`, `sections[1].width_m`) is about
    // that box.
    const list = field.replace(/\[\d+\](\.\w+)?$/, "");
    return form.querySelector(`[name="${CSS.escape(name)}"]`) ||
      form.querySelector(`[name="${CSS.escape(list)}"][data-type="numbers"]`);
  }

  // The words a control is labelled with, without its hint.
  function labelOf(control) {
    const label = control.closest("label");
    if (!label) return control.getAttribute("aria-label") || control.name;
    const words = label.querySelector("span") || label;
    return [...words.childNodes].filter((n) => n.nodeType === Node.TEXT_NODE).map((n) => n.textContent).join(" ").trim() || control.name;
  }

  // A problem shown under its control, and read with the control's own help (null: the
  // control's note goes).
  function noteUnder(control, message) {
    const at = control.closest("label") || control;
    if (at.nextElementSibling && at.nextElementSibling.classList.contains("field-error")) at.nextElementSibling.remove();
    control.dataset.help ??= control.getAttribute("aria-describedby") || "";
    if (message === null) {
      control.removeAttribute("aria-invalid");
      if (control.dataset.help) control.setAttribute("aria-describedby", control.dataset.help);
      else control.removeAttribute("aria-describedby");
      return;
    }
    control.setAttribute("aria-invalid", "true");
    const id = uniqueId();
    at.after(element("span", { class: "field-error", id, text: message }));
    control.setAttribute("aria-describedby", `${id} ${control.dataset.help}`.trim());
  }

  // Each problem is shown under the control it is about, in the API's words without its
  // field path; the list at the top names the control by its label.
  function markInvalid(form, details) {
    for (const control of form.querySelectorAll("[aria-invalid]")) noteUnder(control, null);
    for (const p of form.querySelectorAll(".field-error")) p.remove();
    return details.map((d) => {
      const control = controlOf(form, d.field);
      if (!control) return d;
      const item = control.dataset.type === "numbers" && /\[(\d+)\](\.\w+)?$/.exec(d.field);
      noteUnder(control, item ? wg.t("acct-js-item", { n: String(Number(item[1]) + 1), message: d.message }) : d.message);
      return { ...d, field: labelOf(control) };
    });
  }

  // A number box says what it cannot read as soon as it is left, before any save (also
  // the boxes a page adds later, such as a calibration run's rows).
  function wireNumberBoxes() {
    document.addEventListener("change", (event) => {
      const box = event.target;
      if (!(box instanceof HTMLInputElement) || !box.dataset.type) return;
      const items = box.dataset.type === "numbers" ? box.value.split(/[\s;]+/).filter(Boolean) : [box.value];
      const problems = items.map((t) => readNumber(t, box.dataset.type === "integer").problem);
      const at = problems.findIndex(Boolean);
      noteUnder(box, at < 0 ? null : box.dataset.type === "numbers" ? wg.t("acct-js-item", { n: String(at + 1), message: problems[at] }) : problems[at]);
    });
  }

  // A form's body for the API, transformed as the form says; or null, with what could
  // not be read marked under its box and listed at the top.
  function bodyOf(form) {
    const { body, problems } = formBody(form);
    if (problems.length) {
      flash("error", wg.t("acct-js-not-saved"), markInvalid(form, problems));
      return null;
    }
    return form.dataset.transform ? transforms[form.dataset.transform](body) : body;
  }

  function wireForms() {
    for (const form of document.querySelectorAll("form[data-api]")) {
      form.addEventListener("submit", async (event) => {
        event.preventDefault();
        if (form.dataset.confirm && !confirm(form.dataset.confirm)) return;
        const [method, path] = form.dataset.api.split(" ");
        const body = bodyOf(form);
        if (!body) return;
        const button = form.querySelector("button[type=submit]");
        if (button) button.disabled = true;
        const result = await api(method, path, body);
        if (button) button.disabled = false;
        if (!result.ok) {
          const e = errorOf(result);
          const marked = markInvalid(form, e.details);
          flash("error", marked.length ? wg.t("acct-js-not-saved") : e.message, marked);
          return;
        }
        if (form.hasAttribute("data-show-token")) {
          document.getElementById("token-value").textContent = result.data.token;
          document.getElementById("token").hidden = false;
          form.hidden = true;
          flash("ok", wg.t("acct-js-registered", { name: String(result.data.name) }));
          return;
        }
        const then = form.dataset.then;
        if (then) location.href = then.replace("{id}", result.data && result.data.id);
        else flash("ok", wg.t("acct-js-saved"));
      });
    }
    for (const button of document.querySelectorAll("[data-api-click]")) {
      button.addEventListener("click", async () => {
        if (button.dataset.confirm && !confirm(button.dataset.confirm)) return;
        const [method, path] = button.dataset.apiClick.split(" ");
        button.disabled = true;
        const result = await api(method, path, button.dataset.body ? JSON.parse(button.dataset.body) : undefined);
        button.disabled = false;
        if (!result.ok) { refusal(button, errorOf(result).message); return; }
        if (button.dataset.then) location.href = button.dataset.then;
      });
    }
  }

  // Why a button's action was refused, beside the button (a long page's top is out of
  // sight), and in the page's message area too.
  function refusal(button, message) {
    const next = button.nextElementSibling;
    if (next && next.classList.contains("refusal")) next.remove();
    const note = element("span", { class: "refusal", role: "alert", text: message });
    button.after(note);
    note.scrollIntoView({ block: "nearest" });
    flash("error", message);
  }

  function pageData() {
    const node = document.getElementById("page-data");
    return node ? JSON.parse(node.textContent) : {};
  }

  // A pass as people count it: the API counts passes from 0, the pages from 1.
  const passNumber = (index) => index + 1;

  // Hectares in the area a rate's unit is per: an acre (4,046.8564224 m²) for lb/ac and
  // gal/ac, else a hectare.
  const HA_PER_ACRE = 0.40468564224;
  const unitArea = (unit) => (unit || "").endsWith("/ac") ? HA_PER_ACRE : 1;
  const KG_PER_LB = 0.45359237, LITRES_PER_GALLON = 3.785411784;

  // The units the signed-in user reads figures in (docs/pages.md, "Units"): `as_given`
  // (each prescription's own), `metric` or `us`, from the header's switch.
  const units = document.querySelector('meta[name="units"]')?.content || "as_given";

  // A product unit read, as core::units reads it: a mass (kg, lb, also of a nutrient:
  // "kg N"), a volume (L, gal) or a count (seeds), what one is in kg or litres, and what
  // follows the mass's name (" N").
  function measure(product) {
    const at = product.indexOf(" ");
    const head = at < 0 ? product : product.slice(0, at), rest = at < 0 ? "" : product.slice(at);
    if (head === "kg") return { kind: "mass", metric: 1, rest };
    if (head === "lb" || head === "lbs") return { kind: "mass", metric: KG_PER_LB, rest };
    if (!rest && ["L", "l", "litres", "liters"].includes(head)) return { kind: "volume", metric: 1, rest };
    if (!rest && head === "gal") return { kind: "volume", metric: LITRES_PER_GALLON, rest };
    return { kind: "count", metric: 1, rest: product };
  }

  // How a rate in `unit` reads in the user's units, by exact factors as on the server
  // (core::units::Units::shown): { unit, product, perAcre, rate(v), amount(v) }, where
  // `rate` and `amount` take figures in the prescription's own unit and its product.
  // A count (seeds/ha) keeps its name and converts its area only.
  function shown(unit) {
    const given = unit || "kg/ha";
    const slash = given.lastIndexOf("/");
    const product = slash < 0 ? given : given.slice(0, slash), own = slash < 0 ? "ha" : given.slice(slash + 1);
    const givenHa = own === "ac" ? HA_PER_ACRE : 1;
    const m = measure(product);
    if (units !== "metric" && units !== "us") {
      return { unit: given, product, perAcre: givenHa !== 1, rate: scale(1), amount: scale(1) };
    }
    const us = units === "us";
    const [head, metric] = { mass: us ? ["lb", KG_PER_LB] : ["kg", 1], volume: us ? ["gal", LITRES_PER_GALLON] : ["L", 1], count: ["", 1] }[m.kind];
    const areaHa = us ? HA_PER_ACRE : 1, name = head + m.rest, f = m.metric / metric;
    return { unit: `${name}/${us ? "ac" : "ha"}`, product: name, perAcre: us, rate: scale(f * areaHa / givenHa), amount: scale(f) };
  }
  // Multiplies by `f`, leaving a figure not known (null) not known.
  const scale = (f) => (v) => (v === null || v === undefined ? v : v * f);
  // The product a rate's unit measures, as the user reads it (kg, L, lb, gal).
  const productOf = (unit) => shown(unit).product;
  // An area in hectares as the user reads areas beside a rate in `unit`: acres (with the
  // hectares beside) for a rate per acre.
  function area(ha, unit, digits = 2) {
    if (!shown(unit).perAcre) return `${number(ha, digits)} ha`;
    return `${number(ha / HA_PER_ACRE, digits)} ac (${number(ha, digits)} ha)`;
  }
  // A nutrient's kg/ha as the user reads it: lb/ac in US units.
  const nutrientRate = (kgHa) => (units === "us" ? kgHa / KG_PER_LB * HA_PER_ACRE : kgHa);
  const nutrientRateUnit = units === "us" ? "lb/ac" : "kg/ha";
  // A rate in `unit` as the user reads it, with its unit: "133.8 lb/ac".
  const rate = (v, unit, digits = 1) => `${number(shown(unit).rate(v), digits)} ${shown(unit).unit}`;
  // An amount of the product of `unit`, as the user reads it: "12.5 lb".
  const amount = (v, unit, digits = 1) => `${number(shown(unit).amount(v), digits)} ${shown(unit).product}`;

  // Numbers as the reader's locale writes them (26.12 or 26,12), with `digits` decimals.
  const formats = new Map();
  function number(v, digits = 1) {
    if (v === null || v === undefined || Number.isNaN(v)) return "–";
    if (!formats.has(digits)) formats.set(digits, new Intl.NumberFormat(undefined, { minimumFractionDigits: digits, maximumFractionDigits: digits }));
    return formats.get(digits).format(v);
  }

  // A number as it is typed: with a decimal comma as a European keyboard gives it (26,12)
  // or a decimal point as an English one does (26.12), read alike. What readers would
  // read apart is refused in words: 1,500 is one and a half in Germany and fifteen
  // hundred in England, so a separator before exactly three digits after one to three
  // (not 0,500) is asked about, as is grouping (1.000.000, 1 000). A box of whole
  // numbers takes no separator at all. Answers { value } (undefined for an empty box)
  // or { problem }.
  function readNumber(text, whole = false) {
    const typed = String(text).trim();
    if (typed === "") return { value: undefined };
    const at = /^([+\-\u2212]?)(\d*)(?:([.,])(\d*))?$/.exec(typed);
    if (!at || at[2] + (at[4] ?? "") === "") {
      const grouped = /^[+\-\u2212]?\d{1,3}([.,'\s\u00a0\u202f]\d{3})+([.,]\d+)?$/.test(typed);
      return { problem: grouped ? wg.t("acct-js-thousands-separator", { typed }) : wg.t("acct-js-not-a-number", { typed }) };
    }
    const [, sign, digits, separator, fraction = ""] = at;
    if (whole && separator) {
      const example = `${digits || "0"}${fraction.length === 3 ? fraction : ""}`;
      return { problem: wg.t("acct-js-not-whole", { typed, example }) };
    }
    if (separator && fraction.length === 3 && /^[1-9]\d{0,2}$/.test(digits)) {
      const short = fraction.replace(/0+$/, "");
      const decimal = short.length < 3 ? `${digits}${separator}${short || "0"}` : `${digits}${separator}${fraction}0`;
      return { problem: wg.t("acct-js-ambiguous", {
        typed, thousands: `${digits}${fraction}`, short: `${digits}${separator}${short || "0"}`,
        separator: separator === "," ? "comma" : "point", decimal,
      }) };
    }
    const value = Number(`${sign === "" || sign === "+" ? "" : "-"}${digits || "0"}.${fraction || "0"}`);
    if (!Number.isFinite(value) || (whole && !Number.isSafeInteger(value))) return { problem: wg.t("acct-js-too-large", { typed }) };
    return { value };
  }
  const parseNumber = (text) => readNumber(text).value ?? NaN;

  // On a phone a table's rows become cards, each cell led by its column's heading: the
  // headings are copied onto the cells, also onto rows a page adds later.
  function labelCells(table) {
    const heads = [...table.querySelectorAll("thead th")].map((th) => th.textContent.trim());
    for (const row of table.querySelectorAll("tbody tr")) {
      [...row.cells].forEach((cell, i) => { if (!cell.dataset.label && heads[i]) cell.dataset.label = heads[i]; });
    }
  }
  function reflowTables() {
    for (const table of document.querySelectorAll("main table")) {
      labelCells(table);
      const body = table.querySelector("tbody");
      if (body) new MutationObserver(() => labelCells(table)).observe(body, { childList: true });
    }
  }

  // Figures the server wrote (data-num, with data-digits and data-unit) in the reader's
  // locale: 3,8036 % in Germany, 3.8036 % in England.
  function localNumbers() {
    for (const e of document.querySelectorAll("[data-num]")) {
      const value = Number(e.dataset.num);
      if (Number.isFinite(value)) e.textContent = number(value, Number(e.dataset.digits ?? 1)) + (e.dataset.unit ? ` ${e.dataset.unit}` : "");
    }
  }

  // Moments the server wrote as "13 min ago" (time[data-ms]) also with their date and
  // time in the reader's own zone: 13 min ago (24 Dec 2026, 14:02).
  const moments = new Intl.DateTimeFormat(undefined, { dateStyle: "medium", timeStyle: "short" });
  function localTimes() {
    for (const e of document.querySelectorAll("time[data-ms]")) {
      const at = new Date(Number(e.dataset.ms));
      if (Number.isNaN(at.getTime())) continue;
      e.setAttribute("datetime", at.toISOString());
      e.textContent = `${e.textContent} (${moments.format(at)})`;
    }
  }

  document.addEventListener("DOMContentLoaded", () => { localNumbers(); localTimes(); wireForms(); wireNumberBoxes(); reflowTables(); });
  return { t, api, flash, errorOf, element, pageData, bodyOf, markInvalid, number, area, unitArea, productOf, shown, rate, amount, nutrientRate, nutrientRateUnit, passNumber, readNumber, parseNumber, refusal, uniqueId };
})();
