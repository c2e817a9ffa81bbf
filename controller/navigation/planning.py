"""The head's plan as one function of its inputs (docs/autonomy.md §1): the SLAM map as the
planner reads it, the trailing links as points, and :func:`plan_job`, which builds the
planning grid (the low layer's points stamped in) and searches it. A plain function of
plain arguments, so that it can run in a worker process (``console/operator/autonomy.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import UNKNOWN_VALUE, crop_window, plan_grid
from .low_layer import stamp_image
from .params import NavParams
from .planner import Plan, plan_to_frontier, plan_to_goal


@dataclass(frozen=True)
class MapInput:
    """The SLAM map as the planner reads it (see :mod:`controller.navigation.grid`)."""

    image: np.ndarray
    """(H, W) uint8 occupancy × 255, 127 unknown; ``image[r, c]`` at origin + (c, r)·res."""
    origin: np.ndarray
    """(2,) lower-left corner of ``image[0, 0]`` (m, map frame)."""
    resolution: float
    version: int


def plan_job(kind: str, m: MapInput, start: np.ndarray, goal: np.ndarray | None,
             tolerance: float, radius: float, p: NavParams,
             exclude: np.ndarray | None = None, body: np.ndarray | None = None,
             body_radius: float = 0.0, snap: float = 0.3, low: np.ndarray | None = None,
             low_hard: np.ndarray | None = None) -> Plan:
    """Build the planning grid of map ``m`` and plan from ``start`` (2,) to ``goal`` (kind
    "goal") or to the nearest reachable frontier (kind "explore"); ``body`` (K, 2) points
    along the trailing links, an obstacle of ``body_radius`` (m) for the plan; the path may
    start up to ``snap`` (m) from ``start`` when the head itself is too near an obstacle (its
    own body); ``low`` (L, 2) obstacle points the map does not hold (:mod:`.low_layer`), and
    of those ``low_hard`` (H, 2), seen from so near that they lie where their obstacle is.

    With low points, two tries (docs/autonomy.md §1.8): first every point of ``low`` is an
    obstacle, like an occupied map cell (each says an obstacle lies within its spread of it);
    then only ``low_hard`` are, and the other points are costly cells (``low_cost``): a far
    point may lie in free space (a cone's point is on its axis), and a passage the far points
    close may be open. The first try's plan is kept unless it has none, or unless it runs
    through more unknown cells than the second's (by more than a plan cell): a detour into
    space the map has never seen is no better evidence of a way than a passage that only far
    points close (the pipes of §5.2 led the head out through an unread glass wall). A plain
    function of its arguments, so that it can run in a worker process."""
    if low is None or not len(low):
        return _plan_stamped(kind, m, start, goal, tolerance, radius, p, exclude, body,
                             body_radius, snap, None, None)
    first = _plan_stamped(kind, m, start, goal, tolerance, radius, p, exclude, body,
                          body_radius, snap, None, low)
    if (first.ok and kind != "goal") or (low_hard is not None and len(low_hard) >= len(low)):
        return first  # exploration moves through seen cells only; no far point: one try
    second = _plan_stamped(kind, m, start, goal, tolerance, radius, p, exclude, body,
                           body_radius, snap, low, low_hard)
    plan = first if first.ok and (not second.ok or unknown_length(m, first.path)
                                  <= unknown_length(m, second.path) + p.plan_resolution) \
        else second
    plan.duration = first.duration + second.duration
    return plan


def unknown_length(m: MapInput, path: np.ndarray, step: float | None = None) -> float:
    """Length (m) of the polyline ``path`` (M, 2) (map frame) that runs through cells of
    ``m`` the map has never seen (or outside it), sampled every ``step`` (default half a map
    cell)."""
    if len(path) < 2:
        return 0.0
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0.0:
        return 0.0
    n = max(1, int(np.ceil(cum[-1] / (step or 0.5 * m.resolution))))
    s = (np.arange(n) + 0.5) * (cum[-1] / n)  # the midpoints of n equal pieces
    pts = np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=1)
    rc = np.floor((pts - m.origin) / m.resolution).astype(np.int64)
    h, w = m.image.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < w) & (rc[:, 1] >= 0) & (rc[:, 1] < h)
    unseen = np.ones(n, bool)
    unseen[inside] = m.image[rc[inside, 1], rc[inside, 0]] == UNKNOWN_VALUE
    return float(unseen.mean() * cum[-1])


def _plan_stamped(kind: str, m: MapInput, start: np.ndarray, goal: np.ndarray | None,
                  tolerance: float, radius: float, p: NavParams, exclude: np.ndarray | None,
                  body: np.ndarray | None, body_radius: float, snap: float,
                  low: np.ndarray | None, hard: np.ndarray | None) -> Plan:
    """One plan with the points ``hard`` (H, 2) stamped into the map as occupied cells and
    the cells near ``low`` (L, 2) costly; the map's own cells decide when the coarse search
    finds nothing."""
    if hard is not None and len(hard):
        m = MapInput(stamp_image(m.image, m.origin, m.resolution, hard), m.origin,
                     m.resolution, m.version)
    plan = _plan_once(kind, m, start, goal, tolerance, radius, p, exclude, body, body_radius,
                      snap, p.plan_resolution, low)
    if kind == "goal" and not plan.ok and p.plan_resolution > 1.5 * m.resolution:
        # The coarse cells only speed the search up: a passage whose free band for the head's
        # centre is narrower than about one coarse cell has no coarse path. The map's own
        # cells decide (docs/autonomy.md §1.2).
        fine = _plan_once(kind, m, start, goal, tolerance, radius, p, exclude, body,
                          body_radius, snap, m.resolution, low)
        fine.duration += plan.duration
        return fine if fine.ok else plan
    return plan


def _plan_once(kind: str, m: MapInput, start: np.ndarray, goal: np.ndarray | None,
               tolerance: float, radius: float, p: NavParams, exclude: np.ndarray | None,
               body: np.ndarray | None, body_radius: float, snap: float,
               plan_resolution: float, low: np.ndarray | None) -> Plan:
    f = max(1, int(round(plan_resolution / m.resolution)))
    known = m.image != UNKNOWN_VALUE
    points = [start] + ([goal] if goal is not None else [])
    # exploration needs only the known cells and the unknown ones just beside them
    window = crop_window(m.image.shape, m.origin, m.resolution, known, points,
                         2 * plan_resolution if kind == "explore" else p.pad, f)
    unknown = "untraversable" if kind == "explore" else p.unknown
    grid = plan_grid(m.image, m.origin, m.resolution, radius, plan_resolution, p.occupied,
                     unknown, window, hole_area=p.unknown_min_area, body=body,
                     body_radius=body_radius, head=start, low=low)
    if kind == "explore":
        return plan_to_frontier(grid, start, p.frontier_min_size, p.clearance_soft,
                                p.clearance_weight, exclude=exclude, snap=snap,
                                low_cost=p.low_cost)
    return plan_to_goal(grid, start, goal, tolerance, p.clearance_soft, p.clearance_weight,
                        p.unknown_cost if p.unknown == "free" else 0.0, snap=snap,
                        low_cost=p.low_cost)

def body_points(q: np.ndarray, l: float, step: float = 0.0125) -> np.ndarray:
    """(K, 2) points (m, map frame) every ``step`` along the centre lines of links 2..n of
    configuration ``q`` (docs/design.md §1: link i runs from p_i − l e_i to p_i + l e_i)."""
    from controller.kinematics import link_angles, link_centers

    theta = link_angles(q)
    p = link_centers(q, l, theta)[1:]
    e = np.stack([np.cos(theta), np.sin(theta)], axis=1)[1:] * l
    u = np.linspace(-1.0, 1.0, max(2, int(np.ceil(2 * l / step)) + 1))
    return (p[:, None, :] + u[None, :, None] * e[:, None, :]).reshape(-1, 2)


def link_poses(q: np.ndarray, l: float) -> np.ndarray:
    """(n − 1, 3) poses [x_i, y_i, θ_i] (m, rad, map frame) of links 2..n of configuration
    ``q``: each link's centre and heading, for :mod:`.body_guard`."""
    from controller.kinematics import link_angles, link_centers

    theta = link_angles(q)
    return np.column_stack([link_centers(q, l, theta)[1:], theta[1:]])
