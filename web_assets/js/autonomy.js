// The head's autonomy on the page (docs/autonomy.md): a top-down map to click a goal on, the
// hold-to-drive enable, Explore and Stop, and what the autonomy is doing (its plan, the local
// check's choice, why it stopped), all from the ConsoleState's `autonomy` (GET /api/schema).
//
// The map is the SLAM map of GET /api/map (fetched again when the state's map_version
// changes), drawn in the map frame with x to the right and y up; a click on it becomes
// POST /api/goal {x, y}. The enable is a dead-man: the button held down, the G key held, or
// the gamepad's A button held; main.js sends it as `auto` in every teleop heartbeat.

const PLAN = "#9628c8";
const VERDICT = {clear: "#00aa50", steered: "#e6a000", blocked: "#dc0000"};
const REASONS = {
  goal_reached: "goal reached", no_path: "no path", blocked: "blocked", explored: "explored",
  stuck: "stuck: the body does not follow",
  stale: "stale heartbeat", overridden: "overridden by the joystick", released: "enable released",
  e_stop: "E-stop", fault: "robot halted", cancelled: "stopped", reset: "field reset",
};

export function makeAutonomy({api, $, onError}) {
  const canvas = $("au-map");
  const ctx = canvas.getContext("2d");
  const hold = {button: false, key: false};
  let robot = {l: 0.05, body_width: 0.1};
  let map = null;            // {version, origin, resolution, shape, image (a canvas)}
  let mapFetching = false, mapWanted = null, mapAt = 0;
  let view = null;           // world -> canvas transform {x0, y0, s, h}
  let state = null;

  // -------------------------------------------------------------- the enable (dead-man) ----
  const btn = $("au-hold");
  btn.addEventListener("pointerdown", (e) => {
    btn.setPointerCapture(e.pointerId); hold.button = true; e.preventDefault(); mark();
  });
  const up = () => { hold.button = false; mark(); };
  btn.addEventListener("pointerup", up);
  btn.addEventListener("pointercancel", up);
  btn.addEventListener("lostpointercapture", up);
  window.addEventListener("keydown", (e) => {
    if (e.target && /INPUT|SELECT|TEXTAREA/.test(e.target.tagName)) return;
    if (e.key.toLowerCase() === "g") { hold.key = true; e.preventDefault(); mark(); }
  });
  window.addEventListener("keyup", (e) => { if (e.key.toLowerCase() === "g") { hold.key = false; mark(); } });
  const releaseAll = () => { hold.button = false; hold.key = false; mark(); };
  window.addEventListener("blur", releaseAll);
  document.addEventListener("visibilitychange", () => { if (document.hidden) releaseAll(); });
  function gamepadHeld() {
    const pads = navigator.getGamepads ? navigator.getGamepads() : [];
    for (const gp of pads) if (gp && gp.connected && gp.buttons[0] && gp.buttons[0].pressed) return true;
    return false;
  }
  function held() { return hold.button || hold.key || gamepadHeld(); }
  function mark() { btn.classList.toggle("active", held()); }

  // -------------------------------------------------------------- buttons and the click ----
  $("au-explore").addEventListener("click", () => api("POST", "/api/explore").catch(onError));
  $("au-stop").addEventListener("click", () => api("POST", "/api/autonomy/stop").catch(onError));
  canvas.addEventListener("click", (e) => {
    if (!view) return;
    const r = canvas.getBoundingClientRect();
    const cx = (e.clientX - r.left) * canvas.width / r.width;
    const cy = (e.clientY - r.top) * canvas.height / r.height;
    const x = view.x0 + cx / view.s, y = view.y0 + (view.h - cy) / view.s;
    api("POST", "/api/goal", {x: Math.round(x * 1000) / 1000, y: Math.round(y * 1000) / 1000})
      .catch(onError);
  });

  // -------------------------------------------------------------- the map ----------------
  async function fetchMap(version) {
    mapFetching = true;
    try {
      const grid = await api("GET", "/api/map");
      const img = new Image();
      img.src = "data:image/png;base64," + grid.png_base64;
      await img.decode();
      // image row 0 is the lowest y (ROS order): flip it so that y points up on the canvas
      const c = document.createElement("canvas");
      c.width = grid.shape[1]; c.height = grid.shape[0];
      const g = c.getContext("2d");
      g.translate(0, c.height); g.scale(1, -1); g.drawImage(img, 0, 0);
      const px = g.getImageData(0, 0, c.width, c.height);
      for (let i = 0; i < px.data.length; i += 4) {  // occupancy -> shade: occupied is dark
        const v = 255 - px.data[i];
        px.data[i] = px.data[i + 1] = px.data[i + 2] = v;
      }
      g.putImageData(px, 0, 0);
      map = {version: grid.version, origin: grid.origin, resolution: grid.resolution, shape: grid.shape, image: c};
    } catch (e) { /* no map yet: try again with the next version */ }
    mapFetching = false; mapAt = performance.now();
  }

  function fit() {  // the map's known part, or the robot alone, fills the canvas
    let x0, y0, x1, y1;
    if (map) {
      x0 = map.origin[0]; y0 = map.origin[1];
      x1 = x0 + map.shape[1] * map.resolution; y1 = y0 + map.shape[0] * map.resolution;
    } else if (state && state.q) {
      x0 = state.q[0] - 1.5; x1 = state.q[0] + 1.5; y0 = state.q[1] - 1.5; y1 = state.q[1] + 1.5;
    } else return null;
    const pad = 0.1;
    x0 -= pad; y0 -= pad; x1 += pad; y1 += pad;
    const s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
    const w = canvas.width / s, h = canvas.height / s;
    x0 -= (w - (x1 - x0)) / 2; y0 -= (h - (y1 - y0)) / 2;
    return {x0, y0, s, h: canvas.height};
  }
  const px = (x, y) => [(x - view.x0) * view.s, view.h - (y - view.y0) * view.s];

  function links(q) {  // link centres from q = [x1, y1, θ1, φ1..] (docs/design.md §1)
    const out = [[q[0], q[1], q[2]]];
    let th = q[2], x = q[0], y = q[1];
    for (let i = 3; i < q.length; i++) {
      const th2 = th + q[i];
      x += robot.l * (Math.cos(th) + Math.cos(th2)); y += robot.l * (Math.sin(th) + Math.sin(th2));
      th = th2; out.push([x, y, th]);
    }
    return out;
  }

  function draw() {
    view = fit();
    const v = view ? JSON.stringify(view) : "";
    if (canvas.dataset.view !== v) canvas.dataset.view = v;  // the click's transform (tests read it)
    ctx.fillStyle = "#7f7f7f"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (!view) return;
    if (map) {
      const [ax, ay] = px(map.origin[0], map.origin[1] + map.shape[0] * map.resolution);
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(map.image, ax, ay, map.shape[1] * map.resolution * view.s,
        map.shape[0] * map.resolution * view.s);
    }
    const au = state && state.autonomy;
    if (au && au.state !== "stopped" && au.plan && au.plan.length > 1) {
      ctx.strokeStyle = PLAN; ctx.lineWidth = 3; ctx.beginPath();
      au.plan.forEach(([x, y], i) => { const [a, b] = px(x, y); if (i) ctx.lineTo(a, b); else ctx.moveTo(a, b); });
      ctx.stroke();
    }
    if (au && au.goal && au.state !== "stopped") {
      const [a, b] = px(au.goal[0], au.goal[1]);
      ctx.strokeStyle = PLAN; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.arc(a, b, 7, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(a - 10, b); ctx.lineTo(a + 10, b); ctx.moveTo(a, b - 10); ctx.lineTo(a, b + 10); ctx.stroke();
    }
    const q = state && state.q;
    if (q && q.every((v) => v !== null && Number.isFinite(v))) {
      ctx.lineWidth = Math.max(2, robot.body_width * view.s); ctx.lineCap = "round";
      links(q).forEach(([x, y, th], i) => {
        const [a, b] = px(x - robot.l * Math.cos(th) * 0.9, y - robot.l * Math.sin(th) * 0.9);
        const [c, d] = px(x + robot.l * Math.cos(th) * 0.9, y + robot.l * Math.sin(th) * 0.9);
        ctx.strokeStyle = i === 0 ? (au && au.running && au.check ? VERDICT[au.check.verdict] : "#e68c1e") : "#466ea0";
        ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
      });
      ctx.lineCap = "butt";
    }
  }

  // -------------------------------------------------------------- the panel --------------
  const fmt = (v, d = 2) => (typeof v === "number" && Number.isFinite(v)) ? v.toFixed(d) : "—";
  function render(m) {
    state = m;
    if (m.map_version !== null && m.map_version !== undefined && (!map || map.version !== m.map_version)
        && !mapFetching && performance.now() - mapAt > 1000) {
      mapWanted = m.map_version; fetchMap(mapWanted);
    }
    const au = m.autonomy;
    const pill = $("au-state");
    if (!au || !au.task) {
      pill.textContent = au ? "no task" : "unavailable"; pill.className = "pill";
    } else {
      pill.textContent = au.running ? "driving" : au.state;
      pill.className = "pill " + (au.running ? "ok" : (au.state === "stopped" ? "" : "warn"));
    }
    $("au-reason").textContent = au && au.reason ? (REASONS[au.reason] || au.reason) +
      (au.message ? ": " + au.message : "") : (au && au.message) || "";
    $("au-task").textContent = au && au.task ? au.task + (au.goal ? ` → (${fmt(au.goal[0])}, ${fmt(au.goal[1])}) m` : "") : "—";
    $("au-plan").textContent = au && au.plan_length ? `${fmt(au.plan_length)} m, ${au.plan.length} points, ` +
      `${fmt(au.plan_ms, 1)} ms, ${au.replans} replans` : "—";
    const c = au && au.check;
    $("au-check").textContent = c ? `${c.verdict}: asked (${fmt(c.desired[0], 3)}, ${fmt(c.desired[1])}) → ` +
      `(${fmt(c.chosen[0], 3)}, ${fmt(c.chosen[1])}), clearance ${fmt(c.clearance, 3)} m` : "—";
    $("au-map-info").textContent = au && au.mapped_area ? `${fmt(au.mapped_area)} m² mapped` +
      (au.frontiers !== null && au.frontiers !== undefined ? `, ${au.frontiers} frontiers` : "") : "—";
    draw();
  }

  return {held, render, setRobot(r) { if (r) robot = r; }};
}
