"""SLAM benchmark (docs/design.md §11: one 1081-beam scan, match + map update, ≤ 5 ms median).

Scene: a UTM-30LX-like laser (1081 beams over 270°, σ = 0.01 m) driving along a narrow,
bending path (0.5 m wide, 6 m long, boxes on the sides) inside a 6 m × 5 m room, with
hector_mapping's map defaults (0.025 m, 1024 cells, 3 levels). The map is first built from
the path's scans; then every timed call does what one scan costs when the pose passed the
update threshold: a full coarse-to-fine match (``controller.slam.matcher.match``) **and** a map
update by ray casting into all three levels (``MultiResolutionMap.update_by_scan``).

The baseline does the same work with a plain per-beam Python loop (bilinear lookup and
Gauss–Newton sums beam by beam, Bresenham per beam and cell) with hector's fixed step counts
(1 + 3 per coarse level, 1 + 5 on the finest). ``slam_scan_search_restart_ms`` is the robust
variant used on the real logs (heading search ±0.45 rad and a second start from the last pose).

Issue 12's figures, each beside today's matcher (plain Gauss–Newton, the guess as a hint) in
the same run: ``slam_scan_ms`` is one whole ``SlamProcessor.update`` (match with the odometry
prior in information form, fit test, remapping, map update) against ``slam_scan_baseline_ms``;
``slam_recovery_ms`` is one correlative recovery search with its refinements after a 0.8 m /
40° jump without a prior, with how often each matcher lands within 5 cm / 2°;
``slam_every4_error_m`` is the mean relation error on the first 800 MIT CSAIL scans with every
4th kept (the CLI's settings, with and without the gap search; None without ../shared/data).

The gap search's figures (docs/slam.md, "Gaps"): ``slam_every1_update_cpu_ms``, one update on
MIT CSAIL every scan with the CLI's settings, beside ``slam_every1_baseline_cpu_ms``, the same
without the gap search (the per-scan path before it); ``slam_gap_bb_ms``, the branch-and-bound
search of the extrapolator's window on MIT every 4th scan, beside ``slam_gap_exhaustive_ms``,
every pose of the same window scored, and how often both found the same best pose;
``slam_gap_bb_baseline_ms`` the breadth-first branch and bound before issue 12's stop 22, same
windows. ``slam_gap_use_median_ms`` / ``_max_ms``: one whole gap search (window search and
refinements) per use on MIT every 8th scan (best first), beside ``slam_gap_use_budget_*`` (cut
at 40 000 nodes), ``slam_gap_use_baseline_*`` (the breadth-first search) and the options of
issue 12's stop 23 (``slam_gap_use_prior_*``, ``slam_gap_use_gate_*``), interleaved in the same
run; ``slam_gap_use_same_poses``: the last pose equal to the baseline's.

The point-to-line refinement (docs/slam.md, "Local refinement"): ``slam_refine_update_cpu_ms``,
one update on MIT CSAIL every scan with it, beside ``slam_refine_baseline_cpu_ms``, the CLI's
settings without it, same scans, same run.

Times are wall clock (``slam_scan_cpu_ms``: the match in process CPU time, which is what to
read on a machine shared with other jobs). ``python -m bench.slam_bench`` prints the figures.
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

import numpy as np

from controller.slam import LaserScan, SlamConfig, SlamProcessor, match
from controller.slam.se2 import compose, relative

N_BEAMS = 1081
FOV = np.deg2rad(270.0)


def world_segments() -> np.ndarray:
    """Wall segments (M, 4) as x0 y0 x1 y1 in m: a room, a bending path and boxes."""
    segs = []

    def poly(pts, closed=True):
        pts = np.asarray(pts, dtype=float)
        n = len(pts) if closed else len(pts) - 1
        for i in range(n):
            segs.append([*pts[i], *pts[(i + 1) % len(pts)]])

    poly([[-1.0, -2.5], [5.0, -2.5], [5.0, 2.5], [-1.0, 2.5]])                  # room
    poly([[-0.5, -0.25], [1.5, -0.25], [2.5, -1.0], [4.5, -1.0]], closed=False)  # path, right
    poly([[-0.5, 0.25], [1.7, 0.25], [2.7, -0.5], [4.5, -0.5]], closed=False)    # path, left
    for cx, cy, h in ((0.5, 1.2, 0.3), (3.2, 1.0, 0.4), (1.0, -1.5, 0.25), (4.0, -1.8, 0.2)):
        poly([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])
    return np.array(segs)


def cast(pose_world: np.ndarray, angles: np.ndarray, segs: np.ndarray, rng=None,
         sigma: float = 0.01, range_max: float = 30.0) -> np.ndarray:
    """Ranges (m) of beams from ``pose_world`` against segments, vectorised; inf on no hit."""
    x, y, th = pose_world
    d = np.stack((np.cos(angles + th), np.sin(angles + th)), axis=1)   # (N, 2)
    p0 = segs[:, :2]
    e = segs[:, 2:] - p0                                                # (M, 2)
    w = p0 - np.array([x, y])                                           # (M, 2)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(ok, t, np.inf).min(axis=1)
    if rng is not None:
        r = r + rng.normal(0.0, sigma, r.shape)
    return np.where(r < range_max, r, np.inf)


def path_poses(n: int = 60) -> np.ndarray:
    """Poses (n, 3) along the middle of the bending path."""
    s = np.linspace(0.0, 4.0, n)
    x = s
    y = np.interp(s, [0.0, 1.6, 2.6, 4.0], [0.0, 0.0, -0.75, -0.75])
    th = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack((x, y, th))


def _reference_match(proc: SlamProcessor, guess: np.ndarray, pts: np.ndarray, coarse_steps: int,
                     fine_steps: int) -> np.ndarray:
    """Per-beam Python loop version of the plain Gauss–Newton match (the baseline)."""
    pose = guess.copy()
    for li in range(len(proc.map.levels) - 1, -1, -1):
        lv = proc.map.levels[li]
        grid = lv.prob
        n = lv.size
        pc = [(pose[0] - lv.origin_world[0]) / lv.resolution,
              (pose[1] - lv.origin_world[1]) / lv.resolution, pose[2]]
        for _ in range(fine_steps if li == 0 else coarse_steps):
            c, s = np.cos(pc[2]), np.sin(pc[2])
            H = [[0.0] * 3 for _ in range(3)]
            g = [0.0, 0.0, 0.0]
            for px, py in pts:
                sx, sy = px / lv.resolution, py / lv.resolution
                rx, ry = c * sx - s * sy, s * sx + c * sy
                x, y = rx + pc[0], ry + pc[1]
                x0, y0 = int(np.floor(x)), int(np.floor(y))
                if not (0 <= x0 < n - 1 and 0 <= y0 < n - 1):
                    continue
                fx, fy = x - x0, y - y0
                m00, m10 = float(grid[y0, x0]), float(grid[y0, x0 + 1])
                m01, m11 = float(grid[y0 + 1, x0]), float(grid[y0 + 1, x0 + 1])
                m = (1 - fy) * ((1 - fx) * m00 + fx * m10) + fy * ((1 - fx) * m01 + fx * m11)
                gx = (1 - fy) * (m10 - m00) + fy * (m11 - m01)
                gy = (1 - fx) * (m01 - m00) + fx * (m11 - m10)
                j = (gx, gy, gy * rx - gx * ry)
                r = 1.0 - m
                for a in range(3):
                    g[a] += j[a] * r
                    for b in range(3):
                        H[a][b] += j[a] * j[b]
            if H[0][0] == 0 or H[1][1] == 0:
                break
            delta = np.linalg.solve(np.array(H), np.array(g))
            pc = [pc[0] + delta[0], pc[1] + delta[1], pc[2] + float(np.clip(delta[2], -.2, .2))]
        pose = np.array([pc[0] * lv.resolution + lv.origin_world[0],
                         pc[1] * lv.resolution + lv.origin_world[1], pc[2]])
    return pose


def _reference_update(proc: SlamProcessor, pose: np.ndarray, pts: np.ndarray) -> None:
    """Per-beam, per-cell Python Bresenham map update (the baseline), hector's cell rules."""
    rules = proc.map.rules
    c, s = np.cos(pose[2]), np.sin(pose[2])
    for lv in proc.map.levels:
        n = lv.size
        mark = {}
        sx = int(np.floor((pose[0] - lv.origin_world[0]) / lv.resolution + 0.5))
        sy = int(np.floor((pose[1] - lv.origin_world[1]) / lv.resolution + 0.5))
        for px, py in pts:
            wx, wy = c * px - s * py + pose[0], s * px + c * py + pose[1]
            ex = int(np.floor((wx - lv.origin_world[0]) / lv.resolution + 0.5))
            ey = int(np.floor((wy - lv.origin_world[1]) / lv.resolution + 0.5))
            if not (0 <= ex < n and 0 <= ey < n) or (ex, ey) == (sx, sy):
                continue
            steps = max(abs(ex - sx), abs(ey - sy))
            for k in range(steps):
                cell = (int(np.floor(sx + k * (ex - sx) / steps + 0.5)),
                        int(np.floor(sy + k * (ey - sy) / steps + 0.5)))
                mark.setdefault(cell, "free")
            mark[(ex, ey)] = "hit"
        for (ix, iy), kind in mark.items():
            if kind == "free":
                lv.logodds[iy, ix] += rules.l_free
            elif lv.logodds[iy, ix] < rules.l_max:
                lv.logodds[iy, ix] += rules.l_occ
            lv.prob[iy, ix] = 1.0 / (1.0 + np.exp(-lv.logodds[iy, ix]))


def _median_ms(times: list[float]) -> float:
    return float(np.median(times) * 1e3)


def bench_slam(quick: bool = False) -> dict:
    """Median ms of one 1081-beam match + map update, vectorised and per-beam baseline."""
    rng = np.random.default_rng(0)
    segs = world_segments()
    angles = -0.5 * FOV + FOV * np.arange(N_BEAMS) / (N_BEAMS - 1)
    poses = path_poses()
    cfg = SlamConfig()          # hector_mapping defaults: 0.025 m, 1024 cells, 3 levels
    proc = SlamProcessor(cfg, initial_pose_world=tuple(poses[0]))
    scans = [LaserScan(cast(p, angles, segs, rng), angles, 30.0, float(i))
             for i, p in enumerate(poses)]
    for p, scan in zip(poses, scans, strict=True):      # build the map
        pts, _ = proc.scan_points_base(scan)
        proc.integrate(p, pts)
    repeat = 10 if quick else len(poses)
    times = []
    cpu_times = []
    for k in range(repeat):
        i = k % len(poses)
        guess = compose(poses[i], np.array([0.03, -0.02, 0.02]))   # a typical odometry error
        pts, _ = proc.scan_points_base(scans[i])
        t0, c0 = time.perf_counter(), time.process_time()
        res = match(proc.map, guess, pts, cfg.coarse_steps, cfg.fine_steps)
        proc.integrate(res.pose_world, pts)
        times.append(time.perf_counter() - t0)
        cpu_times.append(time.process_time() - c0)
    search_times = []
    for k in range(repeat):      # the robust variant the CLI uses on the real logs
        i = k % len(poses)
        guess = compose(poses[i], np.array([0.03, -0.02, 0.02]))
        pts, _ = proc.scan_points_base(scans[i])
        t0 = time.perf_counter()
        res = match(proc.map, guess, pts, cfg.coarse_steps, cfg.fine_steps,
                    search_half_width=0.45, extra_starts=[poses[max(i - 1, 0)]])
        proc.integrate(res.pose_world, pts)
        search_times.append(time.perf_counter() - t0)
    base_times = []
    for k in range(2 if quick else 5):
        i = (7 * k) % len(poses)
        guess = compose(poses[i], np.array([0.03, -0.02, 0.02]))
        pts, _ = proc.scan_points_base(scans[i])
        t0 = time.perf_counter()
        pose = _reference_match(proc, guess, pts, 4, 6)
        _reference_update(proc, pose, pts)
        base_times.append(time.perf_counter() - t0)
    out = {"slam_scan_match_ms": round(_median_ms(times), 3),
           "slam_scan_cpu_ms": round(_median_ms(cpu_times), 3),
           "slam_scan_perbeam_baseline_ms": round(_median_ms(base_times), 1),
           "slam_scan_search_restart_ms": round(_median_ms(search_times), 3)}
    out |= bench_update(proc, poses, scans, repeat)
    out |= bench_recovery(proc, poses, scans, angles, segs, rng, 5 if quick else 15)
    out |= bench_every4(300 if quick else 800)
    out |= bench_every1(100 if quick else 400)
    out |= bench_refine(100 if quick else 400)
    out |= bench_gap_search(200 if quick else 400, 5 if quick else 20)
    out |= bench_gap_use(400 if quick else 1200)
    return out


# Today's matcher (before issue 12): SlamConfig's plain Gauss–Newton, the guess as a hint.
BASELINE = SlamConfig(update_distance=0.0, update_angle=0.0)
# The matcher of the loop now: prior in information form, remapping, fit test, recovery.
FUSED = SlamConfig(update_distance=0.0, update_angle=0.0, recovery=True, degenerate_ratio=0.1)
# The same with the point-to-line refinement (off in the loop; docs/slam.md, "Local refinement").
REFINED = replace(FUSED, refine=True, refine_grid_weight=0.3)


def _processor_like(proc: SlamProcessor, cfg: SlamConfig) -> SlamProcessor:
    """A processor with ``cfg`` on a copy of ``proc``'s map."""
    import copy

    out = SlamProcessor(cfg, initial_pose_world=tuple(proc.pose_world))
    out.map = copy.deepcopy(proc.map)
    out._last_update_pose = np.zeros(3)
    return out


def bench_update(proc: SlamProcessor, poses, scans, repeat: int) -> dict:
    """One whole ``SlamProcessor.update`` (match, fit test, fusion, map update) per scan:
    today's matcher with the guess as a hint vs the fused matcher with an odometry prior, and
    the fused one with the point-to-line refinement (its point set: the scans timed before)."""
    cov = np.diag([0.003 ** 2, 0.003 ** 2, 0.003 ** 2])
    odo_err = np.array([0.03, -0.02, 0.02])
    figures = {}
    for name, cfg in (("baseline", BASELINE), ("fused", FUSED), ("refined", REFINED)):
        p = _processor_like(proc, cfg)
        times = []
        for k in range(repeat):
            i = 1 + k % (len(poses) - 1)
            p.pose_world = poses[i - 1].copy()
            delta = compose(relative(poses[i - 1], poses[i]), odo_err)
            t0, c0 = time.perf_counter(), time.process_time()
            if name == "baseline":
                p.update(scans[i], pose_hint=compose(poses[i - 1], delta))
            else:
                p.update(scans[i], delta_base=delta, delta_cov=cov)
            times.append((time.perf_counter() - t0, time.process_time() - c0))
        wall, cpu = zip(*times, strict=True)
        figures[name] = (round(_median_ms(wall), 3), round(_median_ms(cpu), 3))
    return {"slam_scan_ms": figures["fused"][0], "slam_scan_baseline_ms": figures["baseline"][0],
            "slam_scan_update_cpu_ms": figures["fused"][1],
            "slam_scan_refine_cpu_ms": figures["refined"][1],
            "slam_scan_update_baseline_cpu_ms": figures["baseline"][1]}


def bench_recovery(proc: SlamProcessor, poses, scans, angles, segs, rng, n: int) -> dict:
    """A 0.8 m / 40° jump with no prior: the recovery search's time per use and how often it
    lands within 5 cm / 2°, beside today's matcher on the same scans (``slam_recovery_ms``
    is the search with its refinements; ``*_cpu_ms`` the whole update in process
    CPU time, which is what to read on a loaded machine)."""
    figures = {}
    for name, cfg in (("baseline", BASELINE), ("fused", FUSED), ("refined", REFINED)):
        p = _processor_like(proc, cfg)
        ok, times = 0, []
        for k in range(n):
            i = (3 * k) % (len(poses) - 8)
            # 0.8 m further along the path (8 poses), turned by 40°: the body jolted, or
            # seven scans went missing (the path is 0.5 m wide: a jump across it would put
            # the laser inside a wall)
            target = compose(poses[i + 8], np.array([0.0, 0.0, np.deg2rad(40.0)]))
            scan = LaserScan(cast(target, angles, segs, rng), angles, 30.0, 0.0)
            p.pose_world = poses[i].copy()
            c0 = time.process_time()
            res = p.update(scan)
            times.append(time.process_time() - c0)
            e = relative(target, res.pose_world)
            ok += int(np.hypot(e[0], e[1]) < 0.05 and abs(e[2]) < np.deg2rad(2.0))
        figures[name] = (ok, times, p.search_seconds)
    searches = 1000 * np.asarray(figures["fused"][2])
    return {"slam_recovery_ms": round(float(np.median(searches)), 2) if len(searches) else None,
            "slam_recovery_update_cpu_ms": round(_median_ms(figures["fused"][1]), 2),
            "slam_recovery_baseline_cpu_ms": round(_median_ms(figures["baseline"][1]), 2),
            "slam_recovery_success": f"{figures['fused'][0]}/{n}",
            "slam_recovery_baseline_success": f"{figures['baseline'][0]}/{n}"}


def _mit():
    """MIT CSAIL's records and relations, or None without ../shared/data."""
    from pathlib import Path

    from controller.slam.logs import find_shared_logs, read_carmen, read_relations

    data = find_shared_logs(Path(__file__).parents[1]) or Path("../shared/data/slam")
    clf = data / "mit-csail.clf"
    if not clf.exists():
        return None
    return read_carmen(clf), read_relations(data / "mit-csail.relations")


def _cli_config(**changes) -> SlamConfig:
    from console.commands.slam import FORMAT_DEFAULTS

    return SlamConfig(**{**FORMAT_DEFAULTS["carmen"], **changes})


def bench_every4(n_scans: int) -> dict:
    """MIT CSAIL, the first ``n_scans`` scans, every 4th kept: mean relation error (m) over
    the relations inside that stretch, the CLI's settings vs the same without the gap search
    (the settings before it: constant-velocity guess, heading search, recovery)."""
    from controller.slam import relation_error

    mit = _mit()
    if mit is None:
        return {"slam_every4_error_m": None, "slam_every4_baseline_error_m": None}
    records, rel = mit
    records = records[:n_scans]
    t_end = records[-1].timestamp
    rel = rel[(rel[:, 0] <= t_end) & (rel[:, 1] <= t_end)]
    out = {}
    for key, gap in (("slam_every4_error_m", True), ("slam_every4_baseline_error_m", False)):
        p = SlamProcessor(_cli_config(gap_search=gap))
        kept = records[::4]
        poses = np.array([p.update(r.scan).pose_world for r in kept])
        err = relation_error(np.array([r.timestamp for r in kept]), poses, rel, interpolate=True)
        out[key] = round(err.trans_mean, 4)
    return out


def bench_every1(n_scans: int) -> dict:
    """MIT CSAIL, the first ``n_scans`` scans, every scan: median CPU time of one update with
    the CLI's settings (``slam_every1_update_cpu_ms``) vs the same without the gap search
    (``slam_every1_baseline_cpu_ms``, the per-scan path before it), same scans, same run."""
    return _mit_update_cpu(n_scans, (("slam_every1_update_cpu_ms", {"gap_search": True}),
                                     ("slam_every1_baseline_cpu_ms", {"gap_search": False})))


def bench_refine(n_scans: int) -> dict:
    """MIT CSAIL, the first ``n_scans`` scans, every scan: median CPU time of one update with
    the point-to-line refinement (``slam_refine_update_cpu_ms``; ``refine.py``, the setting
    docs/slam.md measured, grid weight 0.3) vs the CLI's settings without it
    (``slam_refine_baseline_cpu_ms``), same scans, same run."""
    return _mit_update_cpu(n_scans, (
        ("slam_refine_update_cpu_ms", {"refine": True, "refine_grid_weight": 0.3}),
        ("slam_refine_baseline_cpu_ms", {})))


def _mit_update_cpu(n_scans: int, variants) -> dict:
    """Median CPU ms of one update over MIT's first ``n_scans`` scans for each
    (key, SlamConfig changes to the CLI's settings) of ``variants`` (None without the log)."""
    mit = _mit()
    if mit is None:
        return {key: None for key, _ in variants}
    records = mit[0][:n_scans]
    out = {}
    for key, changes in variants:
        p = SlamProcessor(_cli_config(**changes))
        cpu = []
        for r in records:
            c0 = time.process_time()
            p.update(r.scan)
            cpu.append(time.process_time() - c0)
        out[key] = round(_median_ms(cpu[1:]), 3)
    return out


def bench_gap_search(n_scans: int, n_timed: int) -> dict:
    """MIT CSAIL every 4th scan (the CLI's settings) over the first ``n_scans`` scans; on the
    next ``n_timed`` kept scans the gap search's window (the extrapolator's, on level 1) is
    searched by branch and bound (``slam_gap_bb_ms``) and exhaustively
    (``slam_gap_exhaustive_ms``), CPU medians, with how often both give the same best pose."""
    from controller.slam.branch_bound import branch_and_bound_search
    from controller.slam.correlative import PooledLevel, correlative_search

    mit = _mit()
    if mit is None:
        return {"slam_gap_bb_ms": None, "slam_gap_bb_baseline_ms": None,
                "slam_gap_exhaustive_ms": None}
    records = mit[0][:n_scans + 4 * n_timed:4]
    cfg = _cli_config()
    p = SlamProcessor(cfg)
    pooled = PooledLevel()
    bb, bb0, ex, same = [], [], [], 0
    for k, r in enumerate(records):
        if k >= len(records) - n_timed and p.extrapolator.ready:
            pred = p.extrapolator.predict(r.scan.timestamp)
            pts, _ = p.scan_points_base(r.scan)
            level = p.map.levels[cfg.gap_level]
            grid = pooled.get(level)
            found = []
            runs = ((partial(branch_and_bound_search, best_first=True), bb),
                    (partial(branch_and_bound_search, best_first=False), bb0),
                    (correlative_search, ex))
            for fn, times in runs:
                c0 = time.process_time()
                found.append(fn(level, grid, pred.pose_world, pts, pred.window_xy,
                                pred.window_theta, cfg.gap_candidates, cfg.recovery_points))
                times.append(time.process_time() - c0)
            same += int(np.allclose(found[0].poses_world[0], found[2].poses_world[0]))
        p.update(r.scan)
    return {"slam_gap_bb_ms": round(_median_ms(bb), 2),
            "slam_gap_bb_baseline_ms": round(_median_ms(bb0), 2),
            "slam_gap_exhaustive_ms": round(_median_ms(ex), 2),
            "slam_gap_same_best": f"{same}/{len(bb)}"}


def bench_gap_use(n_scans: int, every: int = 8) -> dict:
    """One gap search per use, whole (window search and its refinements), CPU ms, median and
    max, on MIT CSAIL every ``every``-th scan of the first ``n_scans`` (the CLI's settings):
    the best-first branch and bound (``slam_gap_use_*``, the default), the same cut at 40 000
    nodes (``slam_gap_use_budget_*``, ``gap_max_nodes``; ``slam_gap_use_cut`` searches cut)
    and the breadth-first search it replaced (``slam_gap_use_baseline_*``,
    ``gap_best_first=False``), and the options of issue 12's stop 23, off by default: the
    prior inside the search (``slam_gap_use_prior_*``, ``gap_search_prior``) and 4 of the 8
    candidates from the prior's 2σ box (``slam_gap_use_gate_*``, ``gap_gate_candidates=4``).
    The processors stepped scan by scan in turn (the order rotating), so all see the
    machine's same moments."""
    mit = _mit()
    variants = (("slam_gap_use", {}), ("slam_gap_use_budget", {"gap_max_nodes": 40000}),
                ("slam_gap_use_baseline", {"gap_best_first": False}),
                ("slam_gap_use_prior", {"gap_search_prior": True}),
                ("slam_gap_use_gate", {"gap_gate_candidates": 4}))
    if mit is None:
        return {f"{key}_{s}": None for key, _ in variants for s in ("median_ms", "max_ms")}
    procs = [SlamProcessor(_cli_config(**changes)) for _, changes in variants]
    for k, r in enumerate(mit[0][:n_scans:every]):
        for i in range(len(procs)):
            procs[(i + k) % len(procs)].update(r.scan)
    out = {}
    for (key, _), p in zip(variants, procs, strict=True):
        ms = 1e3 * np.asarray(p.gap_seconds)
        out[f"{key}_median_ms"] = round(float(np.median(ms)), 1)
        out[f"{key}_max_ms"] = round(float(ms.max()), 1)
    out["slam_gap_use_searches"] = len(procs[0].gap_seconds)
    out["slam_gap_use_cut"] = procs[1].n_gap_cut
    out["slam_gap_use_same_poses"] = bool(np.array_equal(procs[0].pose_world,
                                                         procs[2].pose_world))
    return out


if __name__ == "__main__":
    for key, value in bench_slam().items():
        print(f"{key:24s} {value}")
