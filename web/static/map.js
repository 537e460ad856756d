// Drawing a field's grid: the one place that turns the grid's description into pixels.
// A cell (m, n) is the parallelogram of method.md section 2: x in [(n-1)w, nw], between
// y = x tan(alpha) + (m-1) l1 and y = x tan(alpha) + m l1, with w = l2 cos(alpha).
"use strict";

const wgMap = (() => {
  // A colour ramp from pale yellow-green (low) to dark green-blue (high), readable in
  // grey for colour-blind users because its lightness falls steadily.
  const RAMP = [[255, 255, 204], [194, 230, 153], [120, 198, 121], [49, 163, 84], [0, 104, 55], [0, 69, 41]];
  // What is drawn over the rates: the worked area (thin blue lines, so the rates show
  // between them: a veil hid them, and a finished job was one blue-grey block) and the
  // implement.
  const WORKED_INK = "rgb(33,44,140)";
  const WORKED_KEY = `repeating-linear-gradient(-45deg, ${WORKED_INK} 0 2px, transparent 2px 6px)`;
  const IMPLEMENT = "#e8590c";
  // The reference marks along the rows.
  const MARK = "#7b2d8e";
  // The slip learned along the row, from pale to dark blue: another quantity than the
  // rates, so another hue, with the same steadily falling lightness.
  const SLIP_RAMP = [[239, 243, 255], [189, 215, 238], [107, 174, 214], [49, 130, 189], [8, 81, 156]];
  // A stretch of the row no pass has measured yet.
  const SLIP_UNKNOWN = "#d5dad8";

  // The ramp's colour at t in [0, 1], as [r, g, b].
  function rampRgb(ramp, t) {
    if (!(t >= 0)) t = 0;
    if (t > 1) t = 1;
    const x = t * (ramp.length - 1);
    const i = Math.min(Math.floor(x), ramp.length - 2);
    const f = x - i;
    return ramp[i].map((v, k) => Math.round(v + (ramp[i + 1][k] - v) * f));
  }
  function ramped(ramp, t) {
    const c = rampRgb(ramp, t);
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  }
  const colour = (t) => ramped(RAMP, t);
  const slipColour = (t) => ramped(SLIP_RAMP, t);

  // The field's extent in metres: x across, y along the rows, the start edge leaning.
  function extent(grid) {
    const alpha = (grid.lean_deg || 0) * Math.PI / 180;
    const w = grid.cell_width_m * Math.cos(alpha);
    const tan = Math.tan(alpha);
    const width = w * grid.cells_across;
    const rows = grid.cell_length_m * grid.cells_along;
    return { w, tan, width, rows, yMin: Math.min(0, width * tan), yMax: rows + Math.max(0, width * tan) };
  }

  // Sizes a canvas to the field's shape (within 1:2 and 3:2 of its width), so the field
  // fills its panel instead of a square with most of it empty. The canvas keeps its width
  // in pixels; CSS scales it to the panel.
  function fit(canvas, grid) {
    const e = extent(grid);
    const aspect = Math.min(1.5, Math.max(0.5, (e.yMax - e.yMin) / e.width));
    canvas.height = Math.round(canvas.width * aspect);
  }

  // The view of a grid on a canvas: scale and offsets, y pointing up. With no `zoom` the
  // whole field fits; `zoom` > 1 magnifies around `center` ({x, y} in metres).
  function view(canvas, grid, zoom = 1, center = null) {
    const e = extent(grid);
    const pad = 12;
    const fitScale = Math.min((canvas.width - 2 * pad) / e.width, (canvas.height - 2 * pad) / (e.yMax - e.yMin));
    const scale = fitScale * zoom;
    const c = center || { x: e.width / 2, y: (e.yMin + e.yMax) / 2 };
    const px = (x, y) => [canvas.width / 2 + (x - c.x) * scale, canvas.height / 2 - (y - c.y) * scale];
    const metres = (a, b) => ({ x: c.x + (a - canvas.width / 2) / scale, y: c.y - (b - canvas.height / 2) / scale });
    // `rows` is where a reverse pass starts: the field's row length when it gives one (the
    // row may end inside the last cell), as the job maps its passes, else the grid's.
    return { grid, w: e.w, tan: e.tan, scale, px, metres, rows: grid.row_length_m || e.rows, width: e.width, zoom, center: c, canvas };
  }

  // The cell under a canvas pixel, or null outside the field.
  function cellAt(v, a, b) {
    const { x, y } = v.metres(a, b);
    const n = Math.floor(x / v.w) + 1;
    const m = Math.floor((y - x * v.tan) / v.grid.cell_length_m) + 1;
    if (n < 1 || n > v.grid.cells_across || m < 1 || m > v.grid.cells_along) return null;
    return { m, n };
  }

  function cellCorners(v, m, n) {
    const l1 = v.grid.cell_length_m;
    const x0 = (n - 1) * v.w, x1 = n * v.w;
    const y0 = (m - 1) * l1, y1 = m * l1;
    return [[x0, x0 * v.tan + y0], [x1, x1 * v.tan + y0], [x1, x1 * v.tan + y1], [x0, x0 * v.tan + y1]];
  }

  function path(ctx, v, corners) {
    ctx.beginPath();
    corners.forEach(([x, y], i) => { const [a, b] = v.px(x, y); if (i) ctx.lineTo(a, b); else ctx.moveTo(a, b); });
    ctx.closePath();
  }

  // Draws every cell, coloured by rate when rates (row-major by m, then n) are given, with
  // its number "m,n" once cells are large enough to read it. `origin` (the field's place
  // on Earth) adds a north arrow and the rows' bearing.
  // `rates` is from `rates()` (or null for a field without a prescription). Cells under
  // 6 pixels are drawn as one image; larger ones, only those in view, each outlined.
  function drawGrid(canvas, grid, rates, zoom = 1, center = null, origin = null) {
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const v = view(canvas, grid, zoom, center);
    const cellPx = v.scale * Math.min(grid.cell_length_m, v.w);
    const thin = cellPx < 6;
    const numbered = cellPx >= 30;
    const spread = rates ? rates.max - rates.min || 1 : 1;
    if (thin) {
      if (rates) drawCells(ctx, v, rateImage(grid, rates));
      else fillShape(canvas, v, [[0, 0], [v.width, v.width * v.tan], [v.width, v.width * v.tan + v.grid.cell_length_m * grid.cells_along], [0, v.grid.cell_length_m * grid.cells_along]], "#eef5ec");
    } else {
      const { m0, m1, n0, n1 } = visibleCells(v);
      ctx.font = `${Math.min(14, Math.floor(cellPx / 3))}px system-ui, sans-serif`;
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      for (let m = m0; m <= m1; m++) {
        for (let n = n0; n <= n1; n++) {
          path(ctx, v, cellCorners(v, m, n));
          const t = rates ? (rates.at((m - 1) * grid.cells_across + (n - 1)) - rates.min) / spread : 0;
          ctx.fillStyle = rates ? colour(t) : "#eef5ec";
          ctx.fill();
          ctx.strokeStyle = "rgba(40,60,50,.45)"; ctx.lineWidth = 1; ctx.stroke();
          if (numbered) {
            const [a, b] = v.px((n - 0.5) * v.w, (n - 0.5) * v.w * v.tan + (m - 0.5) * grid.cell_length_m);
            ctx.fillStyle = t > 0.55 ? "#fff" : "#1c2321";
            ctx.fillText(`${m},${n}`, a, b);
          }
        }
      }
    }
    // Reference marks: dashed lines across the field, parallel to the start edge.
    const marks = grid.marks_m || [];
    ctx.save();
    ctx.setLineDash([7, 5]);
    ctx.strokeStyle = MARK;
    ctx.lineWidth = 2;
    ctx.fillStyle = MARK;
    ctx.textAlign = "left";
    ctx.textBaseline = "bottom";
    ctx.font = "bold 12px system-ui, sans-serif";
    for (const mark of marks) {
      const [a0, b0] = v.px(0, mark);
      const [a1, b1] = v.px(v.width, v.width * v.tan + mark);
      ctx.beginPath(); ctx.moveTo(a0, b0); ctx.lineTo(a1, b1); ctx.stroke();
      if (marks.length <= 40) {
        // The label on a pale halo, readable over any rate's colour.
        const label = `${wg.number(mark, 0)} m`;
        ctx.save();
        ctx.setLineDash([]);
        ctx.strokeStyle = "rgba(255,255,255,.9)";
        ctx.lineWidth = 3;
        ctx.strokeText(label, a0 + 3, b0 - 3);
        ctx.fillText(label, a0 + 3, b0 - 3);
        ctx.restore();
      }
    }
    ctx.restore();
    canvas.dataset.marks = String(marks.length);
    // The start edge, from O, and O itself.
    const [ox, oy] = v.px(0, 0);
    const [ex, ey] = v.px(v.width, v.width * v.tan);
    ctx.strokeStyle = "#b00"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(ex, ey); ctx.stroke();
    ctx.fillStyle = "#b00"; ctx.beginPath(); ctx.arc(ox, oy, 4, 0, 2 * Math.PI); ctx.fill();
    if (origin) north(ctx, canvas, origin.bearing_deg);
    canvas.dataset.cells = String(grid.cells_along * grid.cells_across);
    canvas.dataset.numbered = String(numbered);
    return v;
  }

  // A north arrow in the top right corner. The rows point up the canvas and bear
  // `bearing` degrees clockwise from north, so north is that far anticlockwise from up.
  function north(ctx, canvas, bearing) {
    const r = 14, cx = canvas.width - 30, cy = 34;
    const turn = -bearing * Math.PI / 180;
    ctx.save();
    ctx.fillStyle = "rgba(255,255,255,.85)";
    ctx.beginPath(); ctx.arc(cx, cy, r + 6, 0, 2 * Math.PI); ctx.fill();
    ctx.translate(cx, cy);
    ctx.rotate(turn);
    ctx.fillStyle = "#1c2321";
    ctx.beginPath(); ctx.moveTo(0, -r); ctx.lineTo(6, r * 0.6); ctx.lineTo(0, r * 0.25); ctx.lineTo(-6, r * 0.6); ctx.closePath(); ctx.fill();
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText(wg.t("map-north"), 0, -r - 3);
    ctx.restore();
  }

  // Every cell's rate, row-major by m, then n, as the server sends a field's rates for
  // drawing (a RateRaster, docs/api.md): the distinct rates once (`values`, lowest
  // first) and each cell's index into them, as runs or packed in base64. A million
  // cells are a typed array of a million indices, not a million numbers to parse.
  // Answers { values, index, min, max, at(cell offset) }.
  function rates(raster) {
    const values = raster.values;
    const cells = raster.cells_along * raster.cells_across;
    const Index = values.length <= 256 ? Uint8Array : values.length <= 65536 ? Uint16Array : Uint32Array;
    let index;
    if (raster.runs) {
      index = new Index(cells);
      let at = 0;
      for (const [count, i] of raster.runs) { index.fill(i, at, at + count); at += count; }
    } else {
      const packed = Uint8Array.from(atob(raster.index), (c) => c.charCodeAt(0));
      const bytes = raster.bytes;
      index = new Index(cells);
      for (let c = 0, o = 0; c < cells; c++, o += bytes) {
        let i = 0;
        for (let k = bytes - 1; k >= 0; k--) i = i * 256 + packed[o + k];
        index[c] = i;
      }
    }
    // A cell without a figure (not worked, in a record) has null, listed last.
    const known = values.filter((v) => v !== null);
    return { values, index, min: known[0], max: known[known.length - 1], at: (c) => values[index[c]] };
  }

  // The same from runs of equal rates ([[count, rate], ...]), as an upload's preview
  // answers them.
  function ratesFromRuns(runs, grid) {
    const values = [...new Set(runs.map(([, rate]) => rate))].sort((a, b) => a - b);
    const position = new Map(values.map((v, i) => [v, i]));
    return rates({ cells_along: grid.cells_along, cells_across: grid.cells_across, values, runs: runs.map(([count, rate]) => [count, position.get(rate)]) });
  }

  // The field's cells as one image, a pixel a cell coloured by rate: drawn through the
  // grid's affine map it is the whole rate map in one call, however many cells. Kept on
  // `r`, as its colours never change.
  function rateImage(grid, r) {
    if (!r.image) r.image = cellImage(grid, r, (v) => rampRgb(RAMP, (v - r.min) / (r.max - r.min || 1)));
    return r.image;
  }

  // The cells of `r` as an image, a pixel a cell, each in `paint(figure)` ([r, g, b], or
  // null for none); a cell without a figure is left clear.
  function cellImage(grid, r, paint) {
    const [across, along] = [grid.cells_across, grid.cells_along];
    const image = Object.assign(document.createElement("canvas"), { width: across, height: along });
    const ctx = image.getContext("2d");
    const pixels = ctx.createImageData(across, along);
    const palette = r.values.map((v) => (v === null ? null : paint(v)));
    const out = pixels.data;
    for (let c = 0; c < r.index.length; c++) {
      const rgb = palette[r.index[c]];
      if (!rgb) continue;
      out[4 * c] = rgb[0]; out[4 * c + 1] = rgb[1]; out[4 * c + 2] = rgb[2]; out[4 * c + 3] = 255;
    }
    ctx.putImageData(pixels, 0, 0);
    return image;
  }

  // Fills the cells an image (from `cellImage`) covers with `fill`, a colour or pattern,
  // on `canvas` through view `v`; with `fill` null, in the image's own colours.
  function fillCells(canvas, v, image, fill = null) {
    const layer = Object.assign(document.createElement("canvas"), { width: canvas.width, height: canvas.height });
    const ctx = layer.getContext("2d");
    drawCells(ctx, v, image);
    if (fill) {
      ctx.globalCompositeOperation = "source-in";
      ctx.fillStyle = fill;
      ctx.fillRect(0, 0, layer.width, layer.height);
    }
    canvas.getContext("2d").drawImage(layer, 0, 0);
  }

  const OPAQUE = [0, 0, 0];
  // The as-applied record cell by cell (a CellRecord, docs/api.md) over the rates: the
  // worked cells' lines, or their commanded or measured rate in the rates' colours
  // (`colouring`; `scale` the prescription's rates), and the held cells hatched.
  // Answers the record's figures as `rates()`.
  function drawRecord(canvas, v, record, colouring, scale) {
    const grid = v.grid;
    const area = rates(record.worked);
    const held = rates(record.held);
    // Every worked cell has a commanded rate, so its colour covers the lines: none drawn.
    if (colouring !== "commanded") fillCells(canvas, v, cellImage(grid, area, (x) => (x > 0 ? OPAQUE : null)), worked(canvas));
    const shown = colouring === "commanded" ? record.applied : colouring === "measured" ? record.measured : null;
    if (shown) {
      const spread = scale.max - scale.min || 1;
      fillCells(canvas, v, cellImage(grid, rates(shown), (x) => rampRgb(RAMP, (x - scale.min) / spread)));
    }
    if (held.max === 1) fillCells(canvas, v, cellImage(grid, held, (x) => (x === 1 ? OPAQUE : null)), hatch(canvas));
    return { worked: area, applied: rates(record.applied), measured: record.measured ? rates(record.measured) : null, held };
  }

  // Draws `image` (a pixel a cell, row m = 1 on top) over the cells through the view:
  // pixel (n - 1, m - 1) lands on cell (m, n), the lean included.
  function drawCells(ctx, v, image) {
    const s = v.scale, c = v.center, l1 = v.grid.cell_length_m;
    ctx.save();
    ctx.imageSmoothingEnabled = false;
    // x = n w, y = x tan + m l1 in metres; then to canvas pixels with y pointing up.
    // The image's row 0 (m = 1) lands at the start edge, the canvas's bottom.
    ctx.setTransform(v.w * s, -v.w * v.tan * s, 0, -l1 * s, v.canvas.width / 2 - c.x * s, v.canvas.height / 2 + c.y * s);
    ctx.drawImage(image, 0, 0);
    ctx.restore();
  }

  // The cells a view can show, as ranges of m and n (with a cell to spare), so a zoomed
  // view walks only those.
  function visibleCells(v) {
    const corners = [[0, 0], [v.canvas.width, 0], [0, v.canvas.height], [v.canvas.width, v.canvas.height]].map(([a, b]) => v.metres(a, b));
    const ns = corners.map(({ x }) => x / v.w);
    const ms = corners.map(({ x, y }) => (y - x * v.tan) / v.grid.cell_length_m);
    const clamp = (x, hi) => Math.max(1, Math.min(hi, x));
    return {
      m0: clamp(Math.floor(Math.min(...ms)), v.grid.cells_along), m1: clamp(Math.ceil(Math.max(...ms)) + 1, v.grid.cells_along),
      n0: clamp(Math.floor(Math.min(...ns)), v.grid.cells_across), n1: clamp(Math.ceil(Math.max(...ns)) + 1, v.grid.cells_across),
    };
  }

  // The rate ramp with its ends in the unit, and, on the job pages, what the worked area
  // and the implement look like.
  function legend(node, rates, unit, overlays = false) {
    if (!node) return;
    const { min, max } = rates;
    const stops = RAMP.map((c, i) => `rgb(${c}) ${(i / (RAMP.length - 1)) * 100}%`).join(",");
    node.replaceChildren();
    const ramp = document.createElement("span");
    ramp.className = "ramp";
    ramp.style.background = `linear-gradient(to right, ${stops})`;
    ramp.setAttribute("aria-hidden", "true");
    // The colours follow the rates as stored; the words are in the user's units.
    const u = wg.shown(unit);
    node.append(wg.t("map-legend-prescribed", { rate: wg.number(u.rate(min), 0), unit: u.unit }), ramp, `${wg.number(u.rate(max), 0)} ${u.unit}`);
    if (overlays) {
      const key = (fill, words) => {
        const swatch = wg.element("span", { class: "swatch" });
        swatch.style.background = fill; // through the CSSOM: the policy allows no inline style attribute
        return wg.element("span", { class: "key" }, swatch, words);
      };
      node.append(key(WORKED_KEY, wg.t("map-key-worked")), key(HELD_KEY, wg.t("map-key-held")), key(IMPLEMENT, wg.t("map-key-implement")));
    }
    node.setAttribute("aria-label", wg.t("map-legend-label", { min: String(u.rate(min)), max: String(u.rate(max)), unit: u.unit }));
  }

  // The implement's swath on pass `pass` between corrected distances `from` and `to`;
  // with `part` ([metres from the implement's left edge, width]) one section's of it.
  // Sections count left to right in the driving direction: from the low x forward, from
  // the high x in reverse.
  function swath(v, pass, direction, from, to, width, part) {
    let x0 = width * pass, x1 = width * (pass + 1);
    if (part) {
      const [left, w] = part;
      [x0, x1] = direction === "forward" ? [x0 + left, x0 + left + w] : [x1 - left - w, x1 - left];
    }
    const [a, b] = direction === "forward" ? [from, to] : [v.rows - to, v.rows - from];
    return [[x0, x0 * v.tan + a], [x1, x1 * v.tan + a], [x1, x1 * v.tan + b], [x0, x0 * v.tan + b]];
  }

  // Stays not commanded (the controller held another rate than the job's) are hatched in
  // amber over whatever lies below, so the rate under them still shows.
  const HELD_KEY = "repeating-linear-gradient(45deg, #e8590c 0 3px, transparent 3px 6px)";
  function hatch(canvas) {
    const tile = Object.assign(document.createElement("canvas"), { width: 8, height: 8 });
    const t = tile.getContext("2d");
    t.strokeStyle = "rgba(232,89,12,.9)";
    t.lineWidth = 2;
    t.beginPath();
    t.moveTo(0, 8); t.lineTo(8, 0);
    t.moveTo(-2, 2); t.lineTo(2, -2);
    t.moveTo(6, 10); t.lineTo(10, 6);
    t.stroke();
    return canvas.getContext("2d").createPattern(tile, "repeat");
  }

  // The worked area's lines, as a fill for `canvas`.
  function worked(canvas) {
    const tile = Object.assign(document.createElement("canvas"), { width: 6, height: 6 });
    const t = tile.getContext("2d");
    t.strokeStyle = WORKED_INK;
    t.lineWidth = 1.5;
    t.beginPath();
    t.moveTo(0, 0); t.lineTo(6, 6);
    t.moveTo(-3, 3); t.lineTo(3, 9);
    t.moveTo(3, -3); t.lineTo(9, 3);
    t.stroke();
    return canvas.getContext("2d").createPattern(tile, "repeat");
  }

  // Keeps a drawn field within the window, with `below` (its legend) under it, so the
  // whole field, its start edge and the legend are in view without scrolling; on a
  // screen too low for that (a phone) the drawing keeps its panel's width.
  function fitWindow(canvas, below) {
    const place = () => {
      const top = canvas.getBoundingClientRect().top + window.scrollY;
      const room = window.innerHeight - top - (below ? below.getBoundingClientRect().height : 0) - 24;
      canvas.style.maxWidth = room >= 240 ? `${Math.floor(room * canvas.width / canvas.height)}px` : "";
    };
    place();
    window.addEventListener("resize", place);
  }

  // The implement's marker at `at` (field metres): a disc 9 pixels across whatever the
  // zoom, with a tick the way it drives (up the rows forward), filled while it applies.
  function marker(canvas, v, at, direction, applying) {
    const ctx = canvas.getContext("2d");
    const [a, b] = v.px(at.x, at.y);
    const up = direction === "forward" ? -1 : 1;
    ctx.save();
    ctx.lineWidth = 3;
    ctx.strokeStyle = "#fff";
    ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(a, b + up * 16); ctx.stroke();
    ctx.beginPath(); ctx.arc(a, b, 9, 0, 2 * Math.PI);
    ctx.fillStyle = applying ? IMPLEMENT : "#fff";
    ctx.fill(); ctx.stroke();
    ctx.lineWidth = 2;
    ctx.strokeStyle = "#000";
    ctx.beginPath(); ctx.arc(a, b, 9, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(a, b + up * 9); ctx.lineTo(a, b + up * 16); ctx.stroke();
    ctx.restore();
  }

  function fillShape(canvas, v, corners, fill, stroke, lineWidth = 3) {
    const ctx = canvas.getContext("2d");
    path(ctx, v, corners);
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = lineWidth; ctx.stroke(); }
  }

  // What was applied in each cell, from the as-applied stays: "m,n" → { amount, area }.
  function appliedByCell(stays) {
    const cells = new Map();
    for (const s of stays) {
      const key = `${s.m},${s.n}`;
      const c = cells.get(key) || { amount: 0, area: 0 };
      c.amount += s.amount_kg;
      c.area += s.area_ha;
      cells.set(key, c);
    }
    return cells;
  }

  // What cell (m, n) got, { amount, area } or null where nothing was applied: from the
  // record's figures (as `drawRecord` answers them, or null) and `stays` drawn over them
  // exactly (a pass's, not in the figures). The amount is in the product of `unit`, the
  // rates' unit (lb for lb/ac), the area in hectares.
  function appliedAt(grid, figures, stays, unit) {
    const extra = appliedByCell(stays || []);
    const cellHa = grid.cell_length_m * extent(grid).w / 10000;
    const per = wg.unitArea(unit);
    return (m, n) => {
      const c = (m - 1) * grid.cells_across + (n - 1);
      let amount = 0, area = 0;
      const share = figures ? figures.worked.at(c) : null;
      if (share) { area = share * cellHa; amount = figures.applied.at(c) * area / per; }
      const more = extra.get(`${m},${n}`);
      if (more) { amount += more.amount; area += more.area; }
      return area > 0 ? { amount, area } : null;
    };
  }

  // A tooltip over a canvas: the cell under the pointer, its prescribed rate and, where
  // it is known, what it got. `shown()` answers what the canvas shows now:
  // { view, rates, unit, applied } (`applied` from `appliedAt`, or null).
  function tooltip(canvas, tip, shown) {
    const show = (event) => {
      const box = canvas.getBoundingClientRect();
      const a = (event.clientX - box.left) * canvas.width / box.width;
      const b = (event.clientY - box.top) * canvas.height / box.height;
      const { view: v, rates, unit, applied } = shown();
      const cell = v && cellAt(v, a, b);
      if (!cell) { tip.hidden = true; delete canvas.dataset.hover; return; }
      const rate = rates ? rates.at((cell.m - 1) * v.grid.cells_across + (cell.n - 1)) : null;
      const lines = [wg.t("map-tip-cell", { m: String(cell.m), n: String(cell.n) })];
      const u = wg.shown(unit);
      if (rate !== null && rate !== undefined) lines.push(wg.t("map-tip-prescribed", { rate: wg.number(u.rate(rate)), unit: u.unit }));
      if (applied) {
        const got = applied(cell.m, cell.n);
        lines.push(got ? wg.t("map-tip-applied", { rate: wg.number(u.rate(got.amount * wg.unitArea(unit) / got.area)), unit: u.unit, area: wg.area(got.area, unit, 3) }) : wg.t("map-tip-not-worked"));
      }
      tip.textContent = lines.join(" · ");
      tip.hidden = false;
      const x = event.clientX - box.left, y = event.clientY - box.top;
      tip.style.left = `${Math.max(0, Math.min(x + 12, box.width - tip.offsetWidth - 4))}px`;
      tip.style.top = `${Math.max(0, y - tip.offsetHeight - 10)}px`;
      canvas.dataset.hover = `${cell.m},${cell.n}`;
    };
    canvas.addEventListener("pointermove", show);
    canvas.addEventListener("pointerdown", show);
    canvas.addEventListener("pointerleave", () => { tip.hidden = true; });
  }

  // The passes a profile was learned from (ascending, counted from 0) in words as people
  // count them: "pass 4", "passes 1–6", "passes 1, 3, 4".
  function passesWords(indices) {
    const passes = indices.map(wg.passNumber);
    if (passes.length === 1) return wg.t("map-pass", { pass: String(passes[0]) });
    const running = passes.every((p, i) => i === 0 || p === passes[i - 1] + 1);
    return running
      ? wg.t("map-passes-run", { first: String(passes[0]), last: String(passes.at(-1)) })
      : wg.t("map-passes-list", { passes: passes.join(wg.t("map-passes-separator")) });
  }

  // The slip profile's known range: { min, max } of its bins' u, or null when it knows none.
  function slipRange(profile) {
    const known = (profile?.slip || []).filter((u) => u !== null && u !== undefined);
    return known.length ? { min: Math.min(...known), max: Math.max(...known) } : null;
  }

  // The slip the job has learned along the row (the job view's `slip_profile`), as a thin
  // band beside the field's start column (x < 0), each bin in its colour and an unknown
  // one grey. It lies along the rows' axis, parallel to the cells, so a bin sits level
  // with the cells it measured. Answers what it drew, for the legend and the tests:
  // { bins (known), probe ([a, b], the pixel in the middle of the first known bin) }.
  function slipBand(canvas, v, profile) {
    const range = slipRange(profile);
    if (!range) return { bins: 0, probe: null };
    const ctx = canvas.getContext("2d");
    const gap = 3 / v.scale, width = 8 / v.scale;
    const x0 = -gap - width, x1 = -gap;
    let probe = null, bins = 0;
    profile.slip.forEach((u, i) => {
      const lo = i * profile.bin_m, hi = Math.min((i + 1) * profile.bin_m, profile.row_length_m);
      if (!(hi > lo)) return;
      const known = u !== null && u !== undefined;
      const fill = known ? slipColour((u - range.min) / (range.max - range.min || 1)) : SLIP_UNKNOWN;
      fillShape(canvas, v, [[x0, x0 * v.tan + lo], [x1, x1 * v.tan + lo], [x1, x1 * v.tan + hi], [x0, x0 * v.tan + hi]], fill);
      if (known) {
        bins++;
        if (!probe) {
          const x = (x0 + x1) / 2;
          probe = v.px(x, x * v.tan + (lo + hi) / 2).map(Math.round);
        }
      }
    });
    ctx.strokeStyle = "rgba(40,60,50,.6)";
    ctx.lineWidth = 1;
    path(ctx, v, [[x0, x0 * v.tan], [x1, x1 * v.tan], [x1, x1 * v.tan + profile.row_length_m], [x0, x0 * v.tan + profile.row_length_m]]);
    ctx.stroke();
    return { bins, probe };
  }

  // The band's legend: the slip's ramp from its lowest to its highest percent, and the
  // grey of a stretch not measured; hidden without a profile.
  function slipLegend(node, profile) {
    if (!node) return;
    const range = slipRange(profile);
    node.hidden = !range;
    if (!range) { node.replaceChildren(); return; }
    const pct = (u) => `${wg.number(u * 100, 2)} %`;
    const stops = SLIP_RAMP.map((c, i) => `rgb(${c}) ${(i / (SLIP_RAMP.length - 1)) * 100}%`).join(",");
    const ramp = wg.element("span", { class: "ramp", "aria-hidden": "true" });
    ramp.style.background = `linear-gradient(to right, ${stops})`;
    const parts = [wg.t("map-slip-legend", { min: pct(range.min) }), ramp, pct(range.max)];
    if (profile.slip.some((u) => u === null || u === undefined)) {
      const swatch = wg.element("span", { class: "swatch" });
      swatch.style.background = SLIP_UNKNOWN;
      parts.push(wg.element("span", { class: "key" }, swatch, wg.t("map-slip-unknown")));
    }
    node.replaceChildren(...parts);
    node.setAttribute("aria-label", wg.t("map-slip-label", { min: pct(range.min), max: pct(range.max), passes: passesWords(profile.passes) }));
  }

  // Section `i` of widths `sections` as a swath's part: [metres from the left edge, width].
  function sectionPart(sections, i) {
    if (i === undefined || i === null || !sections || !sections[i]) return undefined;
    return [sections.slice(0, i).reduce((a, b) => a + b, 0), sections[i]];
  }

  return { drawGrid, legend, colour, slipColour, slipRange, slipBand, slipLegend, passesWords, cellCorners, swath, sectionPart, fillShape, marker, hatch, worked, drawRecord, view, fit, fitWindow, cellAt, rates, ratesFromRuns, appliedAt, tooltip, IMPLEMENT };
})();
