"""Obstacle points and nearest-distance queries for the cost V_o (paper eq. 9).

Obstacles enter as an (N, 2) array of points in the map frame (m). d_i is the distance from
the link center p_i to the nearest point.

Why a k-d tree (scipy.spatial.cKDTree) and not a distance field: the points change every
control tick (link sensors at 30 Hz, moving obstacles, the SLAM map growing), so the index
must be cheap to rebuild (O(N log N), about 2 ms for 10k points) and exact, with no grid
resolution in d_i. A distance field is faster to query but needs a grid over the whole
area and a rebuild of O(cells) on every change, and it quantises d_i and its gradient at
the cell size: with d_0 = 0.3 m and a 0.025 m map cell that is an 8 % error on f(d). One
mode selection asks for about 20k nearest points (219 modes × 11 samples × 8 links), which
the tree answers in a few milliseconds.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class ObstacleIndex:
    """Nearest-point queries over a fixed set of obstacle points ``points_map`` (N, 2) (m)."""

    def __init__(self, points_map: np.ndarray | None):
        pts = np.zeros((0, 2)) if points_map is None else np.asarray(points_map, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"obstacle points must have shape (N, 2), got {pts.shape}")
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        self.points_map = pts
        self._tree = cKDTree(pts) if len(pts) else None
        # cKDTree reports a miss as index N: one extra NaN row turns misses into NaN points.
        self._lookup = np.concatenate([pts, np.full((1, 2), np.nan)])

    def __len__(self) -> int:
        return len(self.points_map)

    def nearest(self, p: np.ndarray, max_distance: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Distances and nearest points for query points p (..., 2).

        Returns ``d`` (...) in m and ``o`` (..., 2). Where no point lies within
        ``max_distance`` (or there are no points, or p is not finite) ``d`` is inf and ``o``
        is NaN.
        """
        p = np.asarray(p, dtype=float)
        if self._tree is None:
            return np.full(p.shape[:-1], np.inf), np.full(p.shape, np.nan)
        flat = p.reshape(-1, 2)
        if np.isfinite(flat).all():
            d, idx = self._tree.query(flat, k=1, distance_upper_bound=max_distance)
        else:
            ok = np.isfinite(flat).all(axis=1)
            d = np.full(len(flat), np.inf)
            idx = np.full(len(flat), len(self.points_map))
            if ok.any():
                d[ok], idx[ok] = self._tree.query(flat[ok], k=1, distance_upper_bound=max_distance)
        return d.reshape(p.shape[:-1]), self._lookup[idx].reshape(p.shape)
