// The teleop heartbeat's sender (docs/design.md §10.5): the control socket's one writer of
// {type: "teleop", seq, enable, v_t, v_r, auto} messages, with the sequence numbers, the
// ownership it was told about, and the ack round trips. It runs in the Worker of
// beat_worker.js (the default), or on the page itself with ?beat=page.
//
// `transport.send(msg)` sends one message and says whether it went; `report(ev)` tells the
// page what happened: {ev: "sent", seq, t} (t: epoch ms) and {ev: "msg", msg, rttMs}.

export function makeSender(transport, report) {
  const s = {open: false, owner: false, seq: 0, cmd: null, stalled: false, sentAt: new Map()};

  function onOpen() { s.open = true; s.seq = 0; s.sentAt.clear(); }
  function onClose() { s.open = false; s.owner = false; }
  function onMessage(msg) {
    if (msg && typeof msg === "object" && "owner" in msg) s.owner = !!msg.owner;
    let rttMs = null;
    if (msg && msg.type === "ack" && s.sentAt.has(msg.seq)) {
      rttMs = performance.now() - s.sentAt.get(msg.seq);
      s.sentAt.delete(msg.seq);
    }
    report({ev: "msg", msg, rttMs});
  }

  // One heartbeat: the latest command; once the page's input side went quiet, one neutral
  // heartbeat marked `stalled` (the server stops with stale_command at once) and then
  // silence, so a hung page loses control as a silent one does.
  function beat() {
    if (!s.open || !s.owner || !s.cmd || s.stalled === "sent") return;
    const c = s.stalled ? {enable: false, v_t: 0, v_r: 0, auto: false} : s.cmd;
    const msg = {type: "teleop", seq: s.seq + 1, enable: c.enable, v_t: c.v_t, v_r: c.v_r,
      auto: c.auto};
    if (s.stalled) msg.stalled = true;
    if (!transport.send(msg)) return;
    if (s.stalled) s.stalled = "sent";
    s.seq = msg.seq;
    s.sentAt.set(msg.seq, performance.now());
    if (s.sentAt.size > 100) s.sentAt.delete(s.sentAt.keys().next().value);
    report({ev: "sent", seq: msg.seq, t: performance.timeOrigin + performance.now()});
  }

  // The page's latest command {enable, v_t, v_r, auto}; `now`: send it at once.
  function drive(cmd, now) {
    s.cmd = cmd; s.stalled = false;
    if (now) beat();
  }
  function stall() { s.stalled = true; beat(); }

  return {onOpen, onClose, onMessage, beat, drive, stall, state: s};
}
