"""A way back from a wrong gap match: deferred decision between hypotheses (docs/slam.md,
"A way back from a wrong match").

One job: run ``SlamProcessor`` with the gap search's unclear decisions deferred. Over a gap
one wrong match breaks a run: the map integrates the scan at the wrong pose and every later
scan follows it. When the gap search's best hypothesis wins by less than ``gap_defer_margin``
over a runner-up that is a different hypothesis (beyond the plain match's reach of it,
``SlamProcessor.reach``), each such runner-up (up to ``gap_defer_branches`` − 1) is committed in
its own copy of the processor (its own map, extrapolator and counters), and all the branches
run on for ``gap_defer_scans`` scans. Each branch sums, over the fork's scan and those, the
gap search's own rule at the pose it committed, on its own map before that scan
(``recovery.gap_score``: −2 log of scan likelihood × motion prior, the end points' Σ(1 − M)²
and the see-through residual over the coarse levels, and eᵀΣ⁻¹e about its own prediction).
The branch with the lowest sum is kept, the others dropped.

This is multiple-hypothesis tracking with a fixed-lag decision (Reid, "An Algorithm for
Tracking Multiple Targets", IEEE TAC 1979; the N-scan pruning of Blackman, "Multiple
Hypothesis Tracking for Multiple Target Tracking", IEEE AESM 2004, §3): each hypothesis's
score is the sum of its −2 log likelihoods, and after N scans only the best one's descendant
is kept. Summing assumes the scans' residuals independent given the hypothesis, as the rule
itself does. No new fork starts while one is open, so at most ``gap_defer_branches`` copies
live at once and the CPU is at most that many times the single run's over the window.

The trajectory (``poses``) is the kept branch's: a resolved fork rewrites the poses of the
scans since it. Poses are (x m, y m, θ rad) of the base in the map frame.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np

from ..kinematics import wrap_angle
from .config import SlamConfig
from .grid import MultiResolutionMap
from .matcher import MatchResult
from .processor import LaserScan, PendingScan, SlamProcessor, SlamResult
from .recovery import gap_score


@dataclass
class Branch:
    """One hypothesis: its processor, its summed ``gap_score`` since the first scan, the poses
    (x m, y m, θ rad) of every scan so far under it, its ``lineage`` (the fork scans it
    descends from that are still open, each with the rank of the hypothesis it took there,
    0 = the first decision), and how many of its processor's gap searches are already
    counted in ``DeferredGapSlam.gap_seconds``."""

    processor: SlamProcessor
    cost: float = 0.0
    poses: list = field(default_factory=list)
    lineage: tuple[tuple[int, int], ...] = ()
    gap_counted: int = 0
    reference: MultiResolutionMap | None = None
    """With ``gap_defer_common_map``: the coarse levels of the map before this branch's
    latest fork, shared by the hypotheses of that fork, on which its costs are scored."""


def distinct_runners_up(ranked: tuple[tuple[float, MatchResult], ...], margin: float,
                        reach_xy: float, reach_theta: float, most: int
                        ) -> list[tuple[float, MatchResult]]:
    """The runners-up of ``ranked`` ((cost, match) lowest first) within ``margin`` of the best
    cost, each beyond ``reach_xy`` m or ``reach_theta`` rad of the best and of every runner-up
    kept before it (so each is another hypothesis, not the same one found twice); at most
    ``most``."""
    if not ranked or most <= 0:
        return []
    best_cost = ranked[0][0]
    kept: list[tuple[float, MatchResult]] = []
    seen = [ranked[0][1].pose_world]
    for cost, m in ranked[1:]:
        if cost - best_cost >= margin or len(kept) >= most:
            break
        p = m.pose_world
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) > reach_xy
               or abs(wrap_angle(p[2] - q[2])) > reach_theta for q in seen):
            kept.append((cost, m))
            seen.append(p)
    return kept


class DeferredGapSlam:
    """``SlamProcessor`` with unclear gap decisions deferred (module docstring). Scan only:
    ``update(scan)`` takes no pose hint or motion prior (the gap search needs neither).
    With ``gap_defer`` off it never forks: the processor's own run.

    forks : forks opened (in any branch). resolved : forks decided in the kept lineage;
    switched : of them, decided for a runner-up, not the first decision.
    fork_seconds : process CPU (s) of each fork's copies and their commits.
    gap_seconds : CPU (s) of every gap search in every branch, the dropped ones' too.
    """

    def __init__(self, config: SlamConfig,
                 initial_pose_world: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.config = config
        self.branches = [Branch(SlamProcessor(config, initial_pose_world))]
        self.n_scans = 0
        self.forks = 0
        self.resolved = 0
        self.switched = 0
        self.fork_seconds: list[float] = []
        self.gap_seconds: list[float] = []

    @classmethod
    def from_processor(cls, processor: SlamProcessor) -> DeferredGapSlam:
        """Deferred decisions from ``processor``'s state on (it becomes the first branch)."""
        out = cls(processor.config)
        out.branches = [Branch(processor, gap_counted=len(processor.gap_seconds))]
        return out

    @property
    def best(self) -> Branch:
        """The hypothesis with the lowest summed cost."""
        return min(self.branches, key=lambda b: b.cost)

    @property
    def processor(self) -> SlamProcessor:
        """The best hypothesis's processor."""
        return self.best.processor

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) the best hypothesis's pose of every scan so far."""
        return np.asarray(self.best.poses)

    def update(self, scan: LaserScan) -> SlamResult:
        """One scan through every branch, the best first; a branch whose gap decision is not
        clear forks while there are fewer than ``gap_defer_branches``; then the N-scan
        pruning (``_prune``). Returns the best branch's result."""
        k, cfg = self.n_scans, self.config
        born: list[Branch] = []
        reach = None
        for b in sorted(self.branches, key=lambda b: b.cost):
            pending = b.processor.prepare(scan)
            reach = reach or b.processor.reach(pending.points_base)
            self.gap_seconds.extend(b.processor.gap_seconds[b.gap_counted:])
            b.gap_counted = len(b.processor.gap_seconds)
            room = (cfg.gap_defer_branches - len(self.branches) - len(born)
                    if cfg.gap_defer else 0)
            alternatives = []
            if pending.gap and room > 0:
                alternatives = distinct_runners_up(pending.ranked, cfg.gap_defer_margin,
                                                   *reach, room)
            if alternatives:
                t0 = time.process_time()
                if cfg.gap_defer_common_map:
                    b.reference = coarse_copy(b.processor.map)
                for j, (_, m) in enumerate(alternatives, 1):  # copies before b commits
                    other = Branch(copy.deepcopy(b.processor), b.cost, list(b.poses),
                                   b.lineage + ((k, j),), b.gap_counted, b.reference)
                    self._commit(other, pending, m)
                    born.append(other)
                self.fork_seconds.append(time.process_time() - t0)
                self.forks += 1
                b.lineage += ((k, 0),)
            self._commit(b, pending, None)
        self.branches = self._merge(self.branches + born, *reach)
        self.n_scans += 1
        self._prune(k - cfg.gap_defer_scans)
        return self.processor.last

    @staticmethod
    def _merge(branches: list[Branch], reach_xy: float, reach_theta: float) -> list[Branch]:
        """Hypotheses whose latest poses are within the plain match's reach of each other
        have come together: only the lowest-cost one of them is kept (hypothesis merging;
        Blackman 2004, §3), so that a fork onto a near-duplicate does not hold a place."""
        kept: list[Branch] = []
        for b in sorted(branches, key=lambda b: b.cost):
            p = b.poses[-1]
            if all(np.hypot(p[0] - q.poses[-1][0], p[1] - q.poses[-1][1]) > reach_xy
                   or abs(wrap_angle(p[2] - q.poses[-1][2])) > reach_theta for q in kept):
                kept.append(b)
        return kept

    def _commit(self, b: Branch, pending: PendingScan, choice: MatchResult | None) -> None:
        """Commit ``pending`` (with ``choice``, else its own match) in ``b``; add its cost
        (on its own map before the scan, or with ``gap_defer_common_map`` on its fork's
        reference map)."""
        res = b.processor.commit(pending, choice)
        b.poses.append(res.pose_world.copy())
        cost, pred = res.gap_cost, pending.prediction
        if b.reference is not None and cost is not None:
            cost = gap_score(b.reference, res.pose_world, pending.points_base,
                             pred.pose_world, pred.covariance, self.config.scan_sigma,
                             b.processor.rays_origin(), self.config.recovery_points)
        b.cost += 0.0 if cost is None else cost

    def _prune(self, until: int) -> None:
        """N-scan pruning: the forks at scans ≤ ``until`` are decided for the best branch's
        lineage; every branch that took another hypothesis at one of them is dropped."""
        best = self.best
        decided = tuple(e for e in best.lineage if e[0] <= until)
        if not decided:
            return
        self.resolved += len(decided)
        self.switched += sum(j != 0 for _, j in decided)
        kept = []
        for b in self.branches:
            if tuple(e for e in b.lineage if e[0] <= until) == decided:
                b.lineage = tuple(e for e in b.lineage if e[0] > until)
                kept.append(b)
        self.branches = kept
        if len(kept) == 1:
            kept[0].reference = None


def coarse_copy(grid_map: MultiResolutionMap) -> MultiResolutionMap:
    """A copy of ``grid_map``'s coarse levels (levels 1 …), the only ones ``gap_score``
    reads; level 0 is the live one, shared and not to be read through the copy."""
    out = copy.copy(grid_map)
    out.levels = grid_map.levels[:1] + [copy.deepcopy(level) for level in grid_map.levels[1:]]
    return out
