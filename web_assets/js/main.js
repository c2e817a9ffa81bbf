// snake-console operator page (docs/design.md §10): ES modules, no build step.
//
// net.js talks to the server, input.js reads the operator's hands, view.js draws. This module
// wires them: the 20 Hz teleop heartbeat, the buttons, and one render per animation frame.

import {makeCamera} from "./camera.js";
import {makeApi, reconnecting, wsBase} from "./net.js";
import {makeControl} from "./channel.js";
import {clamp, makeInput} from "./input.js";
import {$, banner, makeCharts, makeParamForm, renderConnection, renderLate, renderReplay, renderState}
  from "./view.js";
import {makeAutonomy} from "./autonomy.js";

const HEARTBEAT_MS = 50;
const token = new URLSearchParams(location.search).get("token");
const beatMode = new URLSearchParams(location.search).get("beat");  // "page": no Worker
if (token) {  // the server set the token cookie with this page: keep the token out of the address
  history.replaceState(null, "", location.pathname + location.hash);
}
const api = makeApi(token);

const S = {  // page state, exposed as window.snakeConsole for tests and debugging
  clientId: null, owner: false, estop: false, seq: 0, limits: {v_t_max: 0.1, v_r_max: 0.5},
  controlOpen: false, stateOpen: false, lastAck: 0, lastState: null, lastStateAt: 0,
  lastError: null, cmd: {enable: false, v_t: 0, v_r: 0, source: "none"}, sent: 0, errors: 0,
  lateMs: 0, sendTimes: [],
  config: {statuses: [], params: []},
};
window.snakeConsole = S;
let dirty = true;
const changed = () => { dirty = true; };

// ---------------------------------------------------------------- control socket ----------
// The heartbeat goes out from a Worker (channel.js, beat_worker.js), so a busy main thread
// does not delay it; ?beat=page sends it from this page instead.
const ctl = makeControl({
  open() { S.controlOpen = true; S.seq = 0; changed(); },
  sent(seq, t) {
    S.seq = seq; S.sent++;
    S.sendTimes.push(t);
    if (S.sendTimes.length > 4000) S.sendTimes.splice(0, 2000);
  },
  message(msg, rttMs) {
    if (msg.type === "hello") {
      S.clientId = msg.client_id; S.owner = msg.owner; S.estop = msg.estop; S.limits = msg.limits;
    } else if (msg.type === "error") {
      S.errors++; S.lastError = msg.reason;
      if ("owner" in msg) S.owner = msg.owner;
      if (/token/.test(msg.reason)) banner("Access refused: " + msg.reason +
        ". Open the URL with ?token=… printed by the server.");
    } else {
      if ("owner" in msg) S.owner = msg.owner;
      if ("estop" in msg) S.estop = msg.estop;
      if (msg.type === "ack") {
        S.lastAck = performance.now();
        if (rttMs !== null) noteLate(S.lastAck, rttMs);
      }
    }
    changed();
  },
  close() { S.controlOpen = false; S.owner = false; changed(); },
}, beatMode);
Object.defineProperty(S, "beatMode", {get: () => ctl.mode, enumerable: true});

// ---------------------------------------------------------------- inputs and heartbeat ----
function estop() {
  ctl.send({type: "estop"});
  api("POST", "/api/estop").catch((e) => banner("E-stop over REST failed: " + e.message));
  S.estop = true; changed();
}
let viewOrigin = null;  // the 3D view's origin, once its URL is known (keys come from there)
const input = makeInput({canvas: $("joystick"), view: $("viser"), viewOrigin: () => viewOrigin,
  onEscape: estop, onRelease: () => heartbeat(true), isLive: () => S.owner && !S.estop});

// How late this browser is: the longest heartbeat gap beyond its 50 ms period, and the
// longest ack round trip, over the last LATE_WINDOW_MS. The server stops the robot when a
// heartbeat is 0.25 s late; the page says so before that, and says why when it happens.
const LATE_WINDOW_MS = 3000;
const LATE_SHOW_MS = 100;
const beats = {last: 0, late: []};
function noteLate(now, ms) {
  beats.late.push([now, ms]);
  while (beats.late.length && beats.late[0][0] < now - LATE_WINDOW_MS) beats.late.shift();
  S.lateMs = Math.max(0, ...beats.late.map((x) => x[1]));
}
const autonomy = makeAutonomy({api, $, onError: (e) => banner(e.message, 4000)});

// Every 50 ms, and at once when the operator lets go: what is held now, to the sender. How
// late this is matters as before: the sender stops the robot when it hears nothing for the
// server's timeout.
function heartbeat(now) {
  const L = S.limits || {v_t_max: 0.1, v_r_max: 0.5};
  const c = input.currentCommand(L);
  c.v_t = clamp(c.v_t, 0, L.v_t_max);
  c.v_r = clamp(c.v_r, -L.v_r_max, L.v_r_max);
  if (c.source !== S.cmd.source) changed();
  S.cmd = c;
  const t = performance.now();
  if (beats.last && S.controlOpen && S.owner) noteLate(t, t - beats.last - HEARTBEAT_MS);
  beats.last = t;
  ctl.drive({enable: c.enable, v_t: c.v_t, v_r: c.v_r, auto: autonomy.held()}, now);
}
setInterval(() => heartbeat(false), HEARTBEAT_MS);
setInterval(() => { if (!S.owner) ctl.send({type: "ping"}); }, 1000);

// ---------------------------------------------------------------- buttons -----------------
const showErr = (e) => banner(e.message, 4000);
$("estop").addEventListener("click", estop);
$("clear").addEventListener("click", () => ctl.send({type: "clear_estop"}));
$("take").addEventListener("click", () => ctl.send({type: "take_control"}));
$("release").addEventListener("click", () => ctl.send({type: "release_control"}));
$("reset").addEventListener("click", () => api("POST", "/api/reset").catch(showErr));
// a control the operator just changed is not overwritten by the state stream until the loop
// had time to apply the change
const pending = {case: 0, modeset: 0};
const HOLD_MS = 1500;
document.querySelectorAll("input[name=case]").forEach((el) => el.addEventListener("change", () => {
  pending.case = performance.now() + HOLD_MS;
  api("POST", "/api/case", {case: Number(el.value)}).catch(showErr);
}));
$("modeset").addEventListener("change", (e) => {
  pending.modeset = performance.now() + HOLD_MS;
  api("POST", "/api/mode_set", {value: e.target.value}).catch(showErr);
});

let paramForm = null;
$("apply").addEventListener("click", async () => {
  const msg = $("params-msg");
  try {
    await api("POST", "/api/params", {values: paramForm ? paramForm.values() : {}});
    msg.textContent = "applied"; msg.className = "msg";
  } catch (e) { msg.textContent = e.message; msg.className = "msg err"; }
});

$("record").addEventListener("click", async () => {
  const on = S.lastState && S.lastState.recording;
  try {
    await api("POST", on ? "/api/record/stop" : "/api/record/start", on ? undefined : {});
    $("rec-msg").textContent = on ? "stopped" : "recording…";
  } catch (e) { $("rec-msg").textContent = e.message; }
  setTimeout(listRecordings, 500);
});
async function listRecordings() {
  try {
    const data = await api("GET", "/api/recordings");
    const ul = $("recordings");
    ul.textContent = "";
    for (const f of data.recordings) {
      const li = document.createElement("li");
      const a = document.createElement("a");
      a.href = "/api/recordings/" + encodeURIComponent(f.name);  // the cookie carries the token
      a.textContent = f.name; a.download = f.name;
      li.appendChild(a);
      li.appendChild(document.createTextNode(` (${(f.size / 1024).toFixed(1)} kB)`));
      ul.appendChild(li);
    }
  } catch (e) { /* no token: the list stays empty */ }
}
setInterval(listRecordings, 5000);

// replay controls
let seeking = false;
const replay = (body) => api("POST", "/api/replay", body).catch(showErr);
$("rp-play").addEventListener("click", () => {
  const r = S.lastState && S.lastState.replay;
  replay({action: r && r.playing ? "pause" : "play"});
});
$("rp-seek").addEventListener("input", () => { seeking = true; });
$("rp-seek").addEventListener("change", () => {
  seeking = false;
  replay({action: "seek", t: Number($("rp-seek").value)});
});
$("rp-speed").addEventListener("change", () => replay({action: "speed", speed: Number($("rp-speed").value)}));

// ---------------------------------------------------------------- state stream ------------
const charts = makeCharts();
reconnecting(wsBase + "/ws/state", {
  open() { S.stateOpen = true; changed(); },
  message(m) {
    S.lastState = m; S.lastStateAt = performance.now();
    charts.push(m);
    if (m.control) S.estop = m.control.estop || m.estop;
    changed();
  },
  close() { S.stateOpen = false; changed(); },
}, 1000, 1000);

// ---------------------------------------------------------------- head camera -------------
const camera = makeCamera($("cam-canvas"), $("cam-status"));
S.camera = camera.state;

// ---------------------------------------------------------------- one render per frame ----
function frame() {
  const now = performance.now();
  if (camera.state.pending || dirty) camera.draw(S.lastState, S.limits || {});
  if (dirty) {
    dirty = false;
    renderConnection(S, now);
    renderLate(S, LATE_SHOW_MS);
    input.draw();
    const m = S.lastState;
    if (m) {
      renderState(m, S, S.config);
      if (!(now < pending.case)) {
        document.querySelectorAll("input[name=case]").forEach((el) => {
          el.checked = Number(el.value) === m.case;
        });
      }
      if (!(now < pending.modeset) && document.activeElement !== $("modeset") && m.mode_set)
        $("modeset").value = m.mode_set;
      if (paramForm) paramForm.fill(m.params);
      renderReplay(m.replay, seeking);
      autonomy.render(m);
    }
  }
  charts.draw();
  requestAnimationFrame(frame);
}
setInterval(() => { dirty = true; }, 250);  // the connection pill ages even when nothing comes
requestAnimationFrame(frame);

api("GET", "/api/config").then((config) => {
  S.config = config;
  if (!S.clientId) S.limits = config.limits;  // until the control socket says hello
  $("timeout").textContent = String(config.limits.timeout);
  paramForm = makeParamForm(config.params);
  autonomy.setRobot(config.robot);
  changed();
}).catch(showErr);

// The 3D view from another name of this host when there is one: a cross-site iframe, which
// the browser renders in its own process, so its WebGL never delays the heartbeat.
api("GET", "/api/view").then((v) => {
  if (!v.url) { $("view").classList.add("off"); return; }
  const url = new URL(v.url, location.href);
  viewOrigin = url.origin;
  S.view = v;
  $("viser").src = url.href;
}).catch((e) => banner("3D view: " + e.message));
listRecordings();
