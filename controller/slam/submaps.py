"""Submaps: small local occupancy maps of consecutive scans (docs/slam.md, "Loop closure").

One job: build and hold the submaps that loop closure matches new scans against. A submap is
a multi-resolution log-odds map (``grid.MultiResolutionMap``, the same cell rules as the main
map) in the frame of its **anchor**, the pose-graph node of its first scan: its scans are
ray-cast at their poses relative to the anchor as the front end (``SlamProcessor``) estimated
them. Over a few metres the front end is consistent, so a submap is treated as rigid; the
pose graph moves submaps, not cells (Hess, Kohler, Rapp, Andor, "Real-Time Loop Closure in
2D LIDAR SLAM", ICRA 2016, §IV–V: submaps of a fixed number of scans, loop constraints
between a scan and a finished submap). A submap is *finished* after ``scans`` insertions; only
finished submaps are searched, and the live one is not (its scans are already in the front
end's map).

Memory: a finished submap keeps its levels (float32 log-odds and occupancy and the int32
update stamps, 12 bytes a cell); with the MIT settings (0.05 m, 768 cells, 3 levels) that is
9 MB a submap.

Frames: ``pose_submap`` is a pose in the submap frame (x m, y m, θ rad), the anchor at the
origin with heading 0; ``points_base`` are scan end points in the base frame (m, (N, 2)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .grid import GridLevel, LogOddsRules, MultiResolutionMap
from .interp import interpolate
from .se2 import relative


@dataclass(frozen=True)
class SubmapConfig:
    """Submap geometry.

    scans : scans inserted before a submap is finished.
    resolution : finest cell size, m.
    size : cells per side of the finest level (a square centred on the anchor).
    levels : resolution levels (cell ``resolution · 2^i``).
    max_range : end points farther than this from the laser are not inserted, m (the map must
        hold them: keep ``max_range`` below half the map's extent minus the path of a submap).
    """

    scans: int = 30
    resolution: float = 0.05
    size: int = 768
    levels: int = 3
    max_range: float = 16.0


@dataclass
class Submap:
    """One submap (see the module docstring).

    anchor : pose-graph node whose pose is the submap frame.
    anchor_local : the front end's pose of the anchor (map frame of the front end), the frame
        the inserted scans' front-end poses are taken relative to.
    nodes : pose-graph nodes inserted, in order.
    """

    anchor: int
    anchor_local: np.ndarray
    config: SubmapConfig
    rules: LogOddsRules = field(default_factory=LogOddsRules)
    nodes: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        c = self.config
        self.map = MultiResolutionMap(c.resolution, c.size, c.levels, (0.0, 0.0), self.rules)

    @property
    def finished(self) -> bool:
        return len(self.nodes) >= self.config.scans

    def insert(self, node: int, pose_submap: np.ndarray, points_base: np.ndarray,
               laser_pose_base: np.ndarray) -> None:
        """Ray-cast one scan seen from ``pose_submap`` into every level."""
        pose = np.asarray(pose_submap, dtype=float)
        laser = np.asarray(laser_pose_base, dtype=float)
        pts = np.asarray(points_base, dtype=float)
        keep = np.hypot(pts[:, 0] - laser[0], pts[:, 1] - laser[1]) <= self.config.max_range
        ends = transform_points(pose, pts[keep])
        origin = transform_points(pose, laser[None, :2])[0]
        self.map.update_by_scan(origin, ends)
        self.nodes.append(int(node))


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) given in the frame of ``pose`` (x, y, θ), expressed in the pose's parent
    frame."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.column_stack((c * points[:, 0] - s * points[:, 1] + pose[0],
                            s * points[:, 0] + c * points[:, 1] + pose[1]))


def overlap_fit(level: GridLevel, pose: np.ndarray, points_base: np.ndarray,
                laser_pose_base: np.ndarray, unknown_band: float = 0.02
                ) -> tuple[float, float, bool]:
    """(overlap, fit, inside) of a scan at ``pose`` (the level's frame): ``overlap`` the
    fraction of the end points that land on cells the submap has seen (|M − 0.5| >
    ``unknown_band``), ``fit`` the fraction of those on occupied cells (M > 0.5), ``inside``
    whether the laser itself stands on a free cell of the submap.

    The fit test of ``processor.py`` counts every point; a submap covers a few metres of a
    building, so a scan that also sees beyond it must not fail for what the submap never saw,
    only for landing in its free space. Counting only seen cells lets a scan placed in the
    submap's *unknown* space fit on the few walls it touches (a corridor matched into the
    unseen inside of a block, 2 m off, in the test's ring corridor): a scan is taken by the
    submap only from a place the submap saw as free (``inside``)."""
    if len(points_base) == 0:
        return 0.0, 0.0, False
    pose = np.asarray(pose, dtype=float)
    cell = level.world_to_cell(transform_points(pose, points_base))
    m, _, _ = interpolate(level.prob, cell[:, 0], cell[:, 1])
    known = np.abs(m - 0.5) > unknown_band
    n = int(known.sum())
    origin = level.world_to_cell(transform_points(pose, np.asarray(laser_pose_base)[None, :2]))
    m0, _, _ = interpolate(level.prob, origin[:, 0], origin[:, 1])
    return n / len(m), float(np.mean(m[known] > 0.5)) if n else 0.0, \
        bool(m0[0] < 0.5 - unknown_band)


class SubmapCollection:
    """The submaps of one run, in order; each node goes into the live submap, and a new
    submap (anchored at that node) is started when the live one is finished."""

    def __init__(self, config: SubmapConfig, rules: LogOddsRules | None = None) -> None:
        self.config = config
        self.rules = rules or LogOddsRules()
        self.submaps: list[Submap] = []

    def __len__(self) -> int:
        return len(self.submaps)

    def __getitem__(self, k: int) -> Submap:
        return self.submaps[k]

    def insert(self, node: int, pose_local: np.ndarray, points_base: np.ndarray,
               laser_pose_base: np.ndarray) -> Submap:
        """Insert the scan of ``node`` (front-end pose ``pose_local``); returns the submap it
        went into."""
        if not self.submaps or self.submaps[-1].finished:
            self.submaps.append(Submap(node, np.asarray(pose_local, dtype=float).copy(),
                                       self.config, self.rules))
        sub = self.submaps[-1]
        sub.insert(node, relative(sub.anchor_local, pose_local), points_base, laser_pose_base)
        return sub

    def finished(self) -> list[int]:
        """Indices of the finished submaps."""
        return [k for k, s in enumerate(self.submaps) if s.finished]
