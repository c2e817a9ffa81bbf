// The page's control channel (docs/design.md §10.5): /ws/control, with the heartbeat sent
// from a Worker (beat_worker.js) by default, or from this page with ?beat=page (the old
// path, kept for the page bench's baseline and for browsers without module Workers).
//
// `handlers`: open(), close(ev), message(msg, rttMs), sent(seq, t). Returns {send(msg),
// drive(cmd, now), mode}: `send` is any control message but teleop; `drive` hands over the
// operator's command {enable, v_t, v_r, auto}, at least every 50 ms (`now`: send it at once).

import {reconnecting, wsBase} from "./net.js";
import {makeSender} from "./beat.js";

function report(handlers, ev) {
  if (ev.ev === "sent") handlers.sent(ev.seq, ev.t);
  else if (ev.ev === "msg") handlers.message(ev.msg, ev.rttMs);
  else if (ev.ev === "open") handlers.open();
  else if (ev.ev === "close") handlers.close({code: ev.code});
}

// The Worker, and the page's own sender if the Worker cannot start (its script refused or
// failed to load: an `error` event, not an exception, so it comes after this returns).
function inWorker(handlers) {
  const w = new Worker(new URL("./beat_worker.js", import.meta.url), {type: "module"});
  const ch = {
    mode: "worker",
    send(msg) { w.postMessage({op: "send", msg}); return true; },
    drive(cmd, now) { w.postMessage({op: "drive", cmd, now: !!now}); },
  };
  w.onmessage = (e) => report(handlers, e.data);
  w.onerror = () => {
    w.terminate();
    Object.assign(ch, onPage(handlers), {mode: "page (the Worker failed)"});
  };
  return ch;
}

function onPage(handlers) {
  let conn = null;
  const sender = makeSender({send: (msg) => conn.send(msg)}, (ev) => report(handlers, ev));
  conn = reconnecting(wsBase + "/ws/control", {
    open() { sender.onOpen(); handlers.open(); },
    message(msg) { sender.onMessage(msg); },
    close(ev) { sender.onClose(); handlers.close(ev); },
  });
  return {
    mode: "page",
    send: (msg) => conn.send(msg),
    drive(cmd) { sender.drive(cmd, true); },
  };
}

export function makeControl(handlers, mode) {
  if (mode !== "page" && typeof Worker !== "undefined") {
    try { return inWorker(handlers); } catch (e) { /* no module Workers: the page sends */ }
  }
  return onPage(handlers);
}
