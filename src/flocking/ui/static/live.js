// The live flight: a top view and an altitude strip of every vehicle, its slot, the obstacles
// and lost spheres; a table of modes and links; the phase and the event log; the commands.
import { PALETTE, el, makeView, unionBox } from "./draw.js";

const SIZE = 560, STRIP = 150;

export function startLive(session, api) {
  const S = window.__flocking_state;
  S.live = { frames: 0, vehicles: [], phase: session.phase };
  const top = el("canvas", { width: SIZE, height: SIZE, class: "top" });
  const strip = el("canvas", { width: SIZE, height: STRIP, class: "strip" });
  const table = el("table", { id: "vehicles" });
  const log = el("ul", { id: "log" });
  document.getElementById("panes").append(
    el("section", { class: "pane" }, el("h2", { text: "top view (room x east, y north)" }), top,
      el("div", { text: "altitude (side view, x horizontal)" }), strip),
    el("section", { class: "pane" }, el("h2", { text: "vehicles" }), table,
      el("h2", { text: "event log" }), log));
  document.getElementById("commands").hidden = false;
  const phase = document.getElementById("phase");
  let box = null;

  async function send(command, sysid, question) {
    if (!window.confirm(question)) return;
    const r = await fetch("/api/command", { method: "POST",
      headers: { "Content-Type": "application/json", ...api.headers() },
      body: JSON.stringify({ command, sysid }) });
    const answer = await r.json();
    S.lastCommand = { command, sysid, ok: r.ok, answer };
  }
  document.getElementById("land-all").onclick = () => send("land_all", null, "Land every vehicle now?");
  document.getElementById("hold").onclick = () => send("hold", null, "Hold every vehicle where it is?");

  function draw(f) {
    const vs = f.vehicles;
    const boxes = vs.map((v) => v.q[0] === null ? null : [v.q[0], v.q[1], v.q[0], v.q[1]]);
    vs.forEach((v) => { if (v.slot) boxes.push([v.slot[0], v.slot[1], v.slot[0], v.slot[1]]); });
    f.spheres.forEach(([c, r]) => boxes.push([c[0] - r, c[1] - r, c[0] + r, c[1] + r]));
    const now = unionBox(boxes);
    box = box ? unionBox([box, now]) : [now[0] - 2, now[1] - 2, now[2] + 2, now[3] + 2];
    const view = makeView(top, box, 0.08);
    const ctx = top.getContext("2d");
    ctx.clearRect(0, 0, SIZE, SIZE);
    ctx.fillStyle = "rgba(120,120,120,0.35)"; ctx.strokeStyle = "#666";
    for (const [c, r] of f.spheres) {
      ctx.beginPath(); ctx.arc(view.px(c[0]), view.py(c[1]), r * view.s, 0, 2 * Math.PI);
      ctx.fill(); ctx.stroke();
    }
    ctx.setLineDash([5, 4]); ctx.strokeStyle = "#c00";
    for (const s of f.lost_spheres) {
      ctx.beginPath(); ctx.arc(view.px(s.c[0]), view.py(s.c[1]), s.r * view.s, 0, 2 * Math.PI); ctx.stroke();
    }
    ctx.setLineDash([]);
    const sctx = strip.getContext("2d");
    sctx.clearRect(0, 0, SIZE, STRIP);
    const zmax = Math.max(3, ...vs.map((v) => v.q[2] || 0)) * 1.15;
    const zy = (z) => STRIP - 6 - (z / zmax) * (STRIP - 12);
    sctx.strokeStyle = "#ccc"; sctx.beginPath(); sctx.moveTo(0, zy(0)); sctx.lineTo(SIZE, zy(0)); sctx.stroke();
    vs.forEach((v, i) => {
      const colour = PALETTE[i % PALETTE.length];
      if (v.slot) {
        ctx.strokeStyle = colour;
        ctx.strokeRect(view.px(v.slot[0]) - 5, view.py(v.slot[1]) - 5, 10, 10);
        sctx.strokeStyle = colour; sctx.strokeRect(view.px(v.slot[0]) - 4, zy(v.slot[2]) - 4, 8, 8);
      }
      if (v.q[0] === null) return;
      const x = view.px(v.q[0]), y = view.py(v.q[1]);
      ctx.fillStyle = v.link === "lost" ? "#c00" : colour;
      ctx.beginPath(); ctx.arc(x, y, 6, 0, 2 * Math.PI); ctx.fill();
      if (v.yaw !== null) {  // heading
        ctx.strokeStyle = "#000"; ctx.beginPath(); ctx.moveTo(x, y);
        ctx.lineTo(x + 12 * Math.cos(v.yaw), y - 12 * Math.sin(v.yaw)); ctx.stroke();
      }
      if (v.p[0] !== null) {  // velocity, 1 s ahead
        ctx.strokeStyle = colour; ctx.beginPath(); ctx.moveTo(x, y);
        ctx.lineTo(view.px(v.q[0] + v.p[0]), view.py(v.q[1] + v.p[1])); ctx.stroke();
      }
      ctx.fillStyle = "#000"; ctx.fillText(String(v.sysid), x + 8, y - 8);
      sctx.fillStyle = ctx.fillStyle = v.link === "lost" ? "#c00" : colour;
      sctx.beginPath(); sctx.arc(x, zy(v.q[2]), 5, 0, 2 * Math.PI); sctx.fill();
    });
    const fmt = (x, d = 2) => (x === null || x === undefined ? "-" : x.toFixed(d));
    table.replaceChildren(el("tr", {}, ...["sysid", "mode", "armed", "link", "silence", "x", "y",
      "z", "slot err", ""].map((h) => el("th", { text: h }))));
    for (const v of vs) {
      const land = el("button", { type: "button", class: "land-one", "data-sysid": String(v.sysid), text: "Land" });
      land.onclick = () => send("land", v.sysid, `Land vehicle ${v.sysid}?`);
      table.append(el("tr", { "data-sysid": String(v.sysid) },
        el("td", { text: String(v.sysid) }), el("td", { text: v.mode || "?" }),
        el("td", { text: v.armed ? "ARMED" : "disarmed" }),
        el("td", { class: v.link === "lost" ? "lost link" : "link", text: v.link }),
        el("td", { text: `${fmt(v.silence, 1)} s` }), el("td", { text: fmt(v.q[0]) }),
        el("td", { text: fmt(v.q[1]) }), el("td", { text: fmt(v.q[2]) }),
        el("td", { text: v.slot_err === null ? "-" : `${fmt(v.slot_err)} m` }), el("td", {}, land)));
    }
    log.replaceChildren(...f.events.slice().reverse().map((e) => el("li", {
      text: `t = ${e.t.toFixed(2)} s  ${e.sysid ? "vehicle " + e.sysid : "station"}: ${e.what}` +
        (e.silence ? ` (silent ${e.silence.toFixed(2)} s)` : "") })));
    phase.textContent = `phase: ${f.phase}${f.held ? " (held from the page)" : ""}  t = ${f.t.toFixed(1)} s`;
  }

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const q = api.token ? `?token=${encodeURIComponent(api.token)}` : "";
    const ws = new WebSocket(`${scheme}://${location.host}/ws${q}`);
    ws.onmessage = (m) => {
      const f = JSON.parse(m.data);
      if (f.type !== "frame") return;
      S.live = { frames: S.live.frames + 1, t: f.t, phase: f.phase, held: f.held,
        vehicles: f.vehicles, events: f.events, lost_spheres: f.lost_spheres };
      draw(f);
    };
    ws.onclose = () => { S.live.closed = true; setTimeout(connect, 1000); };
  }
  if (session.frame) draw(session.frame);
  S.ready = true;
  connect();
}
