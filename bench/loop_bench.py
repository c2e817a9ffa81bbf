"""The live 100 Hz loop with the console and one headless browser attached (DESIGN §11).

The simulator runs field A on the wall clock (case 3, SLAM on, reduced modes, selection
ahead of t_k in a worker process), the FastAPI/viser console serves it, and Debian's Chromium
(Playwright, ``executable_path=/usr/bin/chromium``) keeps the page open and drives forward
with the heartbeat the page sends. Reported: the period error |Δt − 10 ms| of the loop's
ticks (p50, p99), missed ticks and late mode switches. The baseline is the same loop with
the mode selection inline in the tick (``loop_inline_p99_ms``).
"""

from __future__ import annotations

import time

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def measure(seconds: float, ahead: bool, browser: bool = True) -> dict:
    from console.live import LoopThread
    from console.scheduler import AheadScheduler
    from console.session import build_sim_session
    from console.teleop import TeleopGate
    from console.web import ConsoleServer, ConsoleSettings, create_app
    from hardware.backend import WallClock

    gate = TeleopGate()
    s = build_sim_session("A", case=3, pose="slam", autopilot=False, command_source=gate.command,
                          clock=WallClock(), recordings_dir="/tmp/snake-bench-recordings")
    if ahead:
        s.loop.scheduler = AheadScheduler()
    runner = LoopThread(s.loop)
    settings = ConsoleSettings(port=0, scene=True)
    app = create_app(s.loop, gate, settings, on_startup=[runner.start], on_shutdown=[runner.stop])
    server = ConsoleServer(app, settings).start()
    try:
        if browser:
            from playwright.sync_api import sync_playwright
            with sync_playwright() as pw:
                b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                page = b.new_page(viewport={"width": 1280, "height": 800})
                page.goto(server.url + "/")
                page.wait_for_timeout(2000)  # page, viser and sockets up
                s.loop.stats.__init__()  # measure from here on
                page.keyboard.down("w")  # drive forward while measuring
                page.wait_for_timeout(int(seconds * 1000))
                page.keyboard.up("w")
                stats = s.loop.stats.summary(s.loop.tick_count)
                b.close()
        else:
            time.sleep(2.0)
            s.loop.stats.__init__()
            time.sleep(seconds)
            stats = s.loop.stats.summary(s.loop.tick_count)
        late = 0 if s.loop.scheduler is None else s.loop.scheduler.late
        moved = float(abs(s.backend.q_true[0] - s.field.head[0]))
    finally:
        server.stop()
    return {**stats, "late_switches": late, "moved_m": round(moved, 3)}


def bench_loop(quick: bool = False) -> dict:
    seconds = 10.0 if quick else 30.0
    fast = measure(seconds, ahead=True)
    base = measure(seconds / 2, ahead=False)
    return {"loop_p50_ms": fast["p50_ms"], "loop_p99_ms": fast["p99_ms"],
            "loop_missed_ticks": fast["missed"], "loop_late_switches": fast["late_switches"],
            "loop_rate_hz": fast["rate_hz"], "loop_browser_drove_m": fast["moved_m"],
            "loop_inline_p50_ms": base["p50_ms"], "loop_inline_p99_ms": base["p99_ms"]}


if __name__ == "__main__":
    for key, value in bench_loop().items():
        print(f"{key:28s} {value}")
