// Drawing on a canvas: a world-to-pixel view, obstacles, dots by colour.

export const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
  "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
// FMOA cases 0..5: none, (a), (b), (c), (d), formed
export const CASE_COLOURS = ["#999999", "#1f77b4", "#2ca02c", "#ff7f0e", "#d62728", "#9467bd"];

// A view of the box [x0, y0, x1, y1] (metres) on a canvas, equal scales, y up.
export function makeView(canvas, box, margin = 0.05) {
  let [x0, y0, x1, y1] = box;
  const w = Math.max(x1 - x0, 1e-6), h = Math.max(y1 - y0, 1e-6);
  x0 -= margin * w; x1 += margin * w; y0 -= margin * h; y1 += margin * h;
  const s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
  const ox = (canvas.width - s * (x1 - x0)) / 2, oy = (canvas.height - s * (y1 - y0)) / 2;
  return {
    s,
    px: (x) => ox + (x - x0) * s,
    py: (y) => canvas.height - oy - (y - y0) * s,
  };
}

export function unionBox(boxes) {
  const ok = boxes.filter((b) => b && b.every(Number.isFinite));
  if (!ok.length) return [-1, -1, 1, 1];
  return [Math.min(...ok.map((b) => b[0])), Math.min(...ok.map((b) => b[1])),
          Math.max(...ok.map((b) => b[2])), Math.max(...ok.map((b) => b[3]))];
}

export function obstacleBox(obstacles) {
  const b = obstacles.spheres.map(([c, r]) => [c[0] - r, c[1] - r, c[0] + r, c[1] + r]);
  return b.length ? unionBox(b) : null;
}

export function drawObstacles(ctx, view, obstacles) {
  ctx.fillStyle = "rgba(120,120,120,0.35)";
  ctx.strokeStyle = "#666";
  for (const [c, r] of obstacles.spheres) {
    ctx.beginPath();
    ctx.arc(view.px(c[0]), view.py(c[1]), Math.max(r * view.s, 1), 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  }
  for (const [p, n] of obstacles.walls) {
    const L = 1e4, dx = -n[1], dy = n[0];
    ctx.beginPath();
    ctx.moveTo(view.px(p[0] - L * dx), view.py(p[1] - L * dy));
    ctx.lineTo(view.px(p[0] + L * dx), view.py(p[1] + L * dy));
    ctx.stroke();
  }
}

// Dots at (xs[k], ys[k]) coloured colours[group[k]]: squares of `size` pixels written
// straight into the canvas's pixels (over what is drawn already). One Path2D rect per agent
// cost 10-43 ms a frame at 10,000 agents in software rendering (docs/results/view.md); the
// pixels cost about a millisecond.
export function drawDots(ctx, view, xs, ys, group, colours, size) {
  const w = ctx.canvas.width, h = ctx.canvas.height;
  if (!w || !h) return;
  const img = ctx.getImageData(0, 0, w, h);
  const px = new Uint32Array(img.data.buffer);
  const rgba = colours.map(packColour);
  const s = Math.max(1, Math.round(size)), half = s / 2;
  for (let k = 0; k < xs.length; k++) {
    if (!Number.isFinite(xs[k]) || !Number.isFinite(ys[k])) continue;
    const g = group ? group(k) : 0;
    const c = rgba[((g % rgba.length) + rgba.length) % rgba.length];
    const x0 = Math.round(view.px(xs[k]) - half), y0 = Math.round(view.py(ys[k]) - half);
    const xa = Math.max(x0, 0), xb = Math.min(x0 + s, w);
    const ya = Math.max(y0, 0), yb = Math.min(y0 + s, h);
    for (let y = ya; y < yb; y++) {
      const row = y * w;
      for (let x = xa; x < xb; x++) px[row + x] = c;
    }
  }
  ctx.putImageData(img, 0, 0);
}

// "#rrggbb" as one opaque pixel of a Uint32Array over ImageData (bytes R, G, B, A in memory).
export function packColour(hex) {
  const v = parseInt(hex.slice(1, 7), 16);
  const r = (v >> 16) & 255, g = (v >> 8) & 255, b = v & 255;
  const bytes = new Uint8Array([r, g, b, 255]);
  return new Uint32Array(bytes.buffer)[0];
}

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

export function metricsTable(metrics) {
  const t = el("table");
  for (const [k, v] of Object.entries(metrics)) {
    const shown = typeof v === "number" ? (Number.isInteger(v) ? String(v) : v.toPrecision(4))
      : String(v);
    t.append(el("tr", {}, el("td", { text: k }), el("td", { text: shown })));
  }
  return t;
}
