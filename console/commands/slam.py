"""``snake-console slam LOG``: run the Hector-style SLAM (controller.slam) on a recorded laser log.

Reads a CARMEN ``FLASER`` log (``.clf``) or a BreezySLAM ``.dat`` log (format detected from the
content), matches every scan, and writes

* ``--out``: the trajectory, one line a scan, ``t x y theta`` (t the log's own timestamp of the
  scan in s, x and y in m, theta in rad, map frame = the first scan's pose);
* ``--map``: the finest map level as a PNG (white free, black occupied, grey unknown).

With ``--relations`` the Freiburg relation error is printed as the last line of stdout; the line
before it gives the scans, the time per scan and how many scans needed the recovery search.
``--every K`` keeps every K-th scan (gaps between scans), ``--start S`` begins at scan S (the
K thinnings of a log: S = 0 … K − 1), ``--limit N`` the first N scans.
Progress goes to stderr. Examples::

    snake-console slam ../shared/data/slam/mit-csail.clf \\
        --relations ../shared/data/slam/mit-csail.relations --odometry --out traj.txt
    snake-console slam ../shared/data/slam/exp2.dat --odometry --map exp2.png
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from .settings import parse_settings

# Per-format defaults (see docs/slam.md for the reasons).
FORMAT_DEFAULTS = {
    # MIT CSAIL: a building ~55 m × 45 m driven from one end, 40 m beams, 5 Hz scans and fast
    # turns: 0.05 m cells, 2560 cells = 128 m (the start is the map centre), heading search
    # ±0.45 rad, constant-velocity guess without odometry, and a second start from the last pose.
    # The recovery search on a failed fit test: ±90° (with every 4th scan only the robot turns
    # up to 90° between kept scans), 120 points (361-beam scans). The gap search (scan only,
    # when the extrapolator's window outgrows the match: a gap of ≥ 2 scans here) with the
    # SlamConfig defaults (2 m/s², 6 rad/s², level 1 = 0.1 m, 8 candidates; docs/slam.md "Gaps").
    "carmen": {"resolution": 0.05, "size": 2560, "levels": 3, "laser_max_dist": 40.0,
               "search_half_width": 0.45, "restart_from_last": True,
               "constant_velocity": True, "gap_search": True, "recovery": True,
               "recovery_window_theta_deg": 90.0, "recovery_points": 120},
    # exp2.dat: URG-04LX (4 m), 10 Hz, ~15 m × 13 m of rooms: 0.025 m cells, 2048 cells = 51 m.
    # Over half its beams read 0 (no return), too few for the heading search to be safe.
    "dat": {"resolution": 0.025, "size": 2048, "levels": 3, "laser_max_dist": 4.0},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="CARMEN .clf (FLASER) or BreezySLAM .dat laser log")
    parser.add_argument("--relations", help="Freiburg relations file: print the relation error")
    parser.add_argument("--odometry", action="store_true",
                        help="use the log's odometry delta as the initial guess of each match")
    parser.add_argument("--out", help="trajectory output: lines 't x y theta'")
    parser.add_argument("--map", dest="map_png", help="map output PNG")
    parser.add_argument("--resolution", type=float, help="finest cell size, m")
    parser.add_argument("--size", type=int, help="cells per side of the finest level")
    parser.add_argument("--levels", type=int, help="number of resolution levels")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="any SlamConfig field, e.g. --set update_distance=0.2 (repeatable)")
    parser.add_argument("--every", type=int, default=1, metavar="K",
                        help="keep every K-th scan only (gaps between scans: robustness test; "
                        "the relation error then interpolates the skipped scans' poses)")
    parser.add_argument("--start", type=int, default=0, metavar="S",
                        help="begin at scan S of the log (with --every K: the K thinnings of a "
                        "log are --start 0 … K−1); relations before it are left out")
    parser.add_argument("--limit", type=int, metavar="N",
                        help="only the first N scans of the log (before --every); relations "
                        "beyond them are left out")
    parser.add_argument("--loop-closure", action="store_true",
                        help="loop closure: submaps, scan-to-submap constraints and a pose "
                        "graph behind the matcher; the trajectory written and scored is the "
                        "graph's after a final solve (docs/slam.md, \"Loop closure\")")
    parser.add_argument("--loop-set", action="append", default=[], metavar="KEY=VALUE",
                        help="any LoopClosureConfig field, or submap_<field> of its "
                        "SubmapConfig, e.g. --loop-set submap_scans=40 (repeatable)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def build_config(fmt: str, args: argparse.Namespace):
    """SlamConfig from: explicit flags, then --set, then the format defaults, then SlamConfig's."""
    from controller.slam import SlamConfig

    values = dict(FORMAT_DEFAULTS.get(fmt, {}))
    values.update(parse_settings(args.set, SlamConfig(), "--set", "slam"))
    for key in ("resolution", "size", "levels"):
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    return replace(SlamConfig(), **values)


def build_loop_config(args: argparse.Namespace):
    """LoopClosureConfig from --loop-set (``submap_<field>`` sets a SubmapConfig field)."""
    from controller.slam.loop_closure import LoopClosureConfig
    from controller.slam.submaps import SubmapConfig

    sub_items = [i[len("submap_"):] for i in args.loop_set if i.startswith("submap_")]
    items = [i for i in args.loop_set if not i.startswith("submap_")]
    if any(i.partition("=")[0].strip() == "submap" for i in items):
        raise SystemExit("slam: set the submap's fields one by one: --loop-set submap_scans=20")
    submap = replace(SubmapConfig(), **parse_settings(sub_items, SubmapConfig(), "--loop-set", "slam"))
    return replace(LoopClosureConfig(), submap=submap,
                   **parse_settings(items, LoopClosureConfig(), "--loop-set", "slam"))


def make_loop_closer(config, loop_config):
    """A loop closer whose submaps follow the processor's laser pose and cell rules."""
    from controller.slam.grid import LogOddsRules
    from controller.slam.loop_closure import LoopCloser

    return LoopCloser(loop_config, config.laser_pose_base,
                      LogOddsRules(config.p_free, config.p_occ, config.logodds_max,
                                   config.logodds_min))


def run(records, config, use_odometry: bool, progress=None, loop=None):
    """SLAM over log records; returns (times (N,), poses (N, 3), processor).

    With a loop closer ``loop`` (``make_loop_closer``) every scan is also one of its nodes,
    and the poses returned are the graph's after a final solve. With ``gap_defer`` the run
    goes through ``DeferredGapSlam`` (scan only, no loop closer): the poses returned are its
    kept hypothesis's, and the processor returned is that hypothesis's.
    """
    import numpy as np

    from controller.slam import SlamProcessor, relative

    if config.gap_defer:
        return _run_deferred(records, config, use_odometry, progress, loop)
    proc = SlamProcessor(config)
    times = np.empty(len(records))
    poses = np.empty((len(records), 3))
    prev = None
    for k, rec in enumerate(records):
        delta = None
        if use_odometry and prev is not None and rec.odom_pose is not None:
            delta = relative(prev, rec.odom_pose)
        res = proc.update(rec.scan, delta_base=delta)
        prev = rec.odom_pose
        times[k] = rec.timestamp
        poses[k] = res.pose_world
        if loop is not None:
            loop.add_scan(res.pose_world, proc.scan_points_base(rec.scan)[0])
        if progress is not None:
            progress(k + 1, len(records))
    if loop is not None and loop.constraints:
        loop.optimize()
        poses = loop.global_poses()
    return times, poses, proc


def _run_deferred(records, config, use_odometry: bool, progress=None, loop=None):
    """``run`` with the gap search's unclear decisions deferred (``controller.slam.deferred``):
    (times (N,), poses (N, 3), the kept hypothesis's processor, the ``DeferredGapSlam``)."""
    import numpy as np

    from controller.slam.deferred import DeferredGapSlam

    if use_odometry or loop is not None:
        raise SystemExit("slam: --set gap_defer=1 is scan only: not with --odometry or "
                         "--loop-closure")
    slam = DeferredGapSlam(config)
    for k, rec in enumerate(records):
        slam.update(rec.scan)
        if progress is not None:
            progress(k + 1, len(records))
    times = np.array([rec.timestamp for rec in records])
    return times, slam.poses, slam.processor, slam


def defer_summary(slam) -> str:
    """One line: the deferred decisions' forks, how many a runner-up won, their CPU."""
    return (f"deferred gap decisions: {slam.forks} forks ({slam.switched} kept a runner-up), "
            f"fork copies{_cpu(slam.fork_seconds).replace(' a search', ' a fork')}; "
            f"{len(slam.gap_seconds)} gap searches in all branches"
            f"{_cpu(slam.gap_seconds)}")


def _cpu(seconds: list[float]) -> str:
    """", median … ms, max … ms CPU a search" of a list of CPU times in s ("" when empty)."""
    import numpy as np

    if not seconds:
        return ""
    ms = 1000 * np.asarray(seconds)
    return f", median {np.median(ms):.1f} ms, max {ms.max():.1f} ms CPU a search"


def loop_summary(loop) -> str:
    """One line: submaps, constraints, loops, searches and solves with their CPU costs."""
    import numpy as np

    search_ms = 1000 * np.asarray(loop.search_seconds)
    solve_ms = 1000 * np.asarray([r.seconds for r in loop.solves])
    searched = sum(c.searched for c in loop.constraints)
    return (f"loop closure: {len(loop.submaps)} submaps, {loop.graph.n_nodes} nodes, "
            f"{len(loop.constraints)} constraints ({loop.n_loops} loop closures, {searched} "
            f"from the window search); window search on {len(search_ms)} matches"
            + (f", median {np.median(search_ms):.1f} ms CPU" if len(search_ms) else "")
            + f"; {len(solve_ms)} solves"
            + (f", median {np.median(solve_ms):.1f} ms, last {solve_ms[-1]:.1f} ms CPU"
               if len(solve_ms) else ""))


def save_map_png(proc, path: str, poses=None) -> None:
    """Finest level as an image cropped to the observed area, y up; trajectory in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    level = proc.map.levels[0]
    seen = np.nonzero(level.logodds != 0)
    if len(seen[0]) == 0:
        y0, y1, x0, x1 = 0, level.size, 0, level.size
    else:
        pad = 10
        y0, y1 = max(seen[0].min() - pad, 0), min(seen[0].max() + pad + 1, level.size)
        x0, x1 = max(seen[1].min() - pad, 0), min(seen[1].max() + pad + 1, level.size)
    img = 1.0 - level.prob[y0:y1, x0:x1]
    h, w = img.shape
    dpi = 100
    fig = plt.figure(figsize=(max(w, 200) / dpi, max(h, 200) / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(img, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", interpolation="nearest")
    if poses is not None and len(poses):
        c = level.world_to_cell(poses[:, :2])
        ax.plot(c[:, 0] - x0, c[:, 1] - y0, "r-", lw=0.6)
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.axis("off")
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from controller.slam import relation_error
    from controller.slam.logs import detect_format, read_carmen, read_dat, read_relations

    fmt = detect_format(args.log)
    records = read_carmen(args.log) if fmt == "carmen" else read_dat(args.log)
    if args.every < 1:
        raise SystemExit(f"slam: --every must be ≥ 1, got {args.every}")
    if args.start < 0:
        raise SystemExit(f"slam: --start must be ≥ 0, got {args.start}")
    records = records[:args.limit][args.start::args.every]
    if not records:
        raise SystemExit(f"slam: no scans left (--start {args.start}, --limit {args.limit})")
    config = build_config(fmt, args)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    log(f"slam: {args.log}: {fmt} log, {len(records)} scans; {config}")
    t0 = time.perf_counter()
    c0 = time.process_time()
    step = max(len(records) // 10, 1)

    def progress(k: int, n: int) -> None:
        if k % step == 0 or k == n:
            log(f"slam: {k}/{n} scans, {time.perf_counter() - t0:.1f} s")

    loop = make_loop_closer(config, build_loop_config(args)) if args.loop_closure else None
    times, poses, proc, *deferred = run(records, config, args.odometry, progress, loop)
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - c0
    st = proc.stats
    log(f"slam: {proc.n_map_updates} map updates; beams used {st.used}/{st.total}, dropped: "
        f"nan {st.nan}, inf {st.inf}, zero {st.zero}, short {st.too_short}, long {st.too_long}")
    n = max(len(records), 1)
    refined = (f"; point-to-line refinement moved {proc.n_refined} scans"
               if proc.local_points is not None else "")
    print(f"{len(records)} scans (every {args.every}), {1000 * elapsed / n:.2f} ms/scan wall, "
          f"{1000 * cpu / n:.2f} ms/scan CPU{refined}; gap search on {proc.n_gap_searches} "
          f"scans ({proc.n_gap_replaced} from its candidates, {proc.n_gap_cut} cut by its node "
          f"budget){_cpu(proc.gap_seconds)}; "
          f"recovery search on {proc.n_searches} scans ({proc.n_recovered} replaced the "
          f"match){_cpu(proc.search_seconds)}")
    if loop is not None:
        print(loop_summary(loop))
    if deferred:
        print(defer_summary(deferred[0]))
    if args.out:
        np.savetxt(args.out, np.column_stack((times, poses)), fmt="%.6f")
        log(f"slam: trajectory -> {args.out}")
    if args.map_png:
        save_map_png(proc, args.map_png, poses)
        log(f"slam: map -> {args.map_png}")
    if args.relations:
        # with --every K the skipped scans' poses are interpolated between the kept ones
        rel = read_relations(args.relations)
        if args.limit is not None:
            rel = rel[np.max(rel[:, :2], axis=1) <= times[-1] + 1e-3]
        if args.start > 0:
            rel = rel[np.min(rel[:, :2], axis=1) >= times[0] - 1e-3]
        err = relation_error(times, poses, rel, interpolate=args.every > 1)
        print(f"translation {err.trans_mean:.4f} ± {err.trans_std:.4f} m, rotation "
              f"{err.rot_mean_deg:.3f} ± {err.rot_std_deg:.3f} deg ({err.n} relations, "
              f"max {err.trans_max:.3f} m)")
    return 0
