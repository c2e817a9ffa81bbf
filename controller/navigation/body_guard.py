"""The head slows while a trailing link closes on an obstacle (docs/autonomy.md §2.1).

The paper leaves the body to the controller: the redundancy term (I − B̃†B̃)αη of eq. (9)
pushes the links away from obstacles, but only in the null space of the head's motion. A head
that drives on at full speed can pull a link into an obstacle faster than that term moves it
off (generated field rubble-107, §8.14: link 6's wheel on a crate, its clearance closing 0.03
m per second of driving while the head went on at 0.05 m/s). MoveIt Servo's answer for arms
(its collision check scales the command down as the robot nears a collision) fits here, with
one change: the scale follows the *closing* of each link, not its distance, so a link that
runs along a wall at a steady 2 cm does not slow the head, and a link that the redundancy is
pushing off (its clearance opening) does not either.

For each link i = 2..n, c_i is the distance (m) from its rectangle (2l × body_width) to the
nearest obstacle point, and k_i ≥ 0 how fast it has been closing per metre of head travel
(the head's centre path plus l times its turn, m): the last change of c_i over the last
``window`` m of travel. Driving on, link i reaches the margin m_g after (c_i − m_g) / k_i m, and
the head's command is scaled by

    s = clip(min_i (c_i − m_g) / (k_i · reach), 0, 1),    reach = speed · horizon,

the same distance the head's own check looks ahead (docs/autonomy.md §2). At s = 0 the head
stands and the redundancy alone moves the body: a link whose clearance opens while the head
stands has k_i = 0 again, and the head drives on. A link that the redundancy cannot move would
keep the head standing for good: after ``hold`` s of holding (the navigator's
``blocked_timeout``) the guard stands aside for ``reach`` m of travel, then guards again (a
link passing a bend closes and then opens; one that does not may touch).

Off by default (``[navigation] body_guard``): measured on the generated fields it keeps every
run's first contact off the trailing links but ends more runs ``blocked`` or ``stuck``
(docs/autonomy.md §8.14).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from controller.kinematics import wrap_angle

from .local_check import rect_distance


@dataclass(frozen=True)
class GuardResult:
    """The body guard's verdict for one step (SI)."""

    scale: float
    """Factor (0..1) for the head's command."""
    link: int | None
    """The link (2..n) nearest its margin at its closing rate, or None when none closes."""
    clearance: float
    """That link's clearance c_i (m), or the smallest over the links when none closes."""
    closing: float
    """That link's closing rate k_i (m of clearance per m of head travel)."""
    yielding: bool = False
    """The guard stands aside: it held the head for ``hold`` s and the body did not open, so
    the head drives on for ``reach`` m at the check's command."""


def link_clearances(links: np.ndarray, points: np.ndarray, half_length: float,
                    half_width: float, reach: float, tree: cKDTree | None = None) -> np.ndarray:
    """(L,) distance (m) from each link's rectangle (poses (L, 3): centre, heading θ_i) to
    the nearest of ``points`` (P, 2) within ``reach`` (m) of its centre; inf with none."""
    links = np.asarray(links, float).reshape(-1, 3)
    pts = np.asarray(points, float).reshape(-1, 2)
    out = np.full(len(links), np.inf)
    if not len(pts) or not len(links):
        return out
    tree = tree if tree is not None else cKDTree(pts)
    near = tree.query_ball_point(links[:, :2], reach + np.hypot(half_length, half_width))
    for i, idx in enumerate(near):
        if idx:
            out[i] = float(rect_distance(links[i], pts[idx], half_length, half_width).min())
    return out


class BodyGuard:
    """Scales the head's command while a trailing link closes on an obstacle (module
    docstring).

    Parameters
    ----------
    half_length, half_width : a link's rectangle (l, body_width / 2) (m)
    margin : the clearance m_g (m) a link may close to: the head's ``check_margin``
    reach : head travel (m) over which a closing link slows the head: ``speed · horizon``
    window : head travel (m) over which the closing rate is measured
    hold : after holding the head this long (s) it stands aside for ``reach`` m of travel
        (0: it never does)
    """

    def __init__(self, half_length: float, half_width: float, margin: float, reach: float,
                 window: float = 0.01, hold: float = 0.0):
        self.half_length, self.half_width = float(half_length), float(half_width)
        self.margin, self.reach, self.window = float(margin), float(reach), float(window)
        self.hold = float(hold)
        self.reset()

    def reset(self) -> None:
        self._travel = 0.0
        self._w: np.ndarray | None = None
        self._ref: tuple[float, np.ndarray] | None = None
        self._k: np.ndarray | None = None
        self._held_since: float | None = None
        self._yield_until = -np.inf

    def update(self, w: np.ndarray, links: np.ndarray, points: np.ndarray,
               tree: cKDTree | None = None, t: float = 0.0) -> GuardResult:
        """One step at time ``t`` (s): head pose ``w`` (3,), the trailing links' poses (L, 3)
        and the obstacle points (P, 2) (map frame, m)."""
        w = np.asarray(w, float)
        if self._w is not None:
            self._travel += float(np.hypot(*(w[:2] - self._w[:2]))
                                  + self.half_length * abs(wrap_angle(w[2] - self._w[2])))
        self._w = w.copy()
        c = link_clearances(links, points, self.half_length, self.half_width,
                            self.reach + self.margin, tree)
        if self._k is None or len(self._k) != len(c):
            self._k, self._ref = np.zeros(len(c)), (self._travel, c)
        travel0, c0 = self._ref
        moved = self._travel - travel0
        both = np.isfinite(c) & np.isfinite(c0)
        opened = both & (c > c0)
        # standing still, only an opening clearance says something: the redundancy moved it
        self._k[opened] = 0.0
        if moved >= self.window:
            k = np.zeros(len(c))
            k[both] = np.maximum(c0[both] - c[both], 0.0) / moved
            self._k = k
            self._ref = (self._travel, c)
        elif opened.any() or not both.all():
            self._ref = (travel0, np.where(both & ~opened, c0, c))
        g = self._verdict(c)
        if self._travel < self._yield_until:
            return GuardResult(1.0, g.link, g.clearance, g.closing, yielding=True)
        if g.scale > 0.0:
            self._held_since = None
        elif self._held_since is None:
            self._held_since = t
        elif self.hold > 0.0 and t - self._held_since >= self.hold:
            self._held_since, self._yield_until = None, self._travel + self.reach
            return GuardResult(1.0, g.link, g.clearance, g.closing, yielding=True)
        return g

    def _verdict(self, c: np.ndarray) -> GuardResult:
        k = self._k
        closing = np.isfinite(c) & (k > 0)
        if not closing.any():
            i = int(np.argmin(c)) if len(c) else -1
            return GuardResult(1.0, None, float(c[i]) if i >= 0 else float("inf"), 0.0)
        room = np.where(closing, (c - self.margin) / np.where(closing, k, 1.0), np.inf)
        i = int(np.argmin(room))
        scale = float(np.clip(room[i] / self.reach, 0.0, 1.0))
        return GuardResult(scale, i + 2, float(c[i]), float(k[i]))
