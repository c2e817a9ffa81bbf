"""Process and thread priorities (docs/design.md §10.1).

The control loop's thread asks for real-time scheduling; the processes whose work is best
effort (the 3D scene, the head camera) lower their own priority, so on a robot computer
whose cores are all busy the loop and the web process, which receives the operator's
heartbeats, get the CPU first. Lowering one's own priority needs no permission.
"""

from __future__ import annotations

import os

RT_PRIORITY = 50
"""SCHED_FIFO priority of the control-loop thread when the OS allows it (root or CAP_SYS_NICE)."""

BEST_EFFORT_NICE = 10
"""Niceness the best-effort processes add to their own (Linux: 0 normal, 19 lowest)."""


def realtime_priority() -> str:
    """Give the calling thread real-time (SCHED_FIFO) priority, as robot control loops run;
    without the permission the loop runs at normal priority and says so."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))  # 0: this thread
        return f"SCHED_FIFO {RT_PRIORITY}"
    except (AttributeError, PermissionError, OSError) as exc:
        return f"normal priority ({exc.__class__.__name__}: no real-time scheduling)"


def best_effort() -> int | None:
    """Lower the calling process's priority by :data:`BEST_EFFORT_NICE`; its new niceness,
    or None where the OS has no ``nice`` (or ``SNAKE_NO_NICE`` is set in the environment, to
    measure what the lower priority buys: ``bench/page_bench.py``)."""
    if os.environ.get("SNAKE_NO_NICE"):
        return None
    try:
        return os.nice(BEST_EFFORT_NICE)
    except (AttributeError, OSError):
        return None
