"""The gap search's decisions one by one, each on a map that is right (docs/slam.md, "The
prior inside the search").

A run over a thinned log is decided by its first wrong match: after it the map is bent and
the rest of the run follows it, so the relation error of one run jumps by metres on small
changes (every 8th MIT scan: 0.5–4.7 m over the five thinnings). This counts the decisions
instead. A *forced* processor follows a dense reference trajectory: at each kept scan its
match starts from its last pose moved by the reference's step (a pose hint), so its map and
its extrapolator stay right. Before that, a copy of it matches the same scan without the
hint, as the CLI would (constant-velocity guess, gap search, recovery); that match is
*wrong* when it is more than 0.3 m or 0.15 rad (≈ the coarse level's cell and a heading step
of 9°) from the forced processor's match of the same scan. A wrong match is a *candidate*
miss when the forced pose scores better than it by the gap search's own rule
(``recovery.gap_score`` on the map before the scan: the search did not offer it), else a
*decision* miss (the rule itself prefers the wrong pose). Printed: the searches, the wrong
ones and their scans, the misses of each kind, and the CPU time of a gap search (median /
max, ms). For the deferred decision (``controller/slam/deferred.py``): each search's
*margin*, the ``gap_score`` of its best distinct runner-up (beyond the plain match's reach of
the best) less the best's, as quantiles over all searches and, for each wrong one, with the
rank (0 = best) of the first hypothesis the search scored that is right (``right_rank``,
−1: none), and how many searches a margin M would fork (``forks_below``).

    snake-console slam ../shared/data/slam/mit-csail.clf --out traj.txt
    python -m bench.slam_gap_forced ../shared/data/slam/mit-csail.clf traj.txt --every 8 \\
        --start 0 --set gap_gate_candidates=4
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from dataclasses import replace

import numpy as np

from console.commands.settings import parse_settings
from console.commands.slam import FORMAT_DEFAULTS
from controller.slam import SlamConfig, SlamProcessor, compose, relative
from controller.slam.deferred import DeferredGapSlam, distinct_runners_up
from controller.slam.logs import read_carmen
from controller.slam.matcher import coarse_to_fine
from controller.slam.recovery import gap_score

WRONG_XY = 0.3     # m
WRONG_THETA = 0.15  # rad
MARGINS = (25.0, 50.0, 100.0, 200.0, 400.0, 800.0)  # gap_score units: how many searches would fork


def _is_wrong(truth: np.ndarray, pose: np.ndarray) -> bool:
    e = relative(truth, pose)
    return bool(np.hypot(e[0], e[1]) > WRONG_XY or abs(e[2]) > WRONG_THETA)


def _margin(proc, pending) -> float:
    """The best distinct runner-up's ``gap_score`` less the best's (inf: none)."""
    alt = distinct_runners_up(pending.ranked, np.inf, *proc.reach(pending.points_base), 1)
    return alt[0][0] - pending.ranked[0][0] if alt else float("inf")


def _forks(proc, pending, config: SlamConfig) -> bool:
    """The deferred decision would fork at this search (``deferred.py``)."""
    return bool(pending.gap and distinct_runners_up(
        pending.ranked, config.gap_defer_margin, *proc.reach(pending.points_base),
        config.gap_defer_branches - 1))


def _deferred_pose(proc, records, i: int, every: int, n: int) -> np.ndarray:
    """The pose of scan ``i`` that the deferred decision keeps: from ``proc`` (the forced
    map before scan ``i``), scan ``i`` and the ``n`` kept scans after it unforced, the best
    hypothesis's pose of scan ``i`` after them."""
    slam = DeferredGapSlam.from_processor(proc)
    scans = [records[j].scan for j in range(i, min(i + (n + 1) * every, len(records)), every)]
    for scan in scans:
        slam.update(scan)
    return slam.best.poses[-len(scans)]


def forced_decisions(records, reference: np.ndarray, config: SlamConfig, every: int,
                     start: int = 0) -> dict:
    """Count the wrong unforced matches over ``records[start::every]`` (module docstring);
    ``reference`` (N, 3) the dense trajectory's poses (x m, y m, θ rad), one per record."""
    if len(reference) != len(records):
        raise ValueError(f"reference has {len(reference)} poses for {len(records)} scans")
    forced = SlamProcessor(config)
    wrong, searches, cpu, candidate_miss = [], 0, [], []
    margins, wrong_detail, n_forks, first_wrong = [], [], 0, []
    for i in range(start, len(records), every):
        free = None
        hint = forced.pose_world if i == start else compose(
            forced.pose_world, relative(reference[i - every], reference[i]))
        if forced.extrapolator.ready:
            free = copy.deepcopy(forced)
            pending = free.prepare(records[i].scan)
            res = free.commit(pending)
            first = res.pose_world
            if config.gap_defer and _forks(free, pending, config):
                pose = _deferred_pose(copy.deepcopy(forced), records, i, every,
                                      config.gap_defer_scans)
                res = replace(res, pose_world=pose)
                n_forks += 1
            if free.n_gap_searches:  # both poses by the gap search's rule, map before the scan
                pts, _ = forced.scan_points_base(records[i].scan)
                pred = forced.extrapolator.predict(records[i].scan.timestamp)
                rays = forced._laser[:2] if config.gap_see_through else None

                def score(pose, pts=pts, pred=pred, rays=rays):
                    return gap_score(forced.map, pose, pts, pred.pose_world, pred.covariance,
                                     config.scan_sigma, rays, config.recovery_points)

                right = coarse_to_fine(forced.map, hint, pts, config.coarse_steps,
                                       config.fine_steps)[0]
                rule_prefers_wrong = score(right) >= score(res.pose_world)
        truth = forced.update(records[i].scan, pose_hint=hint).pose_world
        if free is not None and free.n_gap_searches:
            searches += 1
            cpu.append(free.gap_seconds[-1])
            margins.append(_margin(free, pending))
            if _is_wrong(truth, first):
                first_wrong.append(i)
            if _is_wrong(truth, res.pose_world):
                wrong.append(i)
                rank = next((k for k, (_, m) in enumerate(pending.ranked)
                             if not _is_wrong(truth, m.pose_world)), -1)
                wrong_detail.append({"scan": i, "margin": round(margins[-1], 1),
                                     "right_rank": rank})
                if not rule_prefers_wrong:
                    candidate_miss.append(i)
    ms = 1e3 * np.asarray(cpu) if cpu else np.zeros(1)
    mg = np.asarray(margins) if margins else np.full(1, np.inf)
    finite = mg[np.isfinite(mg)] if np.isfinite(mg).any() else np.zeros(1)
    return {"searches": searches, "wrong": len(wrong), "wrong_scans": wrong,
            "candidate_misses": candidate_miss, "wrong_detail": wrong_detail,
            "margin_quantiles_10_50_90": [round(float(q), 1) for q in
                                          np.quantile(finite, (0.1, 0.5, 0.9))],
            "no_runner_up": int(np.sum(~np.isfinite(mg))),
            "forks_below": {str(m): int(np.sum(mg < m)) for m in MARGINS},
            **({"forks": n_forks, "first_decision_wrong": first_wrong} if config.gap_defer
               else {}),
            "gap_cpu_median_ms": round(float(np.median(ms)), 1),
            "gap_cpu_max_ms": round(float(ms.max()), 1)}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.slam_gap_forced",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("log", help="CARMEN .clf log")
    parser.add_argument("reference", help="dense trajectory of that log: lines 't x y theta'")
    parser.add_argument("--every", type=int, default=8)
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    config = replace(SlamConfig(**FORMAT_DEFAULTS["carmen"]),
                     **parse_settings(args.set, SlamConfig(), "--set", "slam_gap_forced"))
    reference = np.loadtxt(args.reference, ndmin=2)[:, 1:4]
    out = forced_decisions(read_carmen(args.log), reference, config, args.every, args.start)
    print(json.dumps({"every": args.every, "start": args.start, "set": args.set, **out}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
