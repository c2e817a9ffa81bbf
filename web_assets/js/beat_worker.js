// The control socket in a dedicated Worker (docs/design.md §10.5), so the 20 Hz heartbeat
// keeps its period while the page's main thread is busy (a 3D view rendering, a slow laptop).
//
// The page hands it every command it reads from the operator's hands, at least every 50 ms,
// and every other control message (take_control, estop, ...). Each command is a lease of
// the server's own timeout (0.25 s, from the hello): when the page says nothing for that
// long (its main thread hung or paused), the Worker sends one neutral heartbeat marked
// `stalled`, and the robot stops as soon as it would have with the page sending itself.
// Input that stops (a key let go) reaches the Worker with the page's next event, and it sends
// at once.
//
// Page -> Worker: {op: "drive", cmd, now} | {op: "send", msg}
// Worker -> page: {ev: "open"} | {ev: "close", code} | the sender's reports (beat.js)

import {reconnecting, wsBase} from "./net.js";
import {makeSender} from "./beat.js";

const BEAT_MS = 50;
let leaseMs = 250;
let lease = null;

const report = (ev) => postMessage(ev);
let conn = null;
const sender = makeSender({send: (msg) => conn.send(msg)}, report);
conn = reconnecting(wsBase + "/ws/control", {
  open() { sender.onOpen(); report({ev: "open"}); },
  message(msg) {
    if (msg.type === "hello" && msg.limits && msg.limits.timeout > 0) {
      leaseMs = msg.limits.timeout * 1000;
    }
    sender.onMessage(msg);
  },
  close(ev) { sender.onClose(); report({ev: "close", code: ev.code}); },
});

onmessage = (e) => {
  const req = e.data || {};  // (not `m`: that is the state, for the schema test)
  if (req.op === "drive") {
    clearTimeout(lease);
    lease = setTimeout(() => sender.stall(), leaseMs);
    sender.drive(req.cmd, !!req.now);
  } else if (req.op === "send") {
    conn.send(req.msg);
  }
};
setInterval(() => sender.beat(), BEAT_MS);
