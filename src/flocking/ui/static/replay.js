// Recorded runs side by side, on one time axis; frames fetched chunk by chunk as they play.
import { CASE_COLOURS, PALETTE, drawDots, drawObstacles, el, makeView, metricsTable,
  obstacleBox, unionBox } from "./draw.js";

const SIZE = 440, STRIP = 120;

class Pane {
  constructor(k, run, api) {
    this.k = k; this.run = run; this.api = api;
    this.cache = new Map(); this.pending = new Set();
    this.frame = 0; this.drawnFrame = -1; this.positions = null; this.cases = null;
    const title = `${run.name} (${run.kind}) — ${run.folder}`;
    this.canvas = el("canvas", { width: SIZE, height: SIZE, class: "top" });
    const notes = el("div");
    if (run.sampled) {
      notes.append(el("p", { class: "note", text:
        `drawing a sample of ${run.drawn.toLocaleString()} of ${run.n.toLocaleString()} agents` }));
    }
    const legend = el("div", { class: "legend" });
    if (run.colour === "case") {
      for (const [c, name] of Object.entries(run.cases)) {
        const i = el("i"); i.style.background = CASE_COLOURS[c % CASE_COLOURS.length];
        legend.append(el("span", {}, i, name));
      }
    } else if (run.colour === "vehicle") {
      legend.append(el("span", { text: "coloured by vehicle" }));
    }
    const left = el("div", {}, this.canvas);
    if (run.dim === 3) {
      this.strip = el("canvas", { width: SIZE, height: STRIP, class: "strip" });
      left.append(el("div", { text: "altitude (side view, x horizontal)" }), this.strip);
    }
    this.root = el("section", { class: "pane", "data-run": String(k) },
      el("h2", { text: title }), notes, legend,
      el("div", { class: "side" }, left,
        el("div", { class: "metrics" }, el("h3", { text: "metrics" }), metricsTable(run.metrics))));
    const box = unionBox([run.bounds, obstacleBox(run.obstacles), targetBox(run.target)]);
    this.view = makeView(this.canvas, box);
    if (this.strip) this.zView = { s: STRIP / 1, x: this.view };
  }

  frameAt(t) {  // the last frame at or before t
    const ts = this.run.t;
    let lo = 0, hi = ts.length - 1;
    if (t >= ts[hi]) return hi;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ts[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
    return lo;
  }

  chunkOf(f) { return Math.floor(f / this.run.chunk); }

  async fetchChunk(c) {
    if (this.cache.has(c) || this.pending.has(c)) return;
    if (c * this.run.chunk >= this.run.frames || c < 0) return;
    this.pending.add(c);
    try {
      const r = await this.api.get(`/api/run/${this.k}/chunk/${c}`);
      const buf = await r.arrayBuffer();
      const count = Math.min(this.run.chunk, this.run.frames - c * this.run.chunk);
      const m = this.run.drawn, d = this.run.dim;
      const q = new Float32Array(buf, 0, count * m * d);
      const cases = this.run.colour === "case" ? new Int8Array(buf, count * m * d * 4, count * m) : null;
      this.cache.set(c, { q, cases });
      for (const key of this.cache.keys()) if (key < c - 3 || key > c + 6) this.cache.delete(key);
    } finally { this.pending.delete(c); }
  }

  ready(f) {  // whether frame f can be drawn now (asks for it and the next chunks if not)
    const c = this.chunkOf(f);
    for (const k of [c, c + 1, c + 2]) this.fetchChunk(k);
    return this.cache.has(c);
  }

  draw(f) {
    const got = this.cache.get(this.chunkOf(f));
    if (!got) return false;
    const m = this.run.drawn, d = this.run.dim, off = (f - this.chunkOf(f) * this.run.chunk) * m;
    const q = got.q.subarray(off * d, (off + m) * d);
    const cases = got.cases ? got.cases.subarray(off, off + m) : null;
    this.positions = q; this.cases = cases; this.frame = f; this.drawnFrame = f;
    const ctx = this.canvas.getContext("2d", { willReadFrequently: true });
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    drawObstacles(ctx, this.view, this.run.obstacles);
    if (this.run.target) {
      const [tx, ty] = this.run.target[f];
      ctx.strokeStyle = "#080"; ctx.beginPath();
      ctx.arc(this.view.px(tx), this.view.py(ty), 6, 0, 2 * Math.PI); ctx.stroke();
    }
    const xs = new Float32Array(m), ys = new Float32Array(m), zs = new Float32Array(m);
    for (let i = 0; i < m; i++) { xs[i] = q[i * d]; ys[i] = q[i * d + 1]; if (d === 3) zs[i] = q[i * d + 2]; }
    const colours = this.run.colour === "case" ? CASE_COLOURS : this.run.colour === "vehicle" ? PALETTE : ["#1f77b4"];
    const group = cases ? (i) => cases[i] : this.run.colour === "vehicle" ? (i) => i : null;
    const size = m > 2000 ? 2 : this.run.colour === "vehicle" ? 8 : 4;
    drawDots(ctx, this.view, xs, ys, group, colours, size);
    if (this.strip) {
      const sctx = this.strip.getContext("2d", { willReadFrequently: true });
      sctx.clearRect(0, 0, this.strip.width, this.strip.height);
      const zmax = Math.max(3, ...zs.filter(Number.isFinite)) * 1.15;
      const zv = { s: 1, px: this.view.px, py: (z) => STRIP - 4 - (z / zmax) * (STRIP - 8) };
      sctx.strokeStyle = "#ccc"; sctx.beginPath(); sctx.moveTo(0, zv.py(0)); sctx.lineTo(SIZE, zv.py(0)); sctx.stroke();
      drawDots(sctx, zv, xs, zs, group, colours, size);
    }
    return true;
  }

  state() {
    return { frame: this.frame, frames: this.run.frames, t: this.run.t[this.frame],
      ended: this.drawnFrame === this.run.frames - 1, drawn: this.run.drawn, n: this.run.n,
      sampled: this.run.sampled, dim: this.run.dim };
  }
}

function targetBox(target) {
  if (!target || !target.length) return null;
  const xs = target.map((p) => p[0]), ys = target.map((p) => p[1]);
  return [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
}

export async function startReplay(session, api) {
  const main = document.getElementById("panes");
  const panes = session.runs.map((run, k) => new Pane(k, run, api));
  panes.forEach((p) => main.append(p.root));
  const tEnd = Math.max(...session.runs.map((r) => r.t[r.t.length - 1]));
  const tStart = Math.min(...session.runs.map((r) => r.t[0]));
  const play = document.getElementById("play"), scrub = document.getElementById("scrub");
  const speed = document.getElementById("speed"), clock = document.getElementById("clock");
  document.getElementById("controls").hidden = false;
  scrub.min = tStart; scrub.max = tEnd; scrub.value = tStart;
  let t = tStart, playing = false, last = null;
  const S = window.__flocking_state;
  S.panes = []; S.playing = false; S.tEnd = tEnd; S.draws = { count: 0, ms: 0, maxMs: 0 };
  window.__flocking_positions = (k) => Array.from(panes[k].positions || []);
  window.__flocking_cases = (k) => Array.from(panes[k].cases || []);
  // the canvas pixel under agent i of pane k's drawn frame: [x, y, r, g, b, a] (the tests)
  window.__flocking_pixel = (k, i) => {
    const p = panes[k], d = p.run.dim;
    const x = Math.round(p.view.px(p.positions[i * d])), y = Math.round(p.view.py(p.positions[i * d + 1]));
    return [x, y, ...p.canvas.getContext("2d").getImageData(x, y, 1, 1).data];
  };

  const setPlaying = (on) => { playing = on; last = null; play.textContent = on ? "Pause" : "Play"; S.playing = on; };
  play.onclick = () => { if (!playing && t >= tEnd) t = tStart; setPlaying(!playing); };
  scrub.oninput = () => { t = Number(scrub.value); };

  function tick(now) {
    const frames = panes.map((p) => p.frameAt(t));
    if (panes.every((p, i) => p.ready(frames[i]))) {
      panes.forEach((p, i) => {
        if (p.drawnFrame === frames[i]) return;
        const t0 = performance.now();
        p.draw(frames[i]);
        const ms = performance.now() - t0;  // the draw's cost, for benchmarks/bench_view.py
        S.draws.count += 1; S.draws.ms += ms; S.draws.maxMs = Math.max(S.draws.maxMs, ms);
      });
      if (playing) {
        if (last !== null) t = Math.min(tEnd, t + ((now - last) / 1000) * Number(speed.value));
        last = now;
        if (t >= tEnd && panes.every((p) => p.drawnFrame === p.run.frames - 1)) setPlaying(false);
      }
    } else { last = null; }  // waiting for frames: the clock does not run on
    scrub.value = t;
    clock.textContent = `t = ${t.toFixed(1)} s`;
    S.t = t; S.panes = panes.map((p) => p.state()); S.ready = true;
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
}
