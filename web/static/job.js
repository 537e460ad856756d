// The job pages: the live map, the cab page, and the as-applied report. All three follow
// the job through its server-sent event stream.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const cab = document.querySelector(".cab");
  const data = cab ? { id: Number(cab.dataset.job) } : wg.pageData();
  // The live map's and the report's rates, fetched once in few bytes (a RateRaster).
  const ratesLoaded = cab ? Promise.resolve(false)
    : wg.api("GET", `/api/v1/jobs/${data.id}/rates`).then((r) => { if (r.ok) data.rates = wgMap.rates(r.data); return r.ok; });
  const text = (id, value) => { const e = document.getElementById(id); if (e) e.textContent = value; };
  // The job's phase as the feed last showed it; the cab keys follow it (see `arrange`).
  let confirmed = null;
  let arrange = () => {};
  // The server's clock against this page's steady one (`performance.now()`): each state
  // is stamped `at_ms` as the server sends it and read a little later, so the largest
  // `at_ms - now` seen is the closest to the truth (short of it by the fastest delivery).
  let serverMinusPage = null;
  const heard = (atMs) => {
    const offset = atMs - performance.now();
    if (serverMinusPage === null || offset > serverMinusPage) serverMinusPage = offset;
  };
  const serverNow = () => (serverMinusPage === null ? null : performance.now() + serverMinusPage);

  // The bridge's link in words. A protocol-2 bridge runs the job itself: out of reach,
  // it meters on and only this view is behind. A protocol-1 bridge's controller holds
  // the last rate it was sent.
  function bridgeWords(b) {
    if (b.online) return wg.t("job-bridge-online");
    const now = serverNow();
    const since = b.last_seen_ms && now ? Math.max(0, Math.round((now - b.last_seen_ms) / 1000)) : null;
    const duration = since === null ? null : since < 120 ? `${since} s` : `${Math.round(since / 60)} min`;
    if (b.protocol === 2) return duration === null ? wg.t("job-bridge-out-own") : wg.t("job-bridge-out-own-for", { duration });
    if (b.protocol === 1) return duration === null ? wg.t("job-bridge-out-held") : wg.t("job-bridge-out-held-for", { duration });
    return b.connected ? wg.t("job-bridge-silent") : wg.t("job-bridge-offline");
  }

  function interpolate(points, s) {
    if (!points || !points.length) return null;
    let prev = [0, 0];
    for (const p of points) {
      if (s <= p[0]) return prev[1] + (p[1] - prev[1]) * (s - prev[0]) / (p[0] - prev[0] || 1);
      prev = p;
    }
    // Past the last pole the error grows in proportion to distance.
    return prev[1] * s / (prev[0] || 1);
  }

  // The along-row uncertainty now: after a mark, the job's own (it grows from the mark);
  // before, the calibration's error at this distance.
  function uncertainty(state) {
    return state.anchors > 0 ? state.uncertainty_m : interpolate(data.band, state.distance_m);
  }

  // The slip learned at the implement's place, when the job's profile knows it: the core
  // then has its coefficient from there (`coefficient` is the one in force at this place).
  function learnedHere(state) {
    const p = state.slip_profile;
    if (!p || p.pass !== state.pass || (state.phase !== "applying" && state.phase !== "paused")) return false;
    const row = p.row_length_m;
    const at = state.direction === "forward" ? state.distance_m : row - state.distance_m;
    const bin = Math.min(Math.floor(Math.max(0, at) / p.bin_m), p.slip.length - 1);
    return p.slip[bin] !== null && p.slip[bin] !== undefined;
  }

  // The coefficient in force now, in words: labelled as the slip learned at this place
  // when the profile gave it.
  function coefficientWords(state) {
    const u = `${wg.number(state.coefficient * 100, 2)} %`;
    if (learnedHere(state)) return wg.t("job-coefficient-learned", { coefficient: u, passes: wgMap.passesWords(state.slip_profile.passes) });
    return wg.t("job-coefficient-now", { coefficient: u });
  }

  // A stay's extent along its pass as truly as the anchors allow: placed after the fact
  // where a pass met its next anchor, else where the job had it live.
  const placed = (s) => [s.placed_from_m ?? s.from_m, s.placed_to_m ?? s.to_m];

  function showState(state) {
    // `cell` is also the page's data-cell, which stays in English; the line shows it in words.
    const outside = !state.m && state.phase === "applying";
    const cell = state.m ? `(${state.m}, ${state.n})` : outside ? "outside the field" : "–";
    text("cell", outside ? wg.t("job-cell-outside") : cell);
    // Rates and amounts in the user's units (the flow is the implement's, metric).
    const u = wg.shown(state.unit);
    text("rate", state.applying ? wg.rate(state.rate, state.unit) : wg.t("job-not-applying"));
    text("phase", {
      waiting: wg.t("job-phase-waiting"), applying: wg.t("job-phase-applying"), paused: wg.t("job-phase-paused"),
      turning: wg.t("job-phase-turning"), finished: wg.t("job-phase-finished"),
    }[state.phase] || state.phase);
    const way = { forward: wg.t("job-direction-forward"), reverse: wg.t("job-direction-reverse") }[state.direction] || state.direction;
    text("pass", wg.t("job-pass-direction", { pass: String(wg.passNumber(state.pass)), direction: way }));
    text("distance", `${wg.number(state.distance_m)} m`);
    text("raw", `${wg.number(state.raw_distance_m)} m`);
    text("speed", `${wg.number(state.speed_m_s, 2)} m/s`);
    text("flow", `${wg.number(state.flow_kg_min, 2)} kg/min`);
    text("worked", wg.t("job-worked", { area: wg.area(state.area_ha, state.unit, 3), amount: wg.number(u.amount(state.amount_kg)), product: u.product }));
    text("bridge", bridgeWords(state.bridge));
    document.body.dataset.bridge = state.bridge.online ? "online" : "out-of-reach";
    const band = uncertainty(state);
    text("band", band === null ? wg.t("job-no-calibration") : `± ${wg.number(band, 2)} m`);
    if (state.sections?.length) {
      text("sections", state.sections.map((s, i) => `${i + 1}: ${s.applying ? wg.number(u.rate(s.rate)) : wg.t("job-section-off")}`).join(" · "));
    }
    if (data.grid?.marks_m?.length) text("anchors", wg.t("job-anchors-this-pass", { count: String(state.anchors) }));
    // The job page's alone: the cab page has no such line, nor the map's script.
    if (document.getElementById("coefficient")) text("coefficient", coefficientWords(state));
    text("measured", state.measured_rate === undefined ? (state.measured_kg === undefined ? wg.t("job-measured-none") : "–")
      : wg.t("job-measured", { rate: wg.number(u.rate(state.measured_rate)), unit: u.unit, amount: wg.number(u.amount(state.measured_kg)), product: u.product }));
    // The cab's status line: the measured rate, only for a job with a meter and a catch
    // test, so a cab without one keeps its layout.
    const cabMeasured = document.getElementById("cab-measured");
    if (cabMeasured) {
      cabMeasured.hidden = state.measured_kg === undefined;
      cabMeasured.textContent = " · " + (state.measured_rate === undefined ? wg.t("job-cab-meter-none") : wg.t("job-cab-measured", { rate: wg.number(u.rate(state.measured_rate)) }));
    }
    // A stopped meter is the one warning that means no product is going out now: it is
    // said loudly, first, in words a driver acts on.
    const stopped = state.warnings.find((w) => w.code === "off_rate" && w.active && w.latest?.cause === "meter_stopped");
    document.body.dataset.meter = stopped ? "stopped" : "";
    const list = document.getElementById("warnings");
    if (list) {
      const alarm = stopped ? [wg.element("li", {
        class: "alarm", id: "meter-alarm", role: "alert",
        text: wg.t("job-meter-stopped", { pass: String(wg.passNumber(stopped.latest.pass)), from: wg.number(stopped.latest.from_m) }),
      })] : [];
      // What holds now first: it is what the driver can still act on.
      const ordered = [...state.warnings].sort((a, b) => Number(b.active) - Number(a.active));
      list.replaceChildren(...alarm, ...ordered.map((w) => wg.element("li", {
        class: w.active ? "active" : "", "data-code": w.code, text: wgWarnings.words(w, state.unit),
      })));
    }
    document.body.dataset.pass = String(state.pass);
    document.body.dataset.cell = cell;
    confirmed = state.state === "finished" ? "finished" : state.phase;
    arrange();
  }

  // The live map: the grid by rate, the cells worked and the implement with its swath and
  // uncertainty band over them. It fits the field to its panel; + and − zoom, and while
  // "follow" is on a zoomed view keeps the implement in its middle. The grid is drawn
  // again only when the view changes (a recentre waits until the implement nears the
  // edge), so a big field costs one drawing, not one a second.
  const mapCanvas = document.getElementById("live-map");
  let drawLive = () => {};
  let lastState = null; // the feed's last state
  const direction = (pass) => (pass % 2 === 0) === (data.start_direction === "forward") ? "forward" : "reverse";
  // The map waits for the rates; a state the feed brought meanwhile is drawn then.
  if (mapCanvas) ratesLoaded.then((ok) => {
    if (!ok) return;
    wgMap.fit(mapCanvas, data.grid);
    const layer = () => Object.assign(document.createElement("canvas"), { width: mapCanvas.width, height: mapCanvas.height });
    const base = layer();
    const worked = layer();
    let v = null;
    let zoom = 1;
    let center = null;
    // What was worked: the record cell by cell (a CellRecord) up to the pass running, and
    // that pass's own stays exactly over it, so the implement's progress shows within a
    // cell. A big job's record is fetched once a pass, its pass's stays as they grow.
    let record = null;
    let figures = null; // the record's figures, as drawn
    let recordFor = null; // the pass the record stops before ("all" when finished)
    let stays = [];
    let staysCount = -1;
    let fetching = false;
    let fetchingRecord = false;
    let last = null; // the last state drawn
    const follow = document.getElementById("follow");
    const applied = () => wgMap.appliedAt(data.grid, figures, stays, data.unit);
    wgMap.legend(document.getElementById("legend"), data.rates, data.unit, true);
    const bearing = document.getElementById("bearing");
    if (bearing && data.origin) bearing.textContent = wg.t("job-bearing", { bearing: wg.number(data.origin.bearing_deg) });
    wgMap.fitWindow(mapCanvas, mapCanvas.closest("figure").querySelector("figcaption"));

    const drawWorked = () => {
      const ctx = worked.getContext("2d");
      ctx.clearRect(0, 0, worked.width, worked.height);
      const held = wgMap.hatch(worked);
      const lines = wgMap.worked(worked);
      // "prescribed": the grid's colours show between the worked stretches' lines;
      // "commanded" and "measured": each stretch in the colour of that rate, on the same scale.
      const colouring = document.getElementById("colouring")?.value || "prescribed";
      const { min, max } = data.rates;
      figures = record ? wgMap.drawRecord(worked, v, record, colouring, data.rates) : null;
      for (const s of stays) {
        const part = wgMap.sectionPart(data.sections, s.section);
        const [from, to] = placed(s);
        const shape = wgMap.swath(v, s.pass, direction(s.pass), from, to, data.working_width_m, part);
        const rate = colouring === "measured" ? s.measured_rate : colouring === "commanded" ? s.rate : undefined;
        const fill = rate === undefined ? lines : wgMap.colour((rate - min) / (max - min || 1));
        wgMap.fillShape(worked, v, shape, s.commanded === false ? held : fill);
      }
      mapCanvas.dataset.colouring = colouring;
      mapCanvas.dataset.worked = String((record ? record.stays : 0) + stays.length);
    };
    const redrawBase = () => {
      v = wgMap.drawGrid(base, data.grid, data.rates, zoom, center, data.origin);
      mapCanvas.dataset.zoom = String(zoom);
      mapCanvas.dataset.numbered = base.dataset.numbered;
      drawWorked();
    };
    document.getElementById("colouring")?.addEventListener("change", () => { drawWorked(); paint(); });
    const fetchStays = async (pass) => {
      fetching = true;
      const result = await wg.api("GET", `/api/v1/jobs/${data.id}/as-applied?pass=${pass}`);
      fetching = false;
      if (!result.ok) return;
      stays = result.data;
      drawWorked();
      paint();
    };
    const fetchRecord = async (before) => {
      fetchingRecord = true;
      const result = await wg.api("GET", `/api/v1/jobs/${data.id}/as-applied/cells${before === "all" ? "" : `?before_pass=${before}`}`);
      fetchingRecord = false;
      if (!result.ok) return;
      record = result.data;
      recordFor = before;
      if (before === "all") stays = [];
      drawWorked();
      paint();
    };
    // Where the implement is, in field metres: on its pass while one runs, and at the
    // head of the next one (where it turns, or waits to start) between passes.
    const implementAt = (state) => {
      if (state.state === "finished" || state.phase === "finished") return null;
      const s = state.phase === "applying" || state.phase === "paused" ? state.distance_m : 0;
      const y = state.direction === "forward" ? s : v.rows - s;
      const x = data.working_width_m * (state.pass + 0.5);
      return { x, y: y + x * v.tan };
    };
    // The slip band beside the field and its legend, from the view's `slip_profile`; none
    // until a pass has measured a segment between two anchors.
    const slipLegend = document.getElementById("slip-legend");
    let slipShown;
    const showSlip = (profile) => {
      const drawn = wgMap.slipBand(mapCanvas, v, profile);
      mapCanvas.dataset.slipBins = String(drawn.bins);
      mapCanvas.dataset.slipProbe = drawn.probe ? drawn.probe.join(",") : "";
      const key = JSON.stringify(profile ?? null);
      if (key !== slipShown) { slipShown = key; wgMap.slipLegend(slipLegend, profile); }
    };
    const paint = () => {
      const ctx = mapCanvas.getContext("2d");
      ctx.clearRect(0, 0, mapCanvas.width, mapCanvas.height);
      ctx.drawImage(base, 0, 0);
      ctx.drawImage(worked, 0, 0);
      const state = last;
      showSlip(state?.slip_profile);
      if (!state) return;
      if (state.m) wgMap.fillShape(mapCanvas, v, wgMap.cellCorners(v, state.m, state.n), null, wgMap.IMPLEMENT);
      if (state.phase === "applying" || state.phase === "paused") {
        const s = state.distance_m;
        const band = uncertainty(state) || 0;
        const d = data.working_width_m;
        wgMap.fillShape(mapCanvas, v, wgMap.swath(v, state.pass, state.direction, Math.max(0, s - band), s + band, d), "rgba(232,89,12,.3)");
        // The implement at least 10 pixels long, outlined, whatever the zoom.
        const half = Math.max(0.5, 5 / v.scale);
        wgMap.fillShape(mapCanvas, v, wgMap.swath(v, state.pass, state.direction, Math.max(0, s - half), s + half, d), wgMap.IMPLEMENT, "#000", 2);
        // Each section metering or shut, with its own outline.
        (state.sections || []).forEach((section, i) => {
          const part = wgMap.sectionPart(data.sections, i);
          const shape = wgMap.swath(v, state.pass, state.direction, Math.max(0, s - half), s + half, d, part);
          wgMap.fillShape(mapCanvas, v, shape, section.applying ? wgMap.IMPLEMENT : "#adb5bd", "#000", 1);
        });
        mapCanvas.dataset.sections = (state.sections || []).map((x) => (x.applying ? "on" : "off")).join(" ");
      }
      // A marker of the same size at every zoom, so the implement is found on a whole
      // field of a thousand passes too: hollow between passes.
      const at = implementAt(state);
      mapCanvas.dataset.implement = at ? v.px(at.x, at.y).map(Math.round).join(",") : "";
      if (at) wgMap.marker(mapCanvas, v, at, state.direction, state.phase === "applying" || state.phase === "paused");
    };
    drawLive = (state) => {
      last = state;
      const finished = state.state === "finished";
      const before = finished ? "all" : state.pass;
      if (before !== recordFor && !fetchingRecord) fetchRecord(before);
      // A mark rescales the record of its segment without adding a stay: fetch it again.
      const version = `${state.stays}/${state.pass}/${state.anchors}`;
      if (!finished && version !== staysCount && !fetching) { staysCount = version; fetchStays(state.pass); }
      const at = implementAt(state);
      if (zoom > 1 && follow && follow.checked && at) {
        const [a, b] = v.px(at.x, at.y);
        const margin = 0.25;
        if (a < mapCanvas.width * margin || a > mapCanvas.width * (1 - margin) || b < mapCanvas.height * margin || b > mapCanvas.height * (1 - margin)) {
          center = at;
          redrawBase();
        }
      }
      paint();
      mapCanvas.dataset.cell = state.m ? `${state.m},${state.n}` : "";
    };
    const zoomTo = (factor) => {
      zoom = Math.min(64, Math.max(1, zoom * factor));
      if (zoom === 1) center = null;
      else center = (last && implementAt(last) && follow && follow.checked) ? implementAt(last) : (center || v.center);
      redrawBase();
      paint();
    };
    document.getElementById("zoom-in")?.addEventListener("click", () => zoomTo(2));
    document.getElementById("zoom-out")?.addEventListener("click", () => zoomTo(0.5));
    document.getElementById("zoom-fit")?.addEventListener("click", () => zoomTo(0));
    // To the implement, close enough to see its pass, whatever it is doing.
    document.getElementById("zoom-implement")?.addEventListener("click", () => {
      const at = last && implementAt(last);
      if (!at) return;
      // Its swath at least 16 pixels wide.
      zoom = Math.min(64, Math.max(zoom, 2, 16 / (v.scale / v.zoom * data.working_width_m)));
      center = at;
      redrawBase();
      paint();
    });
    follow?.addEventListener("change", () => { if (follow.checked && last) drawLive(last); });
    wgMap.tooltip(mapCanvas, document.getElementById("map-tip"), () => ({ view: v, rates: data.rates, unit: data.unit, applied: applied() }));
    redrawBase();
    paint();
    if (lastState) drawLive(lastState);
  });

  const reportCanvas = document.getElementById("report-map");
  const STAYS_LISTED = 200;
  if (reportCanvas) {
    (async () => {
      if (!await ratesLoaded) return;
      wgMap.fit(reportCanvas, data.grid);
      const plain = document.createElement("canvas");
      Object.assign(plain, { width: reportCanvas.width, height: reportCanvas.height });
      const v = wgMap.drawGrid(plain, data.grid, data.rates, 1, null, data.origin);
      wgMap.legend(document.getElementById("legend"), data.rates, data.unit);
      const [cells, job] = await Promise.all([wg.api("GET", `/api/v1/jobs/${data.id}/as-applied/cells`), wg.api("GET", `/api/v1/jobs/${data.id}`)]);
      if (!cells.ok || !job.ok) return;
      // The map: each worked cell in the colour of the rate it got, the held ones hatched.
      const drawn = document.createElement("canvas");
      Object.assign(drawn, { width: reportCanvas.width, height: reportCanvas.height });
      drawn.getContext("2d").drawImage(plain, 0, 0);
      const figures = wgMap.drawRecord(drawn, v, cells.data, "commanded", data.rates);
      // The stays a pass at a time (a big job has a million): the chosen pass's listed
      // and outlined on the map.
      const { min, max } = data.rates;
      const body = document.querySelector("#stays tbody");
      const choice = document.getElementById("stays-pass");
      const more = document.getElementById("stays-more");
      for (let p = 0; p <= job.data.pass; p++) choice.append(wg.element("option", { value: String(p), text: String(wg.passNumber(p)) }));
      const showPass = async () => {
        const pass = Number(choice.value);
        const result = await wg.api("GET", `/api/v1/jobs/${data.id}/as-applied?pass=${pass}`);
        if (!result.ok) return;
        const ctx = reportCanvas.getContext("2d");
        ctx.clearRect(0, 0, reportCanvas.width, reportCanvas.height);
        ctx.drawImage(drawn, 0, 0);
        const u = wg.shown(data.unit);
        const row = (s) => {
          const [from, to] = placed(s);
          return wg.element("tr", { class: s.commanded === false ? "off" : "" }, ...[wg.passNumber(s.pass), s.m, s.n, wg.number(s.from_m), wg.number(s.to_m), s.placed_from_m === undefined ? "–" : `${wg.number(from)}–${wg.number(to)}`, wg.number(s.area_ha, 4), wg.number(u.rate(s.rate)), wg.number(u.amount(s.amount_kg), 2), s.measured_kg === undefined ? "–" : wg.number(u.amount(s.measured_kg), 2), s.measured_rate === undefined ? "–" : wg.number(u.rate(s.measured_rate)), s.section === undefined ? "–" : s.section + 1, s.commanded === false ? wg.t("job-stay-held") : wg.t("job-stay-commanded"), s.nutrients ? wg.number(wg.nutrientRate(s.nutrients.n_kg_ha)) : "–"]
            .map((x) => wg.element("td", { text: String(x) })));
        };
        for (const s of result.data) {
          const [from, to] = placed(s);
          const shape = wgMap.swath(v, s.pass, direction(s.pass), from, to, data.working_width_m, wgMap.sectionPart(data.sections, s.section));
          wgMap.fillShape(reportCanvas, v, shape, wgMap.colour((s.rate - min) / (max - min || 1)), "rgba(0,0,0,.5)");
        }
        // The map outlines the whole pass; the table lists its first STAYS_LISTED stays
        // and the rest on request: a long row of a big field has a thousand, whose table
        // was most of the report's time in the browser (docs/benchmarks.md).
        body.replaceChildren(...result.data.slice(0, STAYS_LISTED).map(row));
        more.hidden = result.data.length <= STAYS_LISTED;
        more.textContent = wg.t("job-stays-more", { count: String(result.data.length - STAYS_LISTED) });
        more.onclick = () => { body.append(...result.data.slice(STAYS_LISTED).map(row)); more.hidden = true; };
        document.getElementById("stays-count").textContent = wg.t("job-stays-count", { count: String(result.data.length), pass: String(wg.passNumber(pass)), record: String(cells.data.stays) });
        reportCanvas.dataset.pass = String(pass);
        reportCanvas.dataset.cells = plain.dataset.cells;
      };
      choice.addEventListener("change", showPass);
      await showPass();
      wgMap.tooltip(reportCanvas, document.getElementById("map-tip"), () => ({ view: v, rates: data.rates, unit: data.unit, applied: wgMap.appliedAt(data.grid, figures, null, data.unit) }));
    })();
    wireRecompute();
    return;
  }

  // Recompute asks first: the record as it is and as it would be, side by side, and
  // nothing replaced until "Replace the record" is pressed for those same figures.
  function wireRecompute() {
    const form = document.getElementById("recompute");
    if (!form) return;
    const box = document.getElementById("recompute-preview");
    const replace = document.getElementById("recompute-replace");
    let asked = null;
    const hide = () => { box.hidden = true; asked = null; };
    form.addEventListener("input", hide);
    document.getElementById("recompute-keep").addEventListener("click", hide);
    const u = (side) => `${wg.number(side.coefficient * 100, 2)} %`;
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      const body = wg.bodyOf(form);
      if (!body) return;
      const result = await wg.api("POST", `/api/v1/jobs/${data.id}/recompute/preview`, body);
      if (!result.ok) {
        const e = wg.errorOf(result);
        const marked = wg.markInvalid(form, e.details);
        wg.flash("error", marked.length ? wg.t("job-recompute-marked") : e.message, marked);
        return;
      }
      const p = result.data;
      const row = (name, side) => wg.element("tr", {}, ...[name, u(side), side.cells_worked, side.cells_off, side.cells_missed,
        wg.amount(side.applied, data.unit), wg.amount(side.prescribed_worked, data.unit)].map((x) => wg.element("td", { text: String(x) })));
      box.querySelector("tbody").replaceChildren(row(wg.t("job-recompute-current"), p.current), row(wg.t("job-recompute-recomputed"), p.recomputed));
      document.getElementById("recompute-words").textContent = p.cells_changed === 0
        ? wg.t("job-recompute-same", { coefficient: u(p.recomputed) })
        : wg.t("job-recompute-changed", { coefficient: u(p.recomputed), was: u(p.current), count: p.cells_changed, cells: String(p.cells_changed) });
      asked = body;
      box.hidden = false;
      box.scrollIntoView({ block: "nearest" });
    });
    replace.addEventListener("click", async () => {
      if (!asked) return;
      replace.disabled = true;
      const result = await wg.api("POST", `/api/v1/jobs/${data.id}/recompute`, asked);
      replace.disabled = false;
      if (!result.ok) { wg.refusal(replace, wg.errorOf(result).message); return; }
      location.href = `/jobs/${data.id}/report`;
    });
  }

  // The feed, judged by this browser's own clock (the server's `at_ms` comes from a
  // clock that may differ): the server sends the state at least once a second, so more
  // than two seconds without an event means the link or the server is gone, and the page
  // must stop looking live. The banner says which, loudly, and the figures are struck.
  const STALE_MS = 2000;
  // How long one request may go unanswered before it counts as lost.
  const ATTEMPT_MS = 5000;
  const banner = document.getElementById("feed");
  const figures = document.querySelector(".cab, .live");
  let lastEvent = null; // performance.now() of the last event
  let broken = false; // the feed was lost and has not delivered since
  let unreachable = false; // the last try to reach the server got no answer at all
  let over = null; // "finished" or "signed-out": the feed is closed for good
  let wakeLock = null; // the cab page's screen wake lock, while held
  let source = null;
  let sourceOpened = performance.now();
  let reconnects = 0;
  let shownKind = null;

  function open() {
    source = new EventSource(`/api/v1/jobs/${data.id}/live`);
    sourceOpened = performance.now();
    source.addEventListener("state", (event) => {
      const state = JSON.parse(event.data);
      heard(state.at_ms);
      lastEvent = performance.now();
      broken = false;
      unreachable = false;
      reconnects = 0;
      lastState = state;
      showState(state);
      drawLive(state);
      // A finished job changes no more; the stream has ended and must not be reopened.
      if (state.state === "finished") end("finished");
      showFeed();
    });
    // The server ends the feed this way when the session that opened it no longer holds.
    source.addEventListener("ended", (event) => {
      if (JSON.parse(event.data).reason === "unauthorized") end("signed-out");
      else lost();
    });
    // EventSource retries by itself after a dropped stream but gives up for good on an
    // HTTP error (a 401 once signed out, a 503), and waits three seconds either way. The
    // page takes over instead.
    source.addEventListener("error", lost);
  }

  function lost() {
    if (over) return;
    source.close();
    broken = true;
    showFeed();
    // The first try is at once: the server also ends every feed after ten minutes.
    later(reconnect, reconnects ? backoff(reconnects) : 0);
    reconnects++;
  }

  // Before reopening the feed, ask whether the server is there and still knows this
  // session, so a signed-out page says so rather than retrying without end.
  async function reconnect() {
    if (over) return;
    let result;
    try {
      result = await wg.api("GET", `/api/v1/jobs/${data.id}`, undefined, undefined, AbortSignal.timeout(ATTEMPT_MS));
    } catch {
      unreachable = true;
      showFeed();
      later(reconnect, backoff(reconnects));
      reconnects++;
      return;
    }
    unreachable = false;
    if (result.status === 401) end("signed-out");
    else open();
  }

  // The feed's next reconnect, which a returning network brings forward.
  let reconnectTimer = null;
  function later(what, ms) {
    clearTimeout(reconnectTimer);
    reconnectTimer = setTimeout(() => { reconnectTimer = null; what(); }, ms);
  }

  function end(why) {
    over = why;
    if (source) source.close();
    if (wakeLock) wakeLock.release();
    showFeed();
  }

  // A link that drops without a word (out of the Wi-Fi's reach) leaves the stream open
  // and silent for minutes before the browser notices. Twice the stale time without a
  // heartbeat is enough to give up on it and reconnect.
  function watch() {
    const quiet = performance.now() - Math.max(lastEvent ?? 0, sourceOpened);
    if (!over && source.readyState !== EventSource.CLOSED && quiet > 2 * STALE_MS) lost();
    showFeed();
  }

  // The banner's words change only with its kind, so a screen reader hears "no news"
  // once; the seconds count in a part it does not read.
  function showFeed() {
    const now = performance.now();
    const since = now - (lastEvent ?? 0);
    const seconds = since < 60000 ? `${Math.floor(since / 1000)} s` : `${Math.floor(since / 60000)} min`;
    let kind;
    if (over) kind = over;
    else if (unreachable) kind = "unreachable";
    else if (since > STALE_MS || (broken && lastEvent !== null)) kind = "stale";
    else if (lastEvent === null) kind = "connecting";
    else kind = "live";
    if (kind !== shownKind) {
      shownKind = kind;
      const count = wg.element("span", { class: "seconds", "aria-hidden": "true" });
      const next = encodeURIComponent(location.pathname + location.search);
      const words = {
        live: [wg.t("job-feed-live")],
        connecting: [wg.t("job-feed-connecting")],
        stale: [wg.t("job-feed-stale"), count, wg.t("job-feed-old")],
        unreachable: [wg.t("job-feed-unreachable"), count, wg.t("job-feed-old")],
        finished: [wg.t("job-feed-finished")],
        "signed-out": [wg.t("job-feed-signed-out"), wg.element("a", { href: `/login?next=${next}`, text: wg.t("job-feed-sign-in") }), wg.t("job-feed-to-follow")],
      }[kind];
      banner.dataset.kind = kind;
      banner.replaceChildren(wg.element("span", {}, ...words));
      if (figures) figures.classList.toggle("stale", kind !== "live" && kind !== "finished");
    }
    const count = banner.querySelector(".seconds");
    if (count) count.textContent = since < 1000 ? "" : wg.t("job-feed-for", { duration: seconds });
  }

  // Each key press gets an id chosen here and keeps it through every retry, so a press
  // whose answer was lost is applied once: the server answers a repeated id as it
  // answered the first. Only the first press in the queue is sent; the others wait
  // behind it, so the server applies keys in the order they were pressed, and a lost
  // `pass_end` cannot let a later key land on the wrong pass.
  //
  // A press carries the moment it was made, on the server's clock (this page's, moved by
  // the offset the feed measures): one that waited for the link counts where the
  // implement was when it was pressed, and the answer says how late it came. One that
  // waited more than two minutes is the driver's to keep or drop first.
  //
  // An answer only confirms its press; the display follows the feed alone. The answer's
  // `seq` counts bridge messages, not office keys, so it cannot be ordered against the
  // feed's states, and a state shown from it could overwrite a newer one.
  const presses = [];
  const pressLine = document.getElementById("press");
  const cancel = document.getElementById("press-cancel");
  const buttons = [...document.querySelectorAll("[data-key]")];
  const NAMES = {
    pass_start: wg.t("job-key-pass-start"), pass_end: wg.t("job-key-pass-end"), pause: wg.t("job-key-pause"),
    resume: wg.t("job-key-resume"), marker: wg.t("job-key-marker"),
  };
  const label = (key) => NAMES[key] || key;
  let outcome = null; // the last press's end: { kind, text }
  let wake = () => {};
  const CONFIRM_AFTER_MS = 120000;
  const ask = document.getElementById("press-ask");
  // Asks whether to keep a press that waited long; answers true to keep it.
  const keepOrDrop = (press) => new Promise((resolve) => {
    const minutes = Math.floor((performance.now() - press.pressedAt) / 60000);
    const seconds = Math.floor((performance.now() - press.pressedAt) / 1000) % 60;
    document.getElementById("press-question").textContent =
      wg.t("job-press-question", { key: label(press.key), minutes: String(minutes), seconds: String(seconds) });
    ask.hidden = false;
    const answer = (keep) => () => { ask.hidden = true; resolve(keep); };
    document.getElementById("press-keep").onclick = answer(true);
    document.getElementById("press-drop").onclick = answer(false);
    buzz([200, 100, 200]);
  });
  // What became of a confirmed press, in words.
  const confirmedWords = (press, view) => {
    const p = view.press;
    const key = label(press.key);
    if (p && p.outcome === "ignored") return { kind: "error", text: wg.t("job-press-ignored", { key, reason: String(p.reason) }) };
    // After Pass end the job is in the next pass already.
    const pass = wg.passNumber(view.pass);
    const where = press.key === "pass_end"
      ? wg.t("job-press-where-end", { done: String(pass - 1), next: String(pass) })
      : wg.t("job-press-where", { pass: String(pass) });
    if (!p || (p.late_s < 1 && p.late_m < 0.5)) return { kind: "ok", text: wg.t("job-press-confirmed", { key, where }) };
    return { kind: "ok", text: wg.t("job-press-confirmed-late", { key, where, seconds: wg.number(p.late_s, 0), metres: wg.number(p.late_m, 0) }) };
  };

  // The keys that fit the phase the job will be in once the presses still waiting are
  // applied: Pass start at the headland, Pass end during a pass; Pause or Resume; Marker
  // while a pass runs. Each key keeps its place and only its words change. For a second
  // after a press every key holds still, so a gloved double tap cannot press the key
  // that took the first one's place.
  const AFTER = { pass_start: "applying", pass_end: "turning", pause: "paused", resume: "applying" };
  const nextKey = document.getElementById("next-key");
  const holdKey = document.getElementById("hold-key");
  const HOLD_MS = 1000;
  let heldUntil = 0;
  arrange = () => {
    if (!nextKey) return;
    if (performance.now() < heldUntil) { for (const b of buttons) b.disabled = true; return; }
    const phase = presses.reduce((p, press) => AFTER[press.key] && p !== "finished" ? AFTER[press.key] : p, confirmed);
    const inPass = phase === "applying" || phase === "paused";
    const set = (button, key, enabled) => {
      button.dataset.key = key;
      button.textContent = label(key);
      button.disabled = !enabled;
    };
    set(nextKey, inPass ? "pass_end" : "pass_start", phase !== null && phase !== "finished");
    set(holdKey, phase === "paused" ? "resume" : "pause", inPass);
    buttons.find((b) => b.dataset.key === "marker").disabled = !inPass;
    nextKey.classList.toggle("ending", inPass);
    showPresses();
  };
  const buzz = (pattern) => { if (navigator.vibrate) navigator.vibrate(pattern); };

  // 0.5 s doubling to 4 s, or longer when the server asks for it (Retry-After).
  function backoff(tries, result) {
    const asked = Number(result && result.headers.get("Retry-After")) * 1000 || 0;
    return Math.max(asked, Math.min(4000, 500 * 2 ** (tries - 1)));
  }

  // A wait that a returning link cuts short.
  const nap = (ms) => new Promise((resolve) => {
    const timer = setTimeout(resolve, ms);
    wake = () => { clearTimeout(timer); resolve(); };
  });

  // Whether a failed answer may succeed if the same press is sent again: no answer at
  // all, a timeout, too many requests, or the server being busy or broken. Any other 4xx
  // is the server refusing this press, and sending it again would change nothing.
  const retriable = (result) => !result || result.status === 408 || result.status === 429 || result.status >= 500;

  async function send() {
    const press = presses[0];
    if (!press || press.sending) return;
    press.sending = true;
    showPresses();
    while (!press.cancelled) {
      if (!press.kept && ask && performance.now() - press.pressedAt > CONFIRM_AFTER_MS) {
        if (!(await keepOrDrop(press))) {
          const dropped = presses.length - 1;
          presses.length = 0;
          outcome = { kind: "error", text: dropped
            ? wg.t("job-press-dropped-more", { key: label(press.key), count: String(dropped) })
            : wg.t("job-press-dropped", { key: label(press.key) }) };
          break;
        }
        press.kept = true;
      }
      let result = null;
      const body = { key: press.key, id: press.id };
      if (serverMinusPage !== null) body.pressed_at_ms = Math.round(press.pressedAt + serverMinusPage);
      try {
        result = await wg.api("POST", `/api/v1/jobs/${data.id}/keys`, body, undefined, AbortSignal.timeout(ATTEMPT_MS));
      } catch {
        result = null;
      }
      if (press.cancelled) return;
      if (result && result.ok) {
        presses.shift();
        outcome = confirmedWords(press, result.data);
        buzz([30, 60, 30]);
        break;
      }
      if (!retriable(result)) {
        // The presses behind a refused one were pressed expecting it to count; sending
        // them now could apply them to the wrong pass, so they are dropped with it.
        const dropped = presses.length - 1;
        presses.length = 0;
        const e = wg.errorOf(result);
        outcome = { kind: "error", text: dropped
          ? wg.t("job-press-refused-more", { key: label(press.key), reason: e.message, count: String(dropped) })
          : wg.t("job-press-refused", { key: label(press.key), reason: e.message }) };
        buzz(400);
        if (result.status === 401) end("signed-out");
        break;
      }
      press.tries++;
      // A 503 says why (the server busy, or the bridge out of its reach).
      press.problem = !result ? wg.t("job-problem-unreachable")
        : result.status === 503 ? (wg.errorOf(result).message || wg.t("job-problem-busy"))
        : result.status === 429 ? wg.t("job-problem-busy") : wg.t("job-problem-status", { status: String(result.status) });
      showPresses();
      await nap(backoff(press.tries, result));
    }
    arrange();
    send(); // the next press, if one waits
  }

  function showPresses() {
    for (const b of buttons) {
      const mine = presses.filter((p) => p.key === b.dataset.key);
      if (!mine.length) delete b.dataset.press;
      else b.dataset.press = mine[0] === presses[0] ? "sending" : "queued";
    }
    if (!pressLine) return;
    cancel.hidden = presses.length === 0;
    const head = presses[0];
    if (!head) {
      pressLine.className = outcome ? outcome.kind : "";
      pressLine.textContent = outcome ? outcome.text : "";
      return;
    }
    const doing = head.tries ? wg.t("job-press-retrying", { problem: head.problem, attempt: String(head.tries + 1) }) : wg.t("job-press-sending");
    const waiting = presses.slice(1).map((p) => label(p.key));
    pressLine.className = head.tries ? "error" : "pending";
    pressLine.textContent = waiting.length
      ? wg.t("job-press-line-queued", { key: label(head.key), doing, queued: waiting.join(", ") })
      : wg.t("job-press-line", { key: label(head.key), doing });
  }

  for (const button of buttons) {
    button.addEventListener("click", () => {
      presses.push({ key: button.dataset.key, id: wg.uniqueId(), tries: 0, pressedAt: performance.now() });
      buzz(40);
      heldUntil = performance.now() + HOLD_MS;
      setTimeout(arrange, HOLD_MS + 10);
      showPresses();
      arrange();
      send();
    });
  }

  // Cancelling stops every waiting press, not only the first: the later ones were
  // pressed expecting it to count. A press that was sent may still have been applied.
  if (cancel) {
    cancel.addEventListener("click", () => {
      const head = presses[0];
      for (const p of presses) p.cancelled = true;
      presses.length = 0;
      outcome = { kind: "error", text: wg.t("job-press-cancelled", { key: label(head.key) }) };
      arrange();
    });
  }

  // The browser knows when it has lost its network: say so at once, and try again at
  // once when it is back rather than at the end of a backoff.
  addEventListener("offline", () => { unreachable = true; showFeed(); });
  addEventListener("online", () => {
    wake();
    if (reconnectTimer) later(reconnect, 0);
  });
  // Leaving the page would drop the presses still waiting, without a word.
  addEventListener("beforeunload", (event) => { if (presses.length) event.preventDefault(); });

  // The phone must not sleep mid-pass: hold a screen wake lock while the job runs, and
  // take it again when the page comes back to the front (the browser drops it then).
  const awake = document.getElementById("awake");
  async function keepAwake() {
    if (!awake || over === "finished" || document.visibilityState !== "visible") return;
    // Said so that a driver cannot miss it, with the way to https one link away.
    const sleeps = (why) => {
      awake.replaceChildren(wg.t("job-awake-sleeps", { why }),
        wg.element("a", { href: "/help/https", text: wg.t("job-awake-https") }), wg.t("job-awake-end"));
      awake.dataset.kind = "sleeps";
    };
    if (!("wakeLock" in navigator)) {
      sleeps(window.isSecureContext ? wg.t("job-awake-no-api") : wg.t("job-awake-http"));
      return;
    }
    try {
      wakeLock = await navigator.wakeLock.request("screen");
      awake.textContent = wg.t("job-awake-on");
      awake.dataset.kind = "on";
      wakeLock.addEventListener("release", () => { wakeLock = null; });
    } catch (e) {
      sleeps(wg.t("job-awake-refused", { reason: e.message }));
    }
  }
  if (awake) {
    document.addEventListener("visibilitychange", () => { if (!wakeLock) keepAwake(); });
    keepAwake();
  }

  open();
  setInterval(watch, 250);
  showFeed();
});
