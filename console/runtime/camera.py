"""The head camera in a process of its own (docs/design.md §10.1, §10.5).

The camera renders (simulator, ~15 ms a frame in numpy/OpenCV) or reads and JPEG-encodes (a
UVC device) in a child process, so neither the control loop's interpreter nor the web server's
event loop (which times the operator's heartbeats) ever waits for it. The web process feeds
the simulated camera the loop's latest state (:class:`~console.schema.ipc.CameraState`, a
few floats) and gets JPEGs back; it sends them to the page on ``/ws/camera`` and to the loop's
recording (``/snake/camera``). Nothing of it goes through the tick.

A camera that cannot be opened or stops delivering is reported (``CameraStatus``); the loop
shows DEGRADED, never a stop, and the process keeps trying to reopen it.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from console.runtime.priority import best_effort
from console.schema.ipc import CameraJpeg, CameraSpec, CameraState, CameraStatus, Stop

log = logging.getLogger(__name__)


def make_camera(spec: CameraSpec):
    """The :class:`hardware.camera.Camera` of ``spec``."""
    if spec.kind == "sim":
        from controller.robot import robot_from_dict
        from controller.world.field import field_from_dict
        from hardware.camera.sim import SimCamera
        return SimCamera(field_from_dict(spec.field, source="camera"), robot_from_dict(spec.robot),
                         spec.config)
    if spec.kind == "uvc":
        from hardware.camera.uvc import UvcCamera
        return UvcCamera(spec.config, loop_file=True)
    raise ValueError(f"unknown camera kind {spec.kind!r}")


def _child(conn, spec: CameraSpec) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us
    best_effort()  # the loop and the heartbeats' web process get the CPU first
    import cv2

    from hardware.camera import CameraError

    camera = make_camera(spec)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(spec.config.jpeg_quality)]
    reported: object = object()

    def report(problem: str | None) -> None:
        nonlocal reported
        if problem != reported:
            reported = problem
            conn.send(CameraStatus(problem))

    opened = False
    try:
        while True:
            while conn.poll():
                msg = conn.recv()
                if isinstance(msg, Stop):
                    return
                if isinstance(msg, CameraState) and hasattr(camera, "set_state") and msg.q is not None:
                    camera.set_state(msg.t, msg.q, msg.psi)
            if not opened:
                try:
                    camera.open()
                    opened = True
                except CameraError as exc:
                    report(str(exc))
                    time.sleep(spec.config.reconnect_interval)
                    continue
            frame = camera.read(timeout=0.2)
            status = camera.status
            if frame is None:
                if status != "ok" and not status.startswith("waiting"):
                    report(status)
                continue
            ok, jpeg = cv2.imencode(".jpg", frame.image, params)
            if not ok:
                continue
            report(None)
            wall = time.time() - (time.monotonic() - frame.stamp)
            conn.send(CameraJpeg(jpeg.tobytes(), frame.stamp, wall, frame.seq,
                                 frame.image.shape[1], frame.image.shape[0]))
    except (EOFError, OSError, BrokenPipeError):
        pass
    finally:
        with contextlib.suppress(Exception):
            camera.close()


class CameraProcess:
    """The camera of ``spec`` in a child process (``spawn``).

    ``on_frame(CameraJpeg)`` and ``on_status(problem | None)`` are called from a reader
    thread; ``state()`` gives the loop's latest :class:`CameraState`, polled by a feeder
    thread at the frame rate (simulator: the pose to render) or at 2 Hz (a real camera: only
    whether the loop records).
    """

    def __init__(self, spec: CameraSpec, on_frame: Callable[[CameraJpeg], Any],
                 on_status: Callable[[str | None], Any],
                 state: Callable[[], CameraState | None] | None = None):
        self.spec, self.on_frame, self.on_status, self._state = spec, on_frame, on_status, state
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Any = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._send_lock = threading.Lock()
        self.frames = 0
        self.problem: str | None = None
        self.recording = False
        """Whether the loop records, as of its latest state (frames go to it only then)."""

    def start(self) -> CameraProcess:
        parent, child = self._ctx.Pipe(duplex=True)
        self._proc = self._ctx.Process(target=_child, args=(child, self.spec), daemon=True,
                                       name="snake-console-camera")
        self._proc.start()
        child.close()
        self._conn = parent
        self._threads = [threading.Thread(target=self._read, name="camera-reader", daemon=True)]
        if self._state is not None:  # the loop's state: the sim's pose, the recording flag
            self._threads.append(threading.Thread(target=self._feed, name="camera-feeder",
                                                  daemon=True))
        for t in self._threads:
            t.start()
        return self

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                if not self._conn.poll(0.5):
                    continue
                msg = self._conn.recv()
            except (EOFError, OSError):
                if not self._stop.is_set():
                    self.problem = "the camera process went away"
                    with contextlib.suppress(Exception):  # the loop may be gone too
                        self.on_status(self.problem)
                return
            try:
                if isinstance(msg, CameraJpeg):
                    self.frames += 1
                    self.on_frame(msg)
                elif isinstance(msg, CameraStatus):
                    self.problem = msg.problem
                    self.on_status(msg.problem)
            except Exception:  # a consumer's error must not end the camera
                log.exception("camera frame consumer failed")

    def _feed(self) -> None:
        # the simulated camera: a pose per frame; a real one needs only the recording flag
        period = 1.0 / self.spec.config.fps if self.spec.kind == "sim" else 0.5
        while not self._stop.wait(period):
            try:
                state = self._state()
                if state is not None:
                    self.recording = state.recording
                    if self.spec.kind == "sim":
                        with self._send_lock:
                            self._conn.send(state)
            except (EOFError, OSError, BrokenPipeError):
                return
            except Exception:
                log.debug("camera state not available", exc_info=True)

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(Exception), self._send_lock:
            self._conn.send(Stop())
        for t in self._threads:
            t.join(2.0)
        if self._proc is not None:
            self._proc.join(3.0)
            if self._proc.is_alive():
                self._proc.kill()
        with contextlib.suppress(Exception):
            self._conn.close()
