// The pages' shared helpers: API calls with the session's CSRF token, messages, and
// forms that submit to the REST API (data-api="METHOD /path").
"use strict";

const wg = (() => {
  const csrf = () => document.querySelector('meta[name="csrf"]')?.content || "";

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
        const where = [d.line ? `line ${d.line}` : null, d.field].filter(Boolean).join(", ");
        list.append(element("li", { text: where ? `${where}: ${d.message}` : d.message }));
      }
      p.append(list);
    }
    box.append(p);
  }

  function errorOf(result) {
    const e = result.data && result.data.error;
    return e ? { message: e.message, details: e.details || [] } : { message: `The server answered ${result.status}.`, details: [] };
  }

  // Builds the JSON body of a form: dotted names nest (origin.lat, sensors.0.name),
  // data-type numbers parse (and "numbers", a list separated by spaces), empty optional
  // fields are left out.
  function formBody(form) {
    const body = {};
    for (const input of form.querySelectorAll("input[name], select[name]")) {
      if (input.type === "file" || input.disabled) continue;
      let value = input.value.trim();
      if (value === "") continue;
      const type = input.dataset.type;
      if (type === "number") value = Number(value);
      if (type === "integer") value = parseInt(value, 10);
      if (type === "numbers") value = value.split(/[\s;]+/).filter(Boolean).map(parseNumber);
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
    return body;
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

  // Each problem is shown under the control it is about, in the API's words without its
  // field path; the list at the top names the control by its label.
  function markInvalid(form, details) {
    for (const i of form.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
    for (const p of form.querySelectorAll(".field-error")) p.remove();
    return details.map((d) => {
      const control = controlOf(form, d.field);
      if (!control) return d;
      control.setAttribute("aria-invalid", "true");
      const id = uniqueId();
      const item = control.dataset.type === "numbers" && /\[(\d+)\](\.\w+)?$/.exec(d.field);
      const note = element("span", { class: "field-error", id, text: item ? `number ${Number(item[1]) + 1}: ${d.message}` : d.message });
      (control.closest("label") || control).after(note);
      control.setAttribute("aria-describedby", id);
      return { ...d, field: labelOf(control) };
    });
  }

  function wireForms() {
    for (const form of document.querySelectorAll("form[data-api]")) {
      form.addEventListener("submit", async (event) => {
        event.preventDefault();
        if (form.dataset.confirm && !confirm(form.dataset.confirm)) return;
        const [method, path] = form.dataset.api.split(" ");
        let body = formBody(form);
        if (form.dataset.transform) body = transforms[form.dataset.transform](body);
        const button = form.querySelector("button[type=submit]");
        if (button) button.disabled = true;
        const result = await api(method, path, body);
        if (button) button.disabled = false;
        if (!result.ok) {
          const e = errorOf(result);
          const marked = markInvalid(form, e.details);
          flash("error", marked.length ? "Not saved: correct what is marked." : e.message, marked);
          return;
        }
        if (form.hasAttribute("data-show-token")) {
          document.getElementById("token-value").textContent = result.data.token;
          document.getElementById("token").hidden = false;
          form.hidden = true;
          flash("ok", `Registered ${result.data.name}.`);
          return;
        }
        const then = form.dataset.then;
        if (then) location.href = then.replace("{id}", result.data && result.data.id);
        else flash("ok", "Saved.");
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

  // Numbers as the reader's locale writes them (26.12 or 26,12), with `digits` decimals.
  const formats = new Map();
  function number(v, digits = 1) {
    if (v === null || v === undefined || Number.isNaN(v)) return "–";
    if (!formats.has(digits)) formats.set(digits, new Intl.NumberFormat(undefined, { minimumFractionDigits: digits, maximumFractionDigits: digits }));
    return formats.get(digits).format(v);
  }

  // A number typed as a European keyboard gives it (26,12) or as an English one (26.12).
  const parseNumber = (text) => Number(String(text).trim().replace(/^(-?\d+),(\d+)$/, "$1.$2"));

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

  document.addEventListener("DOMContentLoaded", () => { localNumbers(); wireForms(); reflowTables(); });
  return { api, flash, errorOf, element, pageData, number, parseNumber, refusal, uniqueId };
})();
