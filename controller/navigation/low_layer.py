"""Obstacles the laser cannot map, from the link range sensors, for the plan (docs/autonomy.md §1.8).

The SLAM map holds what the laser sees at its plane (0.08 m); a box lower than that, or a
glass pane, is free space on the map, and a plan on the map alone drives the head into it.
The link range sensors (0.03 m, case 1 of the paper) do see it. :class:`LowObstacles` keeps
their points that the map does not explain: a sensed point becomes part of this layer when
no map cell within ``explained`` (m) of it is more likely occupied than free, and leaves it
when the map comes to explain it (:meth:`LowObstacles.forget_explained`: a wall first sensed
where the laser had not looked; a glass pane, which the laser never maps, stays). A point
the laser explains stays the map's business: the map also forgets it when
the obstacle moves away (the laser sees through where it was), which this layer could not
(a single ray rarely crosses the same place again). So a moving box, which is tall, leaves
the layer as soon as the laser maps it, and a low box, which the laser never sees, stays.

A link sensor is a cone (the VL53L0X's 25°), and its point is placed on the cone's axis at
the range read, so a point may lie up to range × sin(half-angle) beside the obstacle it
came from (0.09 m at 0.4 m): seen from aside, a low box smears across the passage. Every
reading also says that its cone holds nothing nearer than its range, so a point of the layer
that lies inside a later reading's cone, nearer than that reading's range less its noise,
is in free space and leaves the layer (:meth:`LowObstacles.clear_seen_free`), the way an
occupancy grid clears the cells a beam passes through.

The layer is a set of cells of ``resolution`` (m) in the map frame, each holding the first
point that fell in it; the plan makes the cells within r of them costly
(``NavParams.low_cost``, :attr:`~controller.navigation.grid.PlanGrid.low`). The SLAM map
itself is left alone: it must stay the laser's for the scan matcher.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reading:
    """One reading of the link range sensors in the map frame: S sensors."""

    origins: np.ndarray
    """(S, 2) the sensors' positions (m)."""
    directions: np.ndarray
    """(S, 2) unit directions of their cone axes."""
    ranges: np.ndarray
    """(S,) ranges read (m); NaN for no return (which proves nothing)."""
    half_angle: float
    """Half-angle of every cone (rad)."""
    slack: np.ndarray
    """(S,) how much nearer than its range a point must be to count as seen free (m): the
    range noise and a cell."""


class LowObstacles:
    """Link-sensor points (map frame, m) that the SLAM map does not explain (module docstring).

    Parameters
    ----------
    resolution : cell size (m) of the layer (points closer than this are one)
    explained : a point with a map cell within this (m) that the laser has seen as more
        likely occupied than free (occupancy above ``occupied``) is the map's
    occupied : occupancy above which a map cell explains a point: 0.5, any evidence of an
        obstacle (a wall the laser has just begun to map is not yet above the planner's
        0.75, and it is still the laser's)
    """

    def __init__(self, resolution: float = 0.0125, explained: float = 0.05,
                 occupied: float = 0.5):
        self.resolution, self.explained, self.occupied = resolution, explained, occupied
        self._cells: dict[tuple[int, int], np.ndarray] = {}
        self._points = np.zeros((0, 2))

    def __len__(self) -> int:
        return len(self._cells)

    @property
    def points(self) -> np.ndarray:
        """(K, 2) the layer's points (m, map frame)."""
        return self._points

    def clear_seen_free(self, reading: Reading) -> int:
        """Remove the points that lie inside a cone of ``reading`` nearer than its range
        less its slack; returns how many left."""
        if not self._cells:
            return 0
        ok = np.isfinite(reading.ranges)
        if not ok.any():
            return 0
        o, u = reading.origins[ok], reading.directions[ok]
        reach = reading.ranges[ok] - reading.slack[ok]
        v = self._points[:, None, :] - o[None]  # (K, S, 2)
        d = np.hypot(v[..., 0], v[..., 1])
        inside = np.einsum("ksd,sd->ks", v, u) >= np.cos(reading.half_angle) * d
        free = np.any(inside & (d < reach[None]), axis=1)
        if not free.any():
            return 0
        keys = list(self._cells)
        for k in np.flatnonzero(free):
            del self._cells[keys[k]]
        self._points = np.array(list(self._cells.values())).reshape(-1, 2)
        return int(free.sum())

    def forget_explained(self, image: np.ndarray, origin: np.ndarray,
                         map_resolution: float) -> int:
        """Remove the points the map now explains (it has mapped the obstacle since: a wall
        first sensed in the laser's blind sector); returns how many left."""
        if not self._cells:
            return 0
        keep = unexplained(self._points, image, origin, map_resolution, self.explained,
                           self.occupied)
        if keep.all():
            return 0
        keys = list(self._cells)
        for k in np.flatnonzero(~keep):
            del self._cells[keys[k]]
        self._points = np.array(list(self._cells.values())).reshape(-1, 2)
        return int((~keep).sum())

    def clear(self) -> None:
        self._cells.clear()
        self._points = np.zeros((0, 2))

    def add(self, sensed: np.ndarray, image: np.ndarray, origin: np.ndarray,
            map_resolution: float) -> np.ndarray:
        """Add the points of ``sensed`` (K, 2) (m) that the map (``image`` (H, W) occupancy
        × 255, 127 unknown, lower-left corner ``origin`` (2,), cells of ``map_resolution``)
        does not explain. Returns the (N, 2) points that are new to the layer."""
        sensed = np.asarray(sensed, float).reshape(-1, 2)
        sensed = sensed[np.all(np.isfinite(sensed), axis=1)]
        if not len(sensed):
            return np.zeros((0, 2))
        keys = np.floor(sensed / self.resolution).astype(np.int64)
        new = np.array([tuple(k) not in self._cells for k in keys], bool)
        if not new.any():
            return np.zeros((0, 2))
        cand, ckeys = sensed[new], keys[new]
        keep = unexplained(cand, image, origin, map_resolution, self.explained, self.occupied)
        added = []
        for p, k in zip(cand[keep], ckeys[keep], strict=True):
            key = (int(k[0]), int(k[1]))
            if key not in self._cells:
                self._cells[key] = p
                added.append(p)
        if added:
            self._points = np.array(list(self._cells.values()))
        return np.array(added).reshape(-1, 2)


def unexplained(points: np.ndarray, image: np.ndarray, origin: np.ndarray, resolution: float,
                explained: float, occupied: float) -> np.ndarray:
    """(K,) bool: no occupied map cell's centre lies within ``explained`` + half a cell of
    each point (K, 2) (m): the laser does not see the obstacle the point lies on."""
    image = np.asarray(image)
    h, w = image.shape
    rc = np.floor((points - origin) / resolution).astype(np.int64)[:, ::-1]
    ok = np.ones(len(points), bool)
    n = int(np.ceil(explained / resolution))
    reach = explained + 0.5 * resolution
    for dr in range(-n, n + 1):
        for dc in range(-n, n + 1):
            if np.hypot(dr, dc) * resolution > reach:
                continue
            r, c = rc[:, 0] + dr, rc[:, 1] + dc
            there = ok & (r >= 0) & (r < h) & (c >= 0) & (c < w)
            hit = np.zeros(len(points), bool)
            hit[there] = image[r[there], c[there]] > occupied * 255.0
            ok &= ~hit
    return ok

