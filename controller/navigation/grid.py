"""The SLAM occupancy grid as the head's planning grid (docs/autonomy.md §1).

Input is the map image the SLAM hands out (``console.estimation.slam_pose.map_image``,
ROS OccupancyGrid order): ``image[r, c]`` (uint8, occupancy × 255, 127 = never seen) is the
cell whose lower-left corner is ``origin + (c, r) · resolution`` (map frame, m).

:func:`plan_grid` turns it into a :class:`PlanGrid`: each cell is occupied (p > ``occupied``),
unknown (127) or free; the clearance of a cell is the distance (m) from its centre to the
nearest obstacle cell minus half a cell, computed at the map's resolution by a Euclidean
distance transform (``scipy.ndimage.distance_transform_edt``). A cell is traversable when its
clearance is at least the inflation radius r = body_width / 2 + margin, so a path through
traversable cells keeps the head's centre r from every obstacle. The search then runs on
cells of ``plan_resolution``: a plan cell is traversable only if all of its map cells are and
its clearance is their smallest, so a coarser search never comes closer to an obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

FREE, UNKNOWN, OCCUPIED = 0, 1, 2
"""Cell classes of :attr:`PlanGrid.cls`."""
UNKNOWN_VALUE = 127
"""The map image's value for a cell the SLAM never saw (occupancy 0.5)."""


@dataclass
class PlanGrid:
    """A grid of plan cells (``shape`` (H, W), ``[row, col]`` = ``[y, x]``), map frame.

    Cell (r, c) has its centre at ``origin + ((c + ½), (r + ½)) · resolution``.
    """

    origin: np.ndarray
    """(2,) lower-left corner of cell (0, 0) (m)."""
    resolution: float
    """Cell size (m)."""
    cls: np.ndarray
    """(H, W) uint8: FREE, UNKNOWN or OCCUPIED (occupied if any map cell in it is; else
    unknown if any is; else free)."""
    clearance: np.ndarray
    """(H, W) float: distance (m) from the cell to the nearest obstacle (the smallest over
    its map cells); inf with no obstacle."""
    traversable: np.ndarray
    """(H, W) bool: the head's centre may be in this cell."""
    radius: float
    """Inflation radius r (m) the grid was built with."""
    low: np.ndarray | None = None
    """(H, W) bool or None: the head's centre here would come within r of a point of the
    low layer (link-sensor obstacles the map does not hold, docs/autonomy.md §1.8)."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.cls.shape

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Integer cells (…, 2) as (row, col) of map points (…, 2) (may lie outside)."""
        rc = np.floor((np.asarray(xy, float) - self.origin) / self.resolution).astype(np.int64)
        return rc[..., ::-1]

    def center_of(self, rc: np.ndarray) -> np.ndarray:
        """Map points (…, 2) of the centres of cells (…, 2) given as (row, col)."""
        rc = np.asarray(rc)
        return self.origin + (rc[..., ::-1] + 0.5) * self.resolution

    def inside(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) \
            & (rc[..., 1] < self.shape[1])


def classify(image: np.ndarray, occupied: float = 0.75) -> np.ndarray:
    """Cell classes (H, W) uint8 of a map image (occupancy × 255, 127 unknown)."""
    image = np.asarray(image)
    cls = np.full(image.shape, FREE, np.uint8)
    cls[image == UNKNOWN_VALUE] = UNKNOWN
    cls[image > occupied * 255.0] = OCCUPIED
    return cls


def fill_holes(cls: np.ndarray, max_cells: float) -> None:
    """Mark unknown regions (4-connected) of fewer than ``max_cells`` cells FREE, in place."""
    labels, n = ndimage.label(cls == UNKNOWN)
    if n == 0:
        return
    sizes = np.bincount(labels.ravel())
    small = sizes < max_cells
    small[0] = False
    cls[small[labels]] = FREE


def stamp(shape: tuple[int, int], origin: np.ndarray, resolution: float, points: np.ndarray,
          radius: float) -> np.ndarray:
    """(H, W) bool: the cells whose centre lies within ``radius`` (m) of one of ``points``
    (K, 2) (m), up to half a cell."""
    mask = np.zeros(shape, bool)
    rc = np.floor((np.asarray(points, float) - origin) / resolution).astype(np.int64)[:, ::-1]
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < shape[1])
    mask[rc[inside, 0], rc[inside, 1]] = True
    n = int(np.ceil(radius / resolution))
    if n > 0 and mask.any():
        yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
        mask = ndimage.binary_dilation(mask, structure=np.hypot(yy, xx) <= radius / resolution + 0.5)
    return mask


def clear_ahead(mask: np.ndarray, origin: np.ndarray, resolution: float, rear: np.ndarray,
                head: np.ndarray, radius: float) -> None:
    """Clear, in place, the cells of ``mask`` (H, W) whose centre lies ahead of the line
    through ``rear`` (2,) square to ``head − rear`` and within ``radius`` (m) of ``rear``, plus
    what :func:`stamp` adds to a point's reach (half a cell, and its cell's offset)."""
    forward = head - rear
    norm = float(np.linalg.norm(forward))
    if norm < 1e-9 or not mask.any():
        return
    rows, cols = np.nonzero(mask)
    rel = origin + (np.stack([cols, rows], axis=1) + 0.5) * resolution - rear
    # the stamp reaches radius + half a cell past a point's cell, whose centre may be √½ of
    # a cell from the point: clear all of that, or specks are left at the rim
    reach = radius + (0.5 + np.sqrt(0.5)) * resolution + 1e-9
    ahead = (rel @ (forward / norm) > 0.0) & (np.hypot(rel[:, 0], rel[:, 1]) <= reach)
    mask[rows[ahead], cols[ahead]] = False


def crop_window(image_shape: tuple[int, int], origin: np.ndarray, resolution: float,
                known: np.ndarray, points: list[np.ndarray], pad: float,
                multiple: int) -> tuple[slice, slice]:
    """Rows and columns of the image to search: the known cells and ``points`` (map, m),
    plus ``pad`` (m), clipped to the image and widened to a multiple of ``multiple`` cells."""
    h, w = image_shape
    rows, cols = np.nonzero(known)
    pts = [np.asarray(p, float).reshape(-1, 2) for p in points]
    rc = [np.floor((p - origin) / resolution).astype(np.int64)[:, ::-1] for p in pts]
    if len(rows):
        rc.append(np.array([[rows.min(), cols.min()], [rows.max(), cols.max()]]))
    allrc = np.concatenate(rc) if rc else np.array([[0, 0], [h - 1, w - 1]])
    p = int(np.ceil(pad / resolution))
    r0, c0 = np.maximum(allrc.min(axis=0) - p, 0)
    r1, c1 = np.minimum(allrc.max(axis=0) + p + 1, [h, w])
    r1 = min(h, r0 + multiple * int(np.ceil((r1 - r0) / multiple)))
    c1 = min(w, c0 + multiple * int(np.ceil((c1 - c0) / multiple)))
    return slice(int(r0), int(r1)), slice(int(c0), int(c1))


def plan_grid(image: np.ndarray, origin, resolution: float, radius: float,
              plan_resolution: float | None = None, occupied: float = 0.75,
              unknown: str = "free", window: tuple[slice, slice] | None = None,
              hole_area: float = 0.0, body: np.ndarray | None = None,
              body_radius: float = 0.0, head: np.ndarray | None = None,
              low: np.ndarray | None = None) -> PlanGrid:
    """The planning grid of a map image (see the module docstring).

    Parameters
    ----------
    image : (H, W) uint8 occupancy × 255 (127 unknown); origin : (2,) lower-left corner of
        ``image[0, 0]`` (m); resolution : its cell size (m)
    radius : inflation radius r (m): cells with clearance < r are not traversable
    plan_resolution : cell size of the result (m), rounded to a whole number of map cells
    unknown : how unknown cells count: "free" (traversable, like free cells), "occupied"
        (obstacles, inflated like occupied cells) or "untraversable" (not traversable, but
        not inflated: exploration, whose targets lie at the border of the unknown)
    window : the (rows, cols) of the image to use (default all)
    hole_area : unknown regions smaller than this (m²) count as free: the gaps between
        far laser beams, not unexplored space
    body : (K, 2) points (m) along the robot's trailing links: cells within ``body_radius``
        of them are obstacles too. The head drives only forward (v_t ≥ 0) with its body
        behind it, so a path back through the body is no path (docs/autonomy.md §1.4)
    head : (2,) the head's centre (m), with ``body[0]`` its rear end: the body's obstacle is
        not drawn ahead of the head, in the half-disc of radius ``body_radius`` in front of
        its rear end. The head may always drive ahead; without this, link 2's band covered
        the 0.25 m in front of the head and a goal that near had no path
    low : (L, 2) points (m) of the low layer: the plan cells within ``radius`` of one are
        marked in :attr:`PlanGrid.low` (a cost, not an obstacle)
    """
    image = np.asarray(image)
    origin = np.asarray(origin, float)
    if window is not None:
        image = image[window]
        origin = origin + resolution * np.array([window[1].start or 0, window[0].start or 0])
    cls = classify(image, occupied)
    if hole_area > 0:
        fill_holes(cls, hole_area / resolution ** 2)
    if body is not None and len(body):
        mask = stamp(cls.shape, origin, resolution, body, body_radius)
        if head is not None:
            clear_ahead(mask, origin, resolution, np.asarray(body[0], float),
                        np.asarray(head, float), body_radius)
        cls[mask] = OCCUPIED
    if unknown not in ("free", "occupied", "untraversable"):
        raise ValueError(f"unknown must be free, occupied or untraversable, got {unknown!r}")
    obstacle = cls == OCCUPIED
    if unknown == "occupied":
        obstacle = obstacle | (cls == UNKNOWN)
    f = max(1, int(round((plan_resolution or resolution) / resolution)))
    clearance = _clearance(obstacle, resolution, f)
    if f > 1:
        h, w = image.shape
        H, W = -(-h // f), -(-w // f)
        cls_p = np.full((H * f, W * f), OCCUPIED, np.uint8)  # outside the map: blocked
        cls_p[:h, :w] = cls
        cls = cls_p.reshape(H, f, W, f).max(axis=(1, 3))  # OCCUPIED > UNKNOWN > FREE
    traversable = clearance >= radius
    if unknown != "free":
        traversable &= cls == FREE
    near_low = None
    if low is not None and len(low):  # measured like the map's obstacles: at cell centres
        near_low = _clearance(stamp(image.shape, origin, resolution, low, 0.0), resolution,
                              f) < radius
    return PlanGrid(origin=origin, resolution=resolution * f, cls=cls, clearance=clearance,
                    traversable=traversable, radius=float(radius), low=near_low)


def _clearance(obstacle: np.ndarray, resolution: float, f: int) -> np.ndarray:
    """Clearance (m) at the centre of every plan cell of f × f map cells: the distance to the
    nearest obstacle cell's centre less half a map cell (the obstacle may fill its cell to
    the edge). ``obstacle`` (h, w) bool at the map's ``resolution``; the result has
    (⌈h/f⌉, ⌈w/f⌉) cells, 0 for a plan cell that reaches past the map's edge, inf with no
    obstacle at all.

    The nearest obstacle cell of each map cell comes from one Euclidean distance transform
    (``scipy.ndimage.distance_transform_edt`` with its indices); a plan cell's centre takes
    the nearest of its f² map cells' nearest obstacles, measured from the centre itself. So
    the clearance is the plan cell centre's own, within about a map cell of the exact
    distance to the nearest obstacle cell. Taking the smallest of the f² map cells'
    clearances instead (a coarse cell "never comes closer") made every plan cell up to
    (f − 1)/2 map cells more cautious than its centre: with 0.05 m plan cells on a 0.025 m
    map, a passage the head passes with 0.03 m beside it had no plan (docs/autonomy.md §8.2).
    """
    h, w = obstacle.shape
    H, W = -(-h // f), -(-w // f)
    if not obstacle.any():
        out = np.full((H, W), np.inf)
        if f > 1 and (h % f or w % f):
            out[-1 if h % f else H:, :] = 0.0
            out[:, -1 if w % f else W:] = 0.0
        return out
    if f == 1:
        clearance = ndimage.distance_transform_edt(~obstacle) * resolution - resolution / 2
        clearance[obstacle] = 0.0
        return clearance
    _, near = ndimage.distance_transform_edt(~obstacle, return_indices=True)  # (2, h, w)
    pad = np.full((2, H * f, W * f), -10 ** 6, np.int64)  # outside the map: far away, masked
    pad[:, :h, :w] = near
    near = pad.reshape(2, H, f, W, f)
    dr = near[0] - (np.arange(H) * f + (f - 1) / 2)[:, None, None, None]
    dc = near[1] - (np.arange(W) * f + (f - 1) / 2)[None, None, :, None]
    d = np.sqrt(dr ** 2 + dc ** 2).min(axis=(1, 3)) * resolution - resolution / 2
    clearance = np.maximum(d, 0.0)
    outside = np.zeros((H * f, W * f), bool)
    outside[h:, :] = True
    outside[:, w:] = True
    clearance[outside.reshape(H, f, W, f).any(axis=(1, 3))] = 0.0
    return clearance
