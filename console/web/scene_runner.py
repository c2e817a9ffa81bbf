"""Where the viser scene runs: in a thread of the console process, or in its own process.

viser's server (its event loop, message serialisation) and the scene updates cost CPU under
the GIL; measured in one process with the control loop, a browser attached cut the loop from
~97 Hz to ~74 Hz (p99 period 10 → 41 ms). :class:`ProcessScene` (the default) moves viser and
:class:`~console.web.scene.SnakeScene` into a child process: the console only takes a
snapshot at the scene rate, drops what the child already has (the map image when its version
did not change) and pipes it over. The child binds viser to loopback and reports its port; the
``/viser/`` proxy reaches it there. :class:`ThreadScene` keeps everything in-process.

Both offer ``start()``, ``stop()``, ``port()``, ``status()`` and ``clear_trails()``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import multiprocessing as mp
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from console.runtime.priority import best_effort
from console.runtime.process import LoopGone
from console.runtime.signals import leave_stop_to_parent
from console.schema.ipc import ClearTrails, SceneFrame, SceneReady, SceneStatus, Stop
from console.schema.state import MapImage, Snapshot
from controller.robot import RobotParams

if TYPE_CHECKING:
    from .scene import SnakeScene

log = logging.getLogger(__name__)

SnapshotFn = Callable[[], Snapshot | None]
_STATUS_PERIOD = 0.5


def _frame_stats(ms: deque[float] | list[float]) -> dict[str, float | None]:
    s = sorted(ms)
    return {"p50": s[len(s) // 2] if s else None, "max": s[-1] if s else None}


class ThreadScene:
    """viser and the scene updater in this process (threads)."""

    def __init__(self, snapshot: SnapshotFn, robot: RobotParams, host: str, port: int,
                 rate_hz: float, trail_length: int) -> None:
        self._args = (snapshot, robot, host, port, rate_hz, trail_length)
        self.viser: Any = None
        self.scene: Any = None
        self.updater: Any = None

    def start(self) -> None:
        import viser

        from .scene import SnakeScene

        snapshot, robot, host, port, rate_hz, trail_length = self._args
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner names its raw port
            self.viser = viser.ViserServer(host=host, port=port, verbose=False)
        self.scene = SnakeScene(self.viser, robot, trail_length)
        self.updater = SceneUpdater(self.scene, snapshot, rate_hz)
        self.updater.start()

    def stop(self) -> None:
        errors = []
        for step in (lambda: self.updater and self.updater.stop(),
                     lambda: self.viser and self.viser.stop()):
            try:
                step()
            except Exception as exc:  # the next step still runs
                errors.append(exc)
        if errors:
            raise errors[0]

    def port(self) -> int | None:
        return None if self.viser is None else int(self.viser.get_port())

    def status(self) -> dict[str, Any]:
        if self.scene is None:
            return {"running": False, "nodes": [], "frames": 0, "errors": 0,
                    "viser_clients": 0, "frame_ms": _frame_stats([])}
        return {"running": True, "nodes": self.scene.node_names(),
                "frames": self.updater.frames, "errors": self.updater.errors,
                "viser_clients": len(self.viser.get_clients()),
                "frame_ms": _frame_stats(self.updater.frame_ms), "process": False}

    def clear_trails(self) -> None:
        if self.scene is not None:
            self.scene.clear_trails()


class SceneUpdater:
    """Calls ``scene.update(snapshot())`` at ``rate_hz`` in a daemon thread.

    The thread only reads snapshots (thread-safe copies) and writes viser handles, which
    viser queues for its own event loop: nothing here touches the control loop's state.
    """

    def __init__(self, scene: SnakeScene, snapshot: Callable[[], Snapshot | None],
                 rate_hz: float = 15.0) -> None:
        self.scene = scene
        self._snapshot = snapshot
        self._period = 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames = 0
        self.errors = 0
        self.frame_ms: deque[float] = deque(maxlen=200)
        """Durations of the latest frames (ms)."""

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="scene-updater", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                self.scene.update(self._snapshot())
                self.frames += 1
                self.frame_ms.append((time.perf_counter() - t0) * 1e3)
            except Exception:  # keep drawing: a bad frame must not kill the view
                self.errors += 1
                if self.errors <= 3 or self.errors % 100 == 0:
                    log.exception("scene update failed (%d errors)", self.errors)
            next_t += self._period
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(delay)


def _child_main(conn: Any, robot: RobotParams, host: str, port: int, trail_length: int) -> None:
    """The scene process: viser + SnakeScene, fed snapshots over ``conn``."""
    leave_stop_to_parent()  # Ctrl-C and SIGTERM are the parent's: it stops us in order
    best_effort()  # the loop and the heartbeats' web process get the CPU first
    import viser

    from .scene import SnakeScene

    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner names its raw port
        server = viser.ViserServer(host=host, port=port, verbose=False)
    scene = SnakeScene(server, robot, trail_length)
    conn.send(SceneReady(port=int(server.get_port())))
    frames = errors = 0
    frame_ms: deque[float] = deque(maxlen=200)
    grid: MapImage | None = None
    last_status = 0.0
    try:
        running = True
        while running:
            snap = None
            if conn.poll(_STATUS_PERIOD):
                while True:  # take everything queued; only the newest snapshot is drawn
                    msg = conn.recv()
                    if isinstance(msg, Stop):
                        running = False
                    elif isinstance(msg, ClearTrails):
                        scene.clear_trails()
                    elif isinstance(msg, SceneFrame):
                        snap = msg.snapshot
                        if snap.scene.map is not None and snap.scene.map.image is not None:
                            grid = snap.scene.map  # sent only when its version changes
                    if not conn.poll():
                        break
            if snap is not None and running:
                if grid is not None:
                    snap.scene.map = grid
                t0 = time.perf_counter()
                try:
                    scene.update(snap)
                    frames += 1
                    frame_ms.append((time.perf_counter() - t0) * 1e3)
                except Exception:
                    errors += 1
                    if errors <= 3 or errors % 100 == 0:
                        log.exception("scene update failed (%d errors)", errors)
            now = time.monotonic()
            if now - last_status >= _STATUS_PERIOD:
                last_status = now
                conn.send(SceneStatus(nodes=scene.node_names(), frames=frames, errors=errors,
                                      viser_clients=len(server.get_clients()),
                                      frame_ms=_frame_stats(frame_ms)))
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        with contextlib.suppress(Exception), contextlib.redirect_stdout(io.StringIO()):
            server.stop()


class ProcessScene:
    """viser and the scene in a child process (``spawn``), fed by a thread at ``rate_hz``."""

    def __init__(self, snapshot: SnapshotFn, robot: RobotParams, host: str, port: int,
                 rate_hz: float, trail_length: int, start_timeout: float = 60.0) -> None:
        self._snapshot = snapshot
        self._robot, self._host, self._port_req = robot, host, port
        self._period = 1.0 / rate_hz
        self._trail_length = trail_length
        self._timeout = start_timeout
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Any = None
        self._port: int | None = None
        self._status = SceneStatus()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._send_lock = threading.Lock()
        self._map_version: Any = object()
        self.dropped = 0

    def start(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        self._proc = self._ctx.Process(
            target=_child_main, name="snake-console-scene", daemon=True,
            args=(child, self._robot, self._host, self._port_req, self._trail_length))
        self._proc.start()
        child.close()
        self._conn = parent
        if not parent.poll(self._timeout):
            self._proc.kill()
            raise TimeoutError("the scene process did not start")
        self._port = parent.recv().port
        self._thread = threading.Thread(target=self._feed, name="scene-feeder", daemon=True)
        self._thread.start()

    def _send(self, msg: dict[str, Any]) -> None:
        with self._send_lock:
            self._conn.send(msg)

    def _feed(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                snap = self._snapshot()
                if snap is not None:
                    grid = snap.scene.map
                    if grid is not None:
                        if grid.version == self._map_version:
                            snap.scene.map = replace(grid, image=None)
                        else:
                            self._map_version = grid.version
                    self._send(SceneFrame(snap))
                while self._conn.poll():
                    msg = self._conn.recv()
                    if isinstance(msg, SceneStatus):
                        self._status = msg
            except LoopGone:  # the control loop has stopped (shutdown): nothing more to draw
                return
            except (EOFError, OSError, BrokenPipeError):
                log.error("the scene process went away; the 3D view stops updating")
                return
            except Exception:
                self.dropped += 1
                if self.dropped <= 3:
                    log.exception("scene feed failed")
            next_t += self._period
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t, delay = time.monotonic(), 0.0
            self._stop.wait(delay)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        try:
            if self._conn is not None:
                self._send(Stop())
        except (OSError, BrokenPipeError):
            pass
        if self._proc is not None:
            self._proc.join(5)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2)
        if self._conn is not None:
            self._conn.close()

    def port(self) -> int | None:
        return self._port

    def status(self) -> dict[str, Any]:
        s = self._status
        alive = self._proc is not None and self._proc.is_alive()
        return {"running": alive, "nodes": s.nodes, "frames": s.frames, "errors": s.errors,
                "viser_clients": s.viser_clients, "frame_ms": s.frame_ms or _frame_stats([]),
                "process": True}

    def clear_trails(self) -> None:
        try:
            self._send(ClearTrails())
        except (OSError, BrokenPipeError, AttributeError):
            pass
