// What the operator sees: the status panel, the charts of V and min d_i (the paper's Fig. 12/19),
// the parameter form and the replay bar, drawn from the ConsoleState (GET /api/schema) with the
// statuses, limits and parameters the server announces in GET /api/config.

const $ = (id) => document.getElementById(id);
export {$};

export const fmt = (v, d = 3) => (v === null || v === undefined) ? "—" :
  (typeof v === "number" ? (Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ?
    v.toExponential(2) : v.toFixed(d)) : String(v));
const count = (v) => (typeof v === "number" ? String(Math.round(v)) : "—");

let bannerTimer = null;
export function banner(text, ms) {
  const b = $("banner");
  b.textContent = text; b.classList.remove("hidden");
  clearTimeout(bannerTimer);
  if (ms) bannerTimer = setTimeout(() => b.classList.add("hidden"), ms);
}

// ---------------------------------------------------------------- charts ------------------
const WINDOW_S = 30;
export function makeCharts() {
  const series = {t: [], V: [], d: []};
  function chart(el, label, color) {
    const opts = {width: el.clientWidth || 360, height: 110, legend: {show: false},
      scales: {x: {time: false}}, axes: [{size: 24}, {size: 44}],
      series: [{}, {label, stroke: color, width: 1.5, spanGaps: true}]};
    return new uPlot(opts, [[], []], el);
  }
  const V = chart($("chart-V"), "V", "#1d5fbf");
  const D = chart($("chart-d"), "min d", "#d0622b");
  window.addEventListener("resize", () => {
    for (const [c, id] of [[V, "chart-V"], [D, "chart-d"]]) c.setSize({width: $(id).clientWidth, height: 110});
  });
  let dirty = false;
  return {
    push(m) {
      if (typeof m.t !== "number") return;
      if (series.t.length && m.t < series.t[series.t.length - 1]) {  // reset: start over
        series.t.length = 0; series.V.length = 0; series.d.length = 0;
      }
      series.t.push(m.t); series.V.push(m.V); series.d.push(m.min_d);
      while (series.t.length && series.t[0] < m.t - WINDOW_S) {
        series.t.shift(); series.V.shift(); series.d.shift();
      }
      dirty = true;
    },
    draw() {  // called from the animation frame
      if (!dirty) return;
      dirty = false;
      V.setData([series.t, series.V]);
      D.setData([series.t, series.d]);
    },
  };
}

// ---------------------------------------------------------------- parameter form ----------
// One input per live parameter the server lists, with its range and unit from /api/config.
export function makeParamForm(params) {
  const form = $("params");
  const live = params.filter((p) => p.live && !p.choices.length);
  for (const p of live) {
    const l = document.createElement("label");
    l.textContent = p.label + (p.unit ? ` (${p.unit})` : "");
    l.title = `${p.description} Range [${p.min}, ${p.max}].`;
    const inp = document.createElement("input");
    inp.type = "number"; inp.step = "any"; inp.id = "param-" + p.key; inp.dataset.key = p.key;
    inp.min = p.min; inp.max = p.max;
    l.appendChild(inp); form.appendChild(l);
  }
  let filled = false;
  return {
    values() {
      const values = {};
      for (const p of live) {
        const v = $("param-" + p.key).value;
        if (v !== "") values[p.key] = p.type === "int" ? Math.round(Number(v)) : Number(v);
      }
      return values;
    },
    fill(current) {
      if (filled || !current) return;
      for (const p of live) if (p.key in current) $("param-" + p.key).value = current[p.key];
      filled = true;
    },
  };
}

// ---------------------------------------------------------------- the status panel --------
export function renderState(m, page, config) {
  const halting = new Set((config.statuses || []).filter((s) => s.halts && s.value !== "idle")
    .map((s) => s.value));
  $("st-status").textContent = m.status || "—";
  $("st-status").className = m.status === "ok" ? "ok" : (halting.has(m.status) ? "halt" :
    (m.status === "degraded" ? "warn" : ""));
  $("st-message").textContent = m.status_message || "";
  $("st-mode").textContent = `${fmt(m.mode, 0)} (${m.mode_set || "?"}, case ${m.case ?? "?"})`;
  $("st-lifted").textContent = m.lifted && m.lifted.length ? m.lifted.join(", ") : "none";
  $("st-V").textContent = fmt(m.V, 4);
  $("st-terms").textContent = `${fmt(m.V_s, 3)} / ${fmt(m.V_l, 4)} / ${fmt(m.V_o, 4)}`;
  $("st-mind").textContent = m.min_d === null ? "—" : fmt(m.min_d, 3) + " m";
  $("st-cmd").textContent = m.cmd ? `v_t ${fmt(m.cmd[0], 3)} m/s, v_r ${fmt(m.cmd[1], 2)} rad/s` +
    ` (${page.cmd.source})` : "—";
  const L = m.loop || {};
  $("st-loop").textContent = `${fmt(L.rate_hz, 1)} Hz, p50 ${fmt(L.p50_ms, 2)} ms, ` +
    `p99 ${fmt(L.p99_ms, 2)} ms`;
  const h = m.health || {};
  $("st-health").textContent = (h.ok ? "ok" : "FAULT") + (h.message ? ": " + h.message : "");
  // every device's own status (the backend's Health.devices): servos' torque, the link
  // sensors' count of readings of the robot itself the driver masked, the wheels' slip
  $("st-devices").textContent = Object.entries(h.devices || {})
    .map(([k, v]) => `${k.replace(/_/g, " ")}: ${v}`).join(" · ") || "—";
  $("st-obs").textContent = `${count(m.n_obstacles)} points, scan ${count(m.n_scan)}, ` +
    `map v${m.map_version ?? "—"}`;
  const num = (v) => Number.isInteger(v) ? v : Math.abs(v) >= 1e4 ? v.toExponential(2) : fmt(v, 3);
  const slip = m.odometry_residual == null ? "" : `odometry residual ${fmt(m.odometry_residual, 4)} m/s; `;
  $("st-slam").textContent = slip + (m.slam ? Object.entries(m.slam).filter(([, v]) =>
    v === null || typeof v !== "object" || Array.isArray(v)).map(([k, v]) =>
    `${k} ${Array.isArray(v) ? "(" + v.map((x) => fmt(x, 2)).join(", ") + ")"
      : typeof v === "number" ? num(v) : v ?? "—"}`).join(", ") : "—");
  $("field-name").textContent = m.field && m.field.name ? "field " + m.field.name : "";
  const rec = m.recording;
  $("record").textContent = rec ? "Stop recording" : "Start recording";
  if (rec) $("rec-msg").textContent = `${rec.path.split("/").pop()} · ${count(rec.samples)} samples`;
}

export function renderReplay(r, seeking) {
  $("replay").classList.toggle("hidden", !r);
  if (!r) return;
  $("rp-file").textContent = r.file;
  $("rp-play").textContent = r.playing ? "Pause" : "Play";
  const seek = $("rp-seek");
  seek.min = r.start; seek.max = r.end;
  if (!seeking) seek.value = r.t;
  $("rp-time").textContent = `${r.t.toFixed(1)} / ${r.end.toFixed(1)} s`;
  if (document.activeElement !== $("rp-speed")) $("rp-speed").value = String(r.speed);
}

export function renderConnection(page, now) {
  const conn = $("conn");
  const alive = page.stateOpen && page.lastStateAt && now - page.lastStateAt < 1000;
  if (page.controlOpen && alive) { conn.textContent = "connected"; conn.className = "pill ok"; }
  else if (page.controlOpen || alive) { conn.textContent = "partial"; conn.className = "pill warn"; }
  else { conn.textContent = "offline"; conn.className = "pill bad"; }
  const m = page.lastState;
  const someoneElse = m && m.control && m.control.owner && m.control.owner !== page.clientId;
  const ctl = $("control");
  if (!page.controlOpen) { ctl.textContent = "no control link"; ctl.className = "pill bad"; }
  else if (page.owner) { ctl.textContent = "you are in control"; ctl.className = "pill ok"; }
  else {
    ctl.textContent = someoneElse ? "watching (another browser drives)" : "watching";
    ctl.className = "pill warn";
  }
  $("take").classList.toggle("hidden", !page.controlOpen || page.owner);
  $("release").classList.toggle("hidden", !page.owner);
  $("estop").classList.toggle("latched", !!page.estop);
  $("clear").disabled = !(page.estop && page.owner);
}

// "your browser is X ms late": shown while heartbeats go out late (the robot stops at 0.25 s).
export function renderLate(page, showMs) {
  const el = $("late");
  const late = page.owner && page.controlOpen && page.lateMs > showMs;
  el.classList.toggle("hidden", !late);
  if (late) {
    const st = page.lastState && page.lastState.status;
    const stopped = (page.config.statuses || []).some((s) => s.value === st && s.halts &&
      page.cmd.enable);
    el.textContent = `your browser is ${Math.round(page.lateMs)} ms late sending commands` +
      (stopped ? `: the robot stopped (${st})` : " (the robot stops when a command is 250 ms late)");
  }
}
