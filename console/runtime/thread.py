"""The live console: the control loop in its own thread and event loop, the web app in
uvicorn's. The two meet only through the loop's thread-safe ``snapshot()``/``post()`` and the
teleop gate, so a slow browser or a big JSON reply never delays a tick (docs/design.md §10).
"""

from __future__ import annotations

import asyncio
import gc
import sys
import threading

from console.runtime.loop import ControlLoop
from console.runtime.priority import realtime_priority

SWITCH_INTERVAL = 5e-4
"""Interpreter thread switch interval (s) while the live loop runs."""


class LoopThread:
    """Runs ``ControlLoop.run()`` in a daemon thread with its own asyncio loop, until
    ``duration`` (s), ``until()`` or :meth:`stop`."""

    def __init__(self, loop: ControlLoop, duration: float | None = None, until=None):
        self.loop, self.duration, self.until = loop, duration, until
        self.error: BaseException | None = None
        self.realtime = ""
        """The scheduling the loop thread got (real-time FIFO, or why not)."""
        self._thread = threading.Thread(target=self._main, name="control-loop", daemon=True)

    def _main(self) -> None:
        # Other threads (web server, viser) hand the GIL over at this interval: the default
        # 5 ms would show up directly in the loop's period error.
        sys.setswitchinterval(SWITCH_INTERVAL)
        self.realtime = realtime_priority()
        gc.freeze()  # what exists now never moves: full collections scan only new objects
        try:
            asyncio.run(self.loop.run(duration=self.duration, until=self.until))
        except BaseException as exc:  # reported to the console; the robot was stopped by run()
            self.error = exc

    def start(self) -> LoopThread:
        self._thread.start()
        return self

    def stop(self, timeout: float | None = 5.0) -> None:
        """End the run after the current tick and wait up to ``timeout`` s (None: until the
        loop's shutdown, the recording's close included, is done)."""
        self.loop.stop()
        self._thread.join(timeout)

    def join(self) -> None:
        """Wait for the run to end (Ctrl-C stops the loop first); re-raise its error."""
        try:
            while self._thread.is_alive():
                self._thread.join(0.2)
        except KeyboardInterrupt:
            self.stop()
        if self.error is not None:
            raise self.error

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

