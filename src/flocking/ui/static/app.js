// The page: asks the server what it shows (recorded runs or a live flight) and starts it.
import { startReplay } from "./replay.js";
import { startLive } from "./live.js";

const token = new URLSearchParams(location.search).get("token");
export const api = {
  token,
  headers() { return token ? { "X-Flocking-Token": token } : {}; },
  async get(path) {
    const r = await fetch(path, { headers: this.headers() });
    if (!r.ok) throw new Error(`${path}: ${r.status}`);
    return r;
  },
};

window.__flocking_state = { ready: false, mode: null };

function fail(err) {
  const e = document.getElementById("error");
  e.textContent = String(err);
  e.hidden = false;
  window.__flocking_state.error = String(err);
}

(async () => {
  try {
    const session = await (await api.get("/api/session")).json();
    window.__flocking_state.mode = session.mode;
    document.getElementById("mode").textContent =
      session.mode === "live" ? "live flight" : "replay";
    if (session.mode === "live") startLive(session, api);
    else await startReplay(session, api);
  } catch (err) { fail(err); }
})();
