"""Web console fixtures: a console server factory and a headless Chromium.

``make_console(field="A", ...)`` builds the real control loop (``console.runtime.loop.ControlLoop`` on
the simulator, on the wall clock), a :class:`TeleopGate` as its command source, the FastAPI
app, and serves it with uvicorn on a free loopback port.

Browser tests need Debian's Chromium at /usr/bin/chromium (``apt-get install -y chromium``);
without it they fail with that message, they never skip.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from console.operator.teleop import Limits, TeleopGate
from console.web import ConsoleServer, ConsoleSettings, create_app

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


@dataclass
class LoopHandle:
    """A control loop plus the hooks that run it inside the console app's event loop."""

    loop: Any
    on_startup: list[Callable[[], Any]] = field(default_factory=list)
    on_shutdown: list[Callable[[], Any]] = field(default_factory=list)


def make_real_loop(field: str, case: int, gate: TeleopGate, recordings_dir: Path,
                   **kwargs: Any) -> LoopHandle:
    """console.runtime.loop.ControlLoop on hardware.sim at wall-clock rate, in its own thread and
    asyncio loop (console.runtime.thread.LoopThread, as `snake-console demo` runs it)."""
    from console.runtime.thread import LoopThread
    from console.session import build_sim_session
    from hardware.backend import WallClock

    session = build_sim_session(field=field, case=case, autopilot=False,
                                command_source=gate.command, clock=WallClock(),
                                recordings_dir=recordings_dir, **kwargs)
    loop = session.loop
    runner = LoopThread(loop)

    def start() -> None:
        runner.start()
        deadline = time.monotonic() + 30  # the selection worker imports first (loaded CI)
        while not loop.snapshot() and time.monotonic() < deadline:
            time.sleep(0.01)

    return LoopHandle(loop, [start], [runner.stop])


LOOP_FACTORY: Callable[..., LoopHandle] = make_real_loop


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
    scene_process=True, limits=None, loop_factory=None, camera=False, settings=None)``: a served
    console (``settings``: more ``ConsoleSettings`` fields; ``loop_factory``:
    another loop than the simulator's, e.g. the serial backend's); ``host`` sets the access policy (the
    server always listens on loopback). All consoles are stopped at teardown."""
    running: list[RunningConsole] = []

    def factory(field: str = "A", case: int = 3, host: str = "127.0.0.1",
                token: str | None = None, scene: bool = False, scene_process: bool = True,
                limits: Limits | None = None, loop_factory: Callable[..., LoopHandle] | None = None,
                camera: bool = False, settings: dict[str, Any] | None = None,
                **kwargs: Any) -> RunningConsole:
        gate = TeleopGate(limits or Limits())
        handle = (loop_factory or LOOP_FACTORY)(field, case, gate,
                                                tmp_path / f"recordings{len(running)}", **kwargs)
        _record_actions(handle.loop)
        console_settings = ConsoleSettings(host=host, port=0, token=token, scene=scene,
                                           scene_process=scene_process, camera=camera,
                                           **(settings or {}))
        app = create_app(handle.loop, gate, console_settings, on_startup=handle.on_startup,
                         on_shutdown=handle.on_shutdown)
        server = ConsoleServer(app, console_settings).start()
        rc = RunningConsole(handle.loop, gate, console_settings, app, server)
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
# Module scope: Playwright's sync API runs an event loop on the main thread while a browser is
# open, and a plain ``asyncio.run`` in a later (non-browser) test would refuse to start.
@pytest.fixture(scope="module")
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
