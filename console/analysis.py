"""Run analysis from ground truth (the paper's motion capture): never used for control.

:class:`RunMonitor` watches every tick of a simulated run and sums up what the paper reports:
collisions, the true minimum clearance, whether the head reached the goal, and the pose
estimate's error (w_est − w_true and the tail-link position error e_n, Fig. 15/16).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import link_centers
from controller.robot import RobotParams

from .telemetry import TickRecord


class RunMonitor:
    """Observer for :attr:`ControlLoop.observers` on a simulated run."""

    def __init__(self, robot: RobotParams, goal_center: np.ndarray, goal_radius: float):
        self.robot = robot
        self.goal_center, self.goal_radius = np.asarray(goal_center, float), float(goal_radius)
        self.collisions: list[dict] = []
        """One entry per collision onset: a link starting to touch an obstacle."""
        self._touching: set[tuple[int, str]] = set()
        self.min_clearance = np.inf
        self.min_clearance_link = None
        self.goal_reached = False
        self.goal_time = None
        self.pos_err: list[float] = []
        self.yaw_err: list[float] = []
        self.tail_err: list[float] = []
        self.statuses: dict[str, int] = {}
        self.max_slip = 0.0

    def __call__(self, rec: TickRecord) -> None:
        self.statuses[rec.status.value] = self.statuses.get(rec.status.value, 0) + 1
        truth = getattr(rec.meas, "truth", None)
        if truth is None:
            return
        now = {(c.link, c.obstacle) for c in truth.collisions}
        for link, obstacle in sorted(now - self._touching):
            self.collisions.append({"t": round(rec.t, 3), "link": link, "obstacle": obstacle})
        self._touching = now
        c = truth.clearance
        k = int(np.argmin(c))
        if c[k] < self.min_clearance:
            self.min_clearance, self.min_clearance_link = float(c[k]), k + 1
        if len(truth.slip):
            self.max_slip = max(self.max_slip, float(np.max(truth.slip)))
        q_true = truth.q_true
        if not self.goal_reached and np.linalg.norm(q_true[:2] - self.goal_center) <= self.goal_radius:
            self.goal_reached, self.goal_time = True, rec.t
        if np.all(np.isfinite(rec.q)):
            self.pos_err.append(float(np.linalg.norm(rec.q[:2] - q_true[:2])))
            self.yaw_err.append(float(abs((rec.q[2] - q_true[2] + np.pi) % (2 * np.pi) - np.pi)))
            est = link_centers(np.concatenate([rec.q[:3], q_true[3:]]), self.robot.l)
            true = link_centers(q_true, self.robot.l)
            self.tail_err.append(float(np.linalg.norm(est[-1] - true[-1])))

    def summary(self) -> dict:
        def stat(v):
            return {"mean": round(float(np.mean(v)), 4), "max": round(float(np.max(v)), 4)} if v else None
        return {
            "collisions": len(self.collisions), "collision_events": self.collisions[:20],
            "min_clearance": None if not np.isfinite(self.min_clearance) else round(self.min_clearance, 4),
            "min_clearance_link": self.min_clearance_link,
            "goal_reached": self.goal_reached,
            "goal_time": None if self.goal_time is None else round(self.goal_time, 2),
            "pose_error_m": stat(self.pos_err), "yaw_error_rad": stat(self.yaw_err),
            "tail_error_m": stat(self.tail_err), "max_slip": round(self.max_slip, 6),
            "statuses": self.statuses,
        }
