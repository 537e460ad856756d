// Drawing a field's grid: the one place that turns the grid's description into pixels.
// A cell (m, n) is the parallelogram of method.md section 2: x in [(n-1)w, nw], between
// y = x tan(alpha) + (m-1) l1 and y = x tan(alpha) + m l1, with w = l2 cos(alpha).
"use strict";

const wgMap = (() => {
  // A colour ramp from pale yellow-green (low) to dark green-blue (high), readable in
  // grey for colour-blind users because its lightness falls steadily.
  const RAMP = [[255, 255, 204], [194, 230, 153], [120, 198, 121], [49, 163, 84], [0, 104, 55], [0, 69, 41]];

  function colour(t) {
    if (!(t >= 0)) t = 0;
    if (t > 1) t = 1;
    const x = t * (RAMP.length - 1);
    const i = Math.min(Math.floor(x), RAMP.length - 2);
    const f = x - i;
    const c = RAMP[i].map((v, k) => Math.round(v + (RAMP[i + 1][k] - v) * f));
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  }

  // The view of a grid on a canvas: scale and offsets so the field fits, y pointing up.
  function view(canvas, grid) {
    const alpha = (grid.lean_deg || 0) * Math.PI / 180;
    const w = grid.cell_width_m * Math.cos(alpha);
    const tan = Math.tan(alpha);
    const width = w * grid.cells_across;
    const rows = grid.cell_length_m * grid.cells_along;
    const yMin = Math.min(0, width * tan);
    const yMax = rows + Math.max(0, width * tan);
    const pad = 12;
    const scale = Math.min((canvas.width - 2 * pad) / width, (canvas.height - 2 * pad) / (yMax - yMin));
    const px = (x, y) => [pad + x * scale, canvas.height - pad - (y - yMin) * scale];
    return { grid, w, tan, scale, px, rows, width };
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

  // Draws every cell, coloured by rate when rates (row-major by m, then n) are given.
  function drawGrid(canvas, grid, rates) {
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const v = view(canvas, grid);
    const range = rates ? rateRange(rates) : null;
    const thin = v.scale * Math.min(grid.cell_length_m, v.w) < 6;
    for (let m = 1; m <= grid.cells_along; m++) {
      for (let n = 1; n <= grid.cells_across; n++) {
        path(ctx, v, cellCorners(v, m, n));
        const rate = rates ? rates[(m - 1) * grid.cells_across + (n - 1)] : null;
        ctx.fillStyle = rates ? colour((rate - range.min) / (range.max - range.min || 1)) : "#eef5ec";
        ctx.fill();
        if (!thin) { ctx.strokeStyle = "rgba(40,60,50,.45)"; ctx.lineWidth = 1; ctx.stroke(); }
      }
    }
    // The start edge, from O, and O itself.
    const [ox, oy] = v.px(0, 0);
    const [ex, ey] = v.px(v.width, v.width * v.tan);
    ctx.strokeStyle = "#b00"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(ex, ey); ctx.stroke();
    ctx.fillStyle = "#b00"; ctx.beginPath(); ctx.arc(ox, oy, 4, 0, 2 * Math.PI); ctx.fill();
    canvas.dataset.cells = String(grid.cells_along * grid.cells_across);
    return v;
  }

  // Every cell's rate from runs of equal rates ([[count, rate], ...], row-major by m, then
  // n): how the job pages are sent a big field's rates, a few kilobytes for a zone map.
  function expandRuns(runs) {
    const rates = [];
    for (const [count, rate] of runs) for (let i = 0; i < count; i++) rates.push(rate);
    return rates;
  }

  function rateRange(rates) {
    let min = Infinity, max = -Infinity;
    for (const r of rates) { if (r < min) min = r; if (r > max) max = r; }
    return { min, max };
  }

  function legend(node, rates, unit) {
    if (!node) return;
    const { min, max } = rateRange(rates);
    const stops = RAMP.map((c, i) => `rgb(${c}) ${(i / (RAMP.length - 1)) * 100}%`).join(",");
    node.replaceChildren();
    const ramp = document.createElement("span");
    ramp.className = "ramp";
    ramp.style.background = `linear-gradient(to right, ${stops})`;
    ramp.setAttribute("aria-hidden", "true");
    node.append(`${min} ${unit}`, ramp, `${max} ${unit}`);
    node.setAttribute("aria-label", `Rates from ${min} to ${max} ${unit}`);
  }

  // The implement's swath on pass `pass` between corrected distances `from` and `to`.
  function swath(v, pass, direction, from, to, width) {
    const x0 = width * pass, x1 = width * (pass + 1);
    const [a, b] = direction === "forward" ? [from, to] : [v.rows - to, v.rows - from];
    return [[x0, x0 * v.tan + a], [x1, x1 * v.tan + a], [x1, x1 * v.tan + b], [x0, x0 * v.tan + b]];
  }

  function fillShape(canvas, v, corners, fill, stroke) {
    const ctx = canvas.getContext("2d");
    path(ctx, v, corners);
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 3; ctx.stroke(); }
  }

  return { drawGrid, legend, colour, cellCorners, swath, fillShape, view, rateRange, expandRuns };
})();
