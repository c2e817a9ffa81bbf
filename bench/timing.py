"""Timing helper shared by the benchmarks."""

from __future__ import annotations

import time

import numpy as np


def median_ms(fn, repeat: int, warmup: int = 1) -> float:
    """Median wall time (ms) of ``fn()`` over ``repeat`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)
