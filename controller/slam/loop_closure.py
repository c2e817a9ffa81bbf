"""Loop closure: submaps, scan-to-submap constraints and a pose graph (docs/slam.md, "Loop closure").

One job: the back end behind the Hector-style front end (``SlamProcessor``). Every scan the
front end matched becomes a pose-graph node; consecutive nodes are joined by the front end's
relative motion (an edge of fixed covariance); each scan goes into the live submap
(``submaps.py``). Every ``constraint_every``-th node is matched against the *finished*
submaps whose anchor lies within ``max_distance`` of the node's current estimate:

1. Gauss–Newton, coarse to fine, on the submap from the node's estimate in the submap frame
   (``matcher.coarse_to_fine``);
2. if that fails the test (``_fit``: of the end points on cells the submap has seen — at
   least ``min_overlap`` of the scan and ``min_points`` — at least ``min_fit`` on occupied
   cells of its finest level, and the laser on a free cell: ``submaps.overlap_fit``), the
   correlative search (``correlative.py``) over ±``window_xy`` m, ±``window_theta_deg`` on the
   submap's coarsest level, each candidate refined as in 1, the best fit that passes kept;
3. a match that passes becomes an edge anchor → node, robust (Huber), with the fixed
   covariance ``sigma_xy``, ``sigma_theta``.

The graph is solved (``pose_graph.py``) every ``optimize_every`` nodes when new constraints
came in. A constraint to a submap more than ``loop_min_submaps`` submaps older than the live
one is counted as a **loop closure**; the others tie a node to the submaps just behind it.
The scan's end points beyond ``submap.max_range`` are left out of the matches (the submaps do
not hold them).

The front end never sees the correction: it goes on in its own frame (``local``), and the
corrected (``global``) pose of a scan is ``T ⊕ p_local`` with ``T = x_k ⊕ p_local,k⁻¹`` taken
at the newest node k of the last solve (Cartographer's "global from local" transform). Near
the robot the front end's map is consistent with its pose, so obstacle points read from it
are moved by the same T (``to_global``).

After Hess, Kohler, Rapp, Andor, "Real-Time Loop Closure in 2D LIDAR SLAM" (ICRA 2016):
submaps of a fixed number of scans, every node matched against finished submaps near it, a
constraint accepted above a minimum score, loop constraints under a robust (Huber) loss,
sparse optimisation every few nodes; Olson, "Real-Time Correlative Scan Matching" (ICRA 2009)
for the exhaustive window search; Konolige et al., "Efficient Sparse Pose Adjustment for 2D
Mapping" (IROS 2010) for the solver. Our code, not theirs: the search is exhaustive on a
max-pooled level, not branch and bound, and constraint covariances are fixed, not from the
match.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .correlative import PooledLevel, correlative_search
from .grid import LogOddsRules
from .matcher import coarse_to_fine
from .pose_graph import PoseGraph, SolveReport
from .se2 import compose, relative
from .submaps import SubmapCollection, SubmapConfig, overlap_fit


@dataclass(frozen=True)
class LoopClosureConfig:
    """Loop-closure parameters (units in the names' docs; defaults measured on MIT CSAIL,
    docs/slam.md).

    submap : submap geometry (``submaps.SubmapConfig``).
    max_distance : finished submaps whose anchor is within this of the node are searched, m
        (Cartographer's ``max_constraint_distance`` is 15 m).
    constraint_every : search constraints for every n-th node (1 = all).
    min_overlap : a constraint needs at least this fraction of the end points on cells the
        submap has seen, and at least ``min_points`` of them.
    min_fit : and of those, at least this fraction on occupied cells (``submaps.overlap_fit``).
    window_xy, window_theta_deg : correlative search window half widths, m and degrees.
    search_candidates, search_points : as ``SlamConfig.recovery_*``.
    sigma_xy, sigma_theta : standard deviation of a node-to-submap constraint, m, rad.
    odometry_sigma_xy, odometry_sigma_theta : of the front end's motion between consecutive
        nodes, m, rad.
    huber : Mahalanobis distance beyond which a constraint's pull stops growing.
    optimize_every : nodes between solves (when there are new constraints).
    loop_min_submaps : a constraint to a submap this many submaps before the live one or
        older is a loop closure.
    coarse_steps, fine_steps : Gauss–Newton steps of the constraint matches.
    """

    submap: SubmapConfig = field(default_factory=SubmapConfig)
    max_distance: float = 15.0
    constraint_every: int = 5
    min_overlap: float = 0.3
    min_points: int = 50
    min_fit: float = 0.75
    window_xy: float = 1.0
    window_theta_deg: float = 30.0
    search_candidates: int = 4
    search_points: int = 150
    sigma_xy: float = 0.05
    sigma_theta: float = 0.01
    odometry_sigma_xy: float = 0.005
    odometry_sigma_theta: float = 0.001
    huber: float = 3.0
    optimize_every: int = 30
    loop_min_submaps: int = 3
    coarse_steps: int = 10
    fine_steps: int = 10


@dataclass(frozen=True)
class Constraint:
    """An accepted node-to-submap constraint: node ``node`` seen from ``submap``'s anchor at
    ``pose_submap`` (x m, y m, θ rad), with its fit; ``searched``: it needed the window
    search; ``loop``: the submap is old (see ``loop_min_submaps``)."""

    submap: int
    node: int
    pose_submap: np.ndarray
    fit: float
    searched: bool
    loop: bool


class LoopCloser:
    """Pose graph, submaps and constraint search behind a front end (module docstring).

    Parameters
    ----------
    config : loop-closure parameters.
    laser_pose_base : (x m, y m, θ rad) of the laser in the base frame.
    rules : the log-odds cell rules of the submaps (the front end's).
    """

    def __init__(self, config: LoopClosureConfig | None = None,
                 laser_pose_base=(0.0, 0.0, 0.0), rules: LogOddsRules | None = None) -> None:
        self.config = config or LoopClosureConfig()
        self.laser = np.asarray(laser_pose_base, dtype=float)
        self.graph = PoseGraph()
        self.submaps = SubmapCollection(self.config.submap, rules)
        self.local: list[np.ndarray] = []
        """The front end's pose of every node (its own frame)."""
        self.constraints: list[Constraint] = []
        self.search_seconds: list[float] = []
        """CPU time (s) of each window search (a failed direct match) with its refinements."""
        self.solves: list[SolveReport] = []
        self.correction = np.zeros(3)
        """T: global pose = T ⊕ local pose (identity until the first solve moves the graph)."""
        self._pooled: dict[int, np.ndarray] = {}
        self._last_solve = 0
        self._pending = 0

    @property
    def n_loops(self) -> int:
        """Accepted constraints that close a loop (to an old submap)."""
        return sum(c.loop for c in self.constraints)

    def to_global(self, pose_local: np.ndarray) -> np.ndarray:
        """The corrected pose (map frame of the graph) of a front-end pose."""
        return compose(self.correction, np.asarray(pose_local, dtype=float))

    def points_to_global(self, points_local: np.ndarray) -> np.ndarray:
        """Points (N, 2) of the front end's map frame in the corrected frame."""
        c, s = np.cos(self.correction[2]), np.sin(self.correction[2])
        p = np.asarray(points_local, dtype=float).reshape(-1, 2)
        return np.column_stack((c * p[:, 0] - s * p[:, 1] + self.correction[0],
                                s * p[:, 0] + c * p[:, 1] + self.correction[1]))

    def add_scan(self, pose_local: np.ndarray, points_base: np.ndarray) -> bool:
        """Add the front end's pose of a scan and its end points (base frame, m, (N, 2)).
        Returns True when the graph was solved (the correction may have changed)."""
        cfg = self.config
        pose_local = np.asarray(pose_local, dtype=float).copy()
        k = self.graph.add_node(self.to_global(pose_local))
        if k > 0:
            info = np.diag([cfg.odometry_sigma_xy ** -2, cfg.odometry_sigma_xy ** -2,
                            cfg.odometry_sigma_theta ** -2])
            self.graph.add_edge(k - 1, k, relative(self.local[-1], pose_local), info,
                                robust=True)
        self.local.append(pose_local)
        near = np.hypot(points_base[:, 0] - self.laser[0], points_base[:, 1] - self.laser[1]) \
            <= cfg.submap.max_range  # the submaps hold only these
        if near.sum() >= 10 and k % max(cfg.constraint_every, 1) == 0:
            self._pending += self._find_constraints(k, points_base[near])
        self.submaps.insert(k, pose_local, points_base, self.laser)
        if self._pending and k - self._last_solve >= cfg.optimize_every:
            self.optimize()
            return True
        return False

    def optimize(self) -> SolveReport:
        """Solve the graph now and update the correction T."""
        report = self.graph.optimize(huber=self.config.huber)
        self.solves.append(report)
        k = self.graph.n_nodes - 1
        self._last_solve, self._pending = k, 0
        self.correction = compose(self.graph.poses[k], _inverse(self.local[k]))
        return report

    def global_poses(self) -> np.ndarray:
        """The graph's poses of all nodes (N, 3): the corrected trajectory."""
        return self.graph.poses.copy()

    def _find_constraints(self, k: int, points_base: np.ndarray) -> int:
        cfg = self.config
        live = len(self.submaps) - 1
        found = 0
        x_k = self.graph.poses[k]
        for s in self.submaps.finished():
            sub = self.submaps[s]
            x_a = self.graph.poses[sub.anchor]
            if np.hypot(*(x_k[:2] - x_a[:2])) > cfg.max_distance:
                continue
            c = self.match_submap(s, relative(x_a, x_k), points_base)
            if c is None:
                continue
            pose, fit, searched = c
            loop = (live - s) >= cfg.loop_min_submaps
            self.constraints.append(Constraint(s, k, pose, fit, searched, loop))
            info = np.diag([cfg.sigma_xy ** -2, cfg.sigma_xy ** -2, cfg.sigma_theta ** -2])
            self.graph.add_edge(sub.anchor, k, pose, info, robust=True)
            found += 1
        return found

    def match_submap(self, s: int, guess_submap: np.ndarray, points_base: np.ndarray
                     ) -> tuple[np.ndarray, float, bool] | None:
        """Match a scan against submap ``s`` from ``guess_submap`` (submap frame): the direct
        match, else the window search; returns (pose, fit, searched) or None."""
        cfg = self.config
        sub = self.submaps[s]
        fine = sub.map.levels[0]
        pose, *_ = coarse_to_fine(sub.map, np.asarray(guess_submap, dtype=float), points_base,
                                  cfg.coarse_steps, cfg.fine_steps)
        fit = self._fit(fine, pose, points_base)
        if fit >= cfg.min_fit:
            return pose, fit, False
        if cfg.window_xy <= 0 and cfg.window_theta_deg <= 0:
            return None
        t0 = time.process_time()
        top = len(sub.map.levels) - 1
        level = sub.map.levels[top]
        if s not in self._pooled:  # a finished submap no longer changes
            self._pooled[s] = PooledLevel().get(level)
        found = correlative_search(level, self._pooled[s], guess_submap, points_base,
                                   cfg.window_xy, np.deg2rad(cfg.window_theta_deg),
                                   cfg.search_candidates, cfg.search_points)
        best = None
        for start in found.poses_world:
            p, *_ = coarse_to_fine(sub.map, start, points_base, cfg.coarse_steps,
                                   cfg.fine_steps, first_level=top)
            f = self._fit(fine, p, points_base)
            if f >= cfg.min_fit and (best is None or f > best[1]):
                best = (p, f, True)
        self.search_seconds.append(time.process_time() - t0)
        return best

    def _fit(self, level, pose: np.ndarray, points_base: np.ndarray) -> float:
        """The fit of a match; 0 when it overlaps the submap too little to count, or when the
        laser would stand outside the submap's free space."""
        overlap, fit, inside = overlap_fit(level, pose, points_base, self.laser)
        cfg = self.config
        if not inside or overlap < cfg.min_overlap or overlap * len(points_base) < cfg.min_points:
            return 0.0
        return fit


def _inverse(p: np.ndarray) -> np.ndarray:
    """SE(2) inverse of a pose (x, y, θ)."""
    c, s = np.cos(p[2]), np.sin(p[2])
    return np.array([-c * p[0] - s * p[1], s * p[0] - c * p[1], -p[2]])
