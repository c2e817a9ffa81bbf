"""Web console fixtures: a console server factory and a headless Chromium.

``make_console(field="A", ...)`` builds a control loop, a :class:`TeleopGate` as its command
source, the FastAPI app, and serves it with uvicorn on a free loopback port. Which control
loop it builds is decided by ``LOOP_FACTORY`` below: the stand-in defined here until the real
``console.loop.ControlLoop`` + ``hardware.sim`` are wired (a one-line change).

Browser tests need Debian's Chromium at /usr/bin/chromium (``apt-get install -y chromium``);
without it they fail with that message, they never skip.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from console.teleop import Limits, TeleopGate
from console.web import ConsoleServer, ConsoleSettings, create_app
from controller.kinematics import link_angles, link_centers
from controller.params import ControllerParams
from controller.robot import RobotParams
from controller.status import Status

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


# -- a stand-in for console.loop.ControlLoop (the seam of DESIGN §10 / issue 5) -------------
STANDIN_FIELD = {
    "name": "standin", "description": "web test field (stand-in loop)",
    "bounds": [-1.0, -1.0, 3.0, 1.0],
    "robot": {"head": [0.0, 0.0, math.pi], "phi": [0.4, 0.34, -0.3, -0.4, -0.11, 0.37, 0.26,
                                                    -0.26]},
    "path": [[0.0, 0.0], [1.0, 0.0], [2.0, 0.3]], "goal": {"center": [2.5, 0.3], "radius": 0.2},
    "obstacles": [
        {"type": "polygon", "points": [[0.5, 0.4], [1.5, 0.4], [1.5, 0.5], [0.5, 0.5]]},
        {"type": "segment", "a": [0.5, -0.4], "b": [1.5, -0.4], "thickness": 0.005},
        {"type": "circle", "center": [1.8, -0.2], "radius": 0.1, "height": 0.05},
        {"type": "box", "center": [2.2, 0.6], "size": [0.1, 0.1], "yaw": 0.0,
         "motion": {"waypoints": [[2.2, 0.2]], "speed": 0.05, "loop": True}},
    ],
}


class StandInLoop:
    """Kinematic stand-in with the ``ControlLoop`` seam: the head follows ẇ_d (eq. 2), the body
    keeps its shape. It reads its command from ``command_source(now)`` once per tick and
    records MCAP files like DESIGN §8 (meta + state channels) on ``record_start``.
    """

    def __init__(self, command_source: Callable[[float], tuple[float, float, Status]],
                 recordings_dir: Path, field: str = "A", case: int = 3,
                 rate_hz: float = 100.0) -> None:
        self.robot = RobotParams()
        self.recordings_dir = Path(recordings_dir)
        self.recordings_dir.mkdir(parents=True, exist_ok=True)
        self._source = command_source
        self._period = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._actions: list[dict[str, Any]] = []
        self._field = json.loads(json.dumps(STANDIN_FIELD)) | {"name": field}
        self._case = case
        self._mode_set = "reduced"
        self._params = ControllerParams()
        self._rec: Any = None
        self._rec_info: dict[str, Any] | None = None
        self.actions_seen: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reset()
        self._snap = self._make_snapshot(0.0, 0.0, Status.IDLE)

    def _reset(self) -> None:
        r = self._field["robot"]
        self.q = np.array(r["head"] + r["phi"], dtype=float)
        self.t0 = time.monotonic()
        self.tick = 0

    # seam -----------------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._snap)

    def post(self, action: dict[str, Any]) -> None:
        if action.get("type") == "params":
            self._params.updated(**action["values"])  # raises ConfigError like the real one
        with self._lock:
            self._actions.append(action)

    # lifecycle --------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="standin-loop", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        self._record_stop()

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self._step(time.monotonic())
            next_t += self._period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def _step(self, now: float) -> None:
        with self._lock:
            actions, self._actions = self._actions, []
        for a in actions:
            self._apply(a)
        v_t, v_r, status = self._source(now)
        dt = self._period
        th = self.q[2]
        self.q[0] += v_t * math.cos(th - math.pi) * dt
        self.q[1] += v_t * math.sin(th - math.pi) * dt
        self.q[2] += v_r * dt
        self.tick += 1
        snap = self._make_snapshot(now - self.t0, v_t, status, v_r)
        if self._rec is not None:
            self._record(snap)
        with self._lock:
            self._snap = snap

    def _apply(self, a: dict[str, Any]) -> None:
        self.actions_seen.append(a)
        kind = a["type"]
        if kind == "reset":
            self._reset()
        elif kind == "case":
            self._case = a["case"]
        elif kind == "mode_set":
            self._mode_set = a["value"]
        elif kind == "params":
            self._params = self._params.updated(**a["values"])
        elif kind == "record_start":
            self._record_start(a.get("path"))
        elif kind == "record_stop":
            self._record_stop()

    def _make_snapshot(self, t: float, v_t: float, status: Status, v_r: float = 0.0):
        n = self.robot.n
        theta = link_angles(self.q)
        p = link_centers(self.q, self.robot.l, theta)
        obstacles = np.array([[x, 0.45] for x in np.linspace(0.5, 1.5, 40)]
                             + [[x, -0.4] for x in np.linspace(0.5, 1.5, 40)])
        sources = np.array([1] * 40 + [2] * 40, dtype=np.uint8)
        dist = np.min(np.linalg.norm(p[:, None, :] - obstacles[None], axis=2), axis=1)
        image = np.zeros((80, 160), np.uint8)
        image[56:60, 60:100] = 230
        lifted = [4, 5] if (self.tick // 100) % 2 else []
        return {
            "t": t, "tick": self.tick, "q": self.q.tolist(), "q_true": self.q.tolist(),
            "psi": [0.0] * (n - 1), "psi_ref": [0.0] * (n - 1), "mode": 1 if lifted else 0,
            "lifted": lifted, "u": [0.0] * (n - 1), "cmd": [v_t, v_r],
            "V": 1.0 + 0.1 * math.sin(t), "V_s": 1.0, "V_l": 0.001, "V_o": 0.0,
            "d": dist.tolist(), "min_d": float(dist[1:].min()), "status": status.value,
            "status_message": status.message, "obstacles": obstacles,
            "obstacle_sources": sources, "scan_points": obstacles[::2] + [0.0, 0.01],
            "map": {"version": 1, "origin": [-1.0, -1.0], "resolution": 0.025, "image": image},
            "field": self._field, "case": self._case, "mode_set": self._mode_set,
            "params": self._params.to_dict(),
            "loop": {"rate_hz": 1.0 / self._period, "p50_ms": 0.1, "p99_ms": 0.3,
                     "ticks": self.tick},
            "health": {"ok": True, "message": "stand-in loop"}, "estop": status == Status.E_STOP,
            "recording": self._rec_info and dict(self._rec_info), "slam": None,
        }

    # recording (DESIGN §8, the two channels the tests need) ---------------------------------
    def _record_start(self, path: str | None) -> None:
        from mcap.writer import Writer

        self._record_stop()
        if path is None:
            path = str(self.recordings_dir / time.strftime("session-%Y%m%d-%H%M%S.mcap"))
        f = open(path, "wb")  # noqa: SIM115 - closed in _record_stop
        w = Writer(f)
        w.start(profile="", library="snake-console standin")
        sid = w.register_schema(name="json", encoding="jsonschema", data=b'{"type":"object"}')
        self._channels = {topic: w.register_channel(topic, "json", sid)
                          for topic in ("/snake/meta", "/snake/state")}
        self._rec = (f, w)
        self._rec_info = {"path": path, "samples": 0}
        self._rec_t0 = time.monotonic()
        self._write("/snake/meta", {"t": 0.0, "robot": self.robot.to_dict(),
                                    "field": self._field, "controller": self._params.to_dict(),
                                    "version": "standin"})

    def _write(self, topic: str, msg: dict[str, Any]) -> None:
        f, w = self._rec
        ns = time.time_ns()
        w.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                      data=json.dumps(msg).encode())

    def _record(self, snap: dict[str, Any]) -> None:
        keys = ("q", "q_true", "psi", "psi_ref", "mode", "lifted", "u", "cmd", "V", "V_s",
                "V_l", "V_o", "d", "status")
        self._write("/snake/state", {"t": time.monotonic() - self._rec_t0,
                                     **{k: snap[k] for k in keys}})
        self._rec_info["samples"] += 1

    def _record_stop(self) -> None:
        if self._rec is not None:
            f, w = self._rec
            w.finish()
            f.close()
            self._rec = None
            self._rec_info = None


@dataclass
class LoopHandle:
    """A control loop plus the hooks that run it inside the console app's event loop."""

    loop: Any
    on_startup: list[Callable[[], Any]] = field(default_factory=list)
    on_shutdown: list[Callable[[], Any]] = field(default_factory=list)


def make_standin_loop(field: str, case: int, gate: TeleopGate, recordings_dir: Path,
                      **kwargs: Any) -> LoopHandle:
    loop = StandInLoop(gate.command, recordings_dir, field=field, case=case)
    return LoopHandle(loop, [loop.start], [loop.stop])


def make_real_loop(field: str, case: int, gate: TeleopGate, recordings_dir: Path,
                   **kwargs: Any) -> LoopHandle:
    """console.loop.ControlLoop on hardware.sim at wall-clock rate, in its own thread and
    asyncio loop (so the web server's event loop never delays a tick)."""
    import asyncio

    from console.session import build_sim_session
    from hardware.backend import WallClock

    session = build_sim_session(field=field, case=case, autopilot=False,
                                command_source=gate.command, clock=WallClock(),
                                recordings_dir=recordings_dir, **kwargs)
    loop = session.loop
    thread = threading.Thread(target=lambda: asyncio.run(loop.run()), name="control-loop",
                              daemon=True)

    def start() -> None:
        thread.start()
        deadline = time.monotonic() + 10
        while not loop.snapshot() and time.monotonic() < deadline:
            time.sleep(0.01)

    def stop() -> None:
        loop.stop()
        thread.join(10)

    return LoopHandle(loop, [start], [stop])


# The one line that chooses the control loop behind every web test: make_standin_loop (a
# kinematic stand-in with the ControlLoop seam) or make_real_loop (console.loop.ControlLoop on
# the simulator). SNAKE_WEB_LOOP=real|standin overrides it for one run.
LOOP_FACTORY: Callable[..., LoopHandle] = make_standin_loop
if os.environ.get("SNAKE_WEB_LOOP"):
    LOOP_FACTORY = {"real": make_real_loop, "standin": make_standin_loop}[
        os.environ["SNAKE_WEB_LOOP"]]


# -- the console factory -----------------------------------------------------------------------
def _record_actions(loop: Any) -> None:
    """Wrap ``loop.post`` so tests can see which actions the console posted and the loop
    accepted (``loop.actions_posted``), whichever loop it is."""
    posted: list[dict[str, Any]] = []
    inner = loop.post

    def post(action: dict[str, Any]) -> None:
        inner(action)
        posted.append(dict(action))

    loop.post = post
    loop.actions_posted = posted


@dataclass
class RunningConsole:
    loop: Any
    gate: TeleopGate
    settings: ConsoleSettings
    app: Any
    server: ConsoleServer
    backend: str = "standin"
    """Which loop: "standin" or "real" (console.loop.ControlLoop on the simulator)."""

    @property
    def url(self) -> str:
        return self.server.url

    @property
    def ws_url(self) -> str:
        return self.server.ws_url

    def page_url(self) -> str:
        return self.url + "/" + (f"?token={self.settings.token}" if self.settings.token else "")

    def close(self) -> None:
        self.server.stop()


@pytest.fixture
def make_console(tmp_path: Path) -> Iterator[Callable[..., RunningConsole]]:
    """Factory ``make_console(field="A", case=3, host="127.0.0.1", token=None, scene=False,
    scene_process=True, limits=None)``: a served console; ``host`` sets the access policy (the server always
    listens on loopback). All consoles are stopped at teardown."""
    running: list[RunningConsole] = []

    def factory(field: str = "A", case: int = 3, host: str = "127.0.0.1",
                token: str | None = None, scene: bool = False, scene_process: bool = True,
                limits: Limits | None = None, **kwargs: Any) -> RunningConsole:
        gate = TeleopGate(limits or Limits())
        handle = LOOP_FACTORY(field, case, gate, tmp_path / f"recordings{len(running)}",
                              **kwargs)
        _record_actions(handle.loop)
        settings = ConsoleSettings(host=host, port=0, token=token, scene=scene,
                                   scene_process=scene_process)
        app = create_app(handle.loop, gate, settings, on_startup=handle.on_startup,
                         on_shutdown=handle.on_shutdown)
        server = ConsoleServer(app, settings).start()
        rc = RunningConsole(handle.loop, gate, settings, app, server,
                            backend="real" if LOOP_FACTORY is make_real_loop else "standin")
        running.append(rc)
        return rc

    yield factory
    for rc in reversed(running):
        rc.close()


def run_coroutine(coro: Any, timeout: float = 300.0) -> Any:
    """``asyncio.run(coro)`` in a fresh thread: Playwright's sync API keeps an event loop
    running on the main thread for the whole session, where ``asyncio.run`` would refuse."""
    import asyncio

    out: dict[str, Any] = {}

    def target() -> None:
        try:
            out["value"] = asyncio.run(coro)
        except BaseException as exc:  # re-raised in the test's thread
            out["error"] = exc

    t = threading.Thread(target=target, name="test-asyncio", daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        raise TimeoutError(f"coroutine still running after {timeout} s")
    if "error" in out:
        raise out["error"]
    return out.get("value")


@pytest.fixture
def run_async() -> Callable[..., Any]:
    """``run_async(coro)``: run a coroutine to completion (see :func:`run_coroutine`)."""
    return run_coroutine


# -- headless Chromium -------------------------------------------------------------------------
@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"browser tests need Debian's Chromium at {CHROMIUM}: "
                    "run `apt-get update && apt-get install -y chromium` (CI installs it)",
                    pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def new_page(browser: Any) -> Iterator[Callable[..., Any]]:
    """Factory of pages, each in its own browser context (like separate browsers)."""
    contexts: list[Any] = []

    def factory(width: int = 1280, height: int = 800, **kwargs: Any) -> Any:
        ctx = browser.new_context(viewport={"width": width, "height": height}, **kwargs)
        contexts.append(ctx)
        page = ctx.new_page()
        page.set_default_timeout(15000)
        return page

    yield factory
    for ctx in contexts:
        ctx.close()
