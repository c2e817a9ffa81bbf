// Loaded first into the 3D view's page (viser, in an iframe; console/web/proxy.py puts it
// there). Key events inside an iframe never reach the page around it, so this hands Esc (the
// E-stop) and the drive keys to the console page, and keeps the drive keys from viser's camera.
// With ?fps=N it caps viser's frame rate (view_fps, view_fps_cross_site in ConsoleSettings).
(function () {
  "use strict";
  if (window.parent === window) return;
  const DRIVE = new Set(["w", "a", "s", "d", "arrowup", "arrowdown", "arrowleft", "arrowright", "shift"]);
  const post = (msg) => window.parent.postMessage(Object.assign({snake: 1}, msg), "*");
  function onKey(e, down) {
    const key = (e.key || "").toLowerCase();
    if (key !== "escape" && !DRIVE.has(key)) return;
    post({type: "key", key: key, down: down});
    e.preventDefault();
    e.stopImmediatePropagation();
  }
  window.addEventListener("keydown", (e) => onKey(e, true), true);
  window.addEventListener("keyup", (e) => onKey(e, false), true);
  window.addEventListener("blur", () => post({type: "blur"}));
  const fps = Number(new URLSearchParams(location.search).get("fps"));
  if (fps > 0) {
    const raf = window.requestAnimationFrame.bind(window);
    const period = 1000 / fps;
    let next = 0;
    window.requestAnimationFrame = function (cb) {
      return raf(function wait(t) {
        if (t + 1 < next) { raf(wait); return; }
        next = Math.max(next + period, t);
        cb(t);
      });
    };
  }
})();
