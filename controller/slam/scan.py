"""A laser scan and its beam filter (docs/slam.md): the scan in the laser frame, the drop
reasons of its invalid beams, and the mask of the usable ones (step 1 of ``processor``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LaserScan:
    """One planar scan in the laser frame.

    ranges : shape (N,), m (NaN / inf / 0 allowed: they are dropped and counted).
    angles : shape (N,), rad, beam directions in the laser frame (x forward, CCW positive).
    range_max : sensor's maximum range in m; readings at or beyond it are "no return".
    timestamp : s, the log's own timestamp.
    """

    ranges: np.ndarray
    angles: np.ndarray
    range_max: float = np.inf
    timestamp: float = 0.0


@dataclass
class BeamStats:
    """How many beams of a scan were used and why the others were dropped."""

    total: int = 0
    nan: int = 0
    inf: int = 0
    zero: int = 0
    too_short: int = 0
    too_long: int = 0
    used: int = 0

    @property
    def dropped(self) -> int:
        return self.total - self.used

    def __iadd__(self, other: BeamStats) -> BeamStats:
        for k in ("total", "nan", "inf", "zero", "too_short", "too_long", "used"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        return self


def valid_beams(ranges: np.ndarray, min_dist: float, max_dist: float
                ) -> tuple[np.ndarray, BeamStats]:
    """Mask of usable beams and the counts of each drop reason (each beam counted once).

    A beam is dropped when NaN, ±inf, exactly zero (the usual "no return" code), shorter than
    ``min_dist`` m, or at/beyond ``max_dist`` m.
    """
    r = np.asarray(ranges, dtype=float)
    is_nan = np.isnan(r)
    is_inf = np.isinf(r)
    fin = ~(is_nan | is_inf)
    rf = np.where(fin, r, 0.0)
    is_zero = fin & (rf == 0.0)
    rest = fin & ~is_zero
    short = rest & (rf < min_dist)
    long_ = rest & (rf >= max_dist)
    ok = rest & ~short & ~long_
    stats = BeamStats(total=int(r.size), nan=int(is_nan.sum()), inf=int(is_inf.sum()),
                      zero=int(is_zero.sum()), too_short=int(short.sum()),
                      too_long=int(long_.sum()), used=int(ok.sum()))
    return ok, stats
