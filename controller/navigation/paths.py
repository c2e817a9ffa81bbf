"""Geometry of a path against points and the map (docs/autonomy.md §3.3): how far points lie
from a polyline, whether the map now blocks one, how much of the map is seen."""

from __future__ import annotations

import numpy as np

from .grid import UNKNOWN_VALUE
from .planning import MapInput


def distance_to_path(xy: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(K,) distance (m) from points (K, 2) to the polyline ``path`` (M, 2)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(path) == 1:
        return np.linalg.norm(xy - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    s = np.clip(np.einsum("kmd,md->km", xy[:, None] - a[None], ab) / L2, 0.0, 1.0)
    near = a[None] + s[..., None] * ab[None]
    return np.min(np.linalg.norm(xy[:, None] - near, axis=2), axis=1)


def path_blocked(m: MapInput, path: np.ndarray, radius: float, occupied: float) -> bool:
    """True when an occupied cell of ``m`` lies nearer than ``radius`` − half a cell to the
    polyline ``path`` (the map changed along it)."""
    if len(path) == 0:
        return False
    lo = np.floor((path.min(axis=0) - radius - m.origin) / m.resolution).astype(int)
    hi = np.ceil((path.max(axis=0) + radius - m.origin) / m.resolution).astype(int) + 1
    h, w = m.image.shape
    c0, r0 = np.maximum(lo, 0)
    c1, r1 = min(hi[0], w), min(hi[1], h)
    if c0 >= c1 or r0 >= r1:
        return False
    rows, cols = np.nonzero(m.image[r0:r1, c0:c1] > occupied * 255.0)
    if len(rows) == 0:
        return False
    cells = m.origin + (np.stack([cols + c0, rows + r0], axis=1) + 0.5) * m.resolution
    return bool(np.any(distance_to_path(cells, path) < radius - 0.5 * m.resolution))


def mapped_area(m: MapInput) -> float:
    """Area (m²) of the cells the map has seen."""
    return float(np.count_nonzero(m.image != UNKNOWN_VALUE)) * m.resolution ** 2
