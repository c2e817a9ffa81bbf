"""Log readers and SLAM on the shared real logs (/work/shared/data/slam, ../shared/data in CI).

The MIT CSAIL run is the Freiburg benchmark: the translational relation error must clearly beat
the published scan-matching figure (0.106 m) and reach the particle-filter level (0.049 m).
"""

from __future__ import annotations

import argparse
import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

from console.commands import slam as slam_cmd
from controller.slam import relation_error
from controller.slam.logs import (
    WheelOdometry,
    detect_format,
    find_shared_logs,
    read_carmen,
    read_dat,
    read_relations,
)

DATA = find_shared_logs(Path(__file__).parents[2]) or Path("../shared/data/slam")
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="shared SLAM logs (shared/data/slam) "
                                "not found beside the repository or its parents")

FLASER = ("FLASER 3 1.00 81.91 2.50 1.0 2.0 0.5 1.1 2.1 0.6 1134864629.895182 nohost "
          "424.077432\n")


# -- parsers on small synthetic files (always run) ------------------------------------------------
def test_carmen_parser_takes_ipc_timestamp_and_odometry(tmp_path):
    f = tmp_path / "a.clf"
    f.write_text("# comment\nPARAM x 1\nODOM 1 2 3 0 0 0 5.0 h 5.0\n" + FLASER)
    assert detect_format(f) == "carmen"
    (rec,) = read_carmen(f)
    assert rec.timestamp == 1134864629.895182
    assert rec.scan.ranges.tolist() == [1.0, 81.91, 2.5]
    assert rec.scan.angles == pytest.approx([-np.pi / 2, 0.0, np.pi / 2])
    assert rec.odom_pose.tolist() == [1.1, 2.1, 0.6]
    assert rec.scan.range_max < 81.91                # the no-return code is dropped


def test_dat_parser_layout_and_wheel_odometry(tmp_path):
    n = 682
    rows = []
    for k, (left, right) in enumerate(((1000, 1000), (1000 + 2000, 1000 + 2000),
                                       (3000 - 100, 3000 + 100))):
        ranges = np.full(n, 1500)
        ranges[:5] = 0
        rows.append(" ".join(map(str, [1_000_000 * k + 5, 0, left, right] + [0] * 20
                                   + ranges.tolist() + [7])))
    f = tmp_path / "b.dat"
    f.write_text("\n".join(rows) + "\n")
    assert detect_format(f) == "dat"
    recs = read_dat(f)
    assert [r.timestamp for r in recs] == pytest.approx([5e-6, 1.000005, 2.000005])
    assert recs[0].scan.ranges.shape == (n,)
    assert recs[0].scan.ranges[10] == pytest.approx(1.5)
    assert (recs[0].scan.ranges[:5] == 0).all()
    fov = np.deg2rad(240.0)
    assert recs[0].scan.angles[[0, -1]] == pytest.approx([-fov / 2, fov / 2])
    # one wheel revolution straight ahead = 2π · 0.077 m
    assert recs[1].odom_pose == pytest.approx([2 * np.pi * 0.077, 0.0, 0.0])
    dth = (200 * 2 * np.pi * 0.077 / 2000) / (2 * 0.165)
    assert recs[2].odom_pose[2] == pytest.approx(dth)
    assert WheelOdometry().integrate([0, 0], [0, 0]).shape == (2, 3)


# -- the real logs -----------------------------------------------------------------------------
@needs_data
def test_real_logs_parse():
    recs = read_carmen(DATA / "mit-csail.clf")
    assert len(recs) == 1988
    assert all(r.scan.ranges.shape == (361,) for r in recs)
    times = np.array([r.timestamp for r in recs])
    assert np.all(np.diff(times) > 0)
    rel = read_relations(DATA / "mit-csail.relations")
    assert rel.shape == (1172, 8)
    t = rel[:, :2].ravel()
    k = np.searchsorted(times, t).clip(1, len(times) - 1)
    gap = np.minimum(np.abs(times[k] - t), np.abs(times[k - 1] - t))
    assert gap.max() < 1e-4                         # every relation time is a scan time
    dat = read_dat(DATA / "exp2.dat")
    assert len(dat) == 641
    assert dat[0].scan.ranges.shape == (682,)
    assert np.all(np.diff([r.timestamp for r in dat]) > 0)


def _run_cli(log: Path, tmp_path: Path, *extra: str) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    slam_cmd.add_arguments(parser)
    args = parser.parse_args([str(log), "--quiet", *extra])
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = slam_cmd.main(args)
    return rc, out.getvalue()


@needs_data
@pytest.mark.slow
@pytest.mark.parametrize("odometry", [True, False], ids=["odometry", "scan-only"])
def test_mit_csail_relation_error_beats_published_scan_matching(tmp_path, odometry):
    traj = tmp_path / "traj.txt"
    png = tmp_path / "map.png"
    extra = ["--relations", str(DATA / "mit-csail.relations"), "--out", str(traj),
             "--map", str(png)] + (["--odometry"] if odometry else [])
    rc, stdout = _run_cli(DATA / "mit-csail.clf", tmp_path, *extra)
    assert rc == 0
    last = stdout.strip().splitlines()[-1]
    assert last.startswith("translation ")
    data = np.loadtxt(traj)
    assert data.shape == (1988, 4)
    assert data[0, 0] == pytest.approx(1134864629.895182, abs=1e-6)
    err = relation_error(data[:, 0], data[:, 1:], read_relations(DATA / "mit-csail.relations"))
    assert f"{err.trans_mean:.4f}" in last
    # published (Kümmerle et al. 2009): scan matching 0.106 ± 0.325 m, RBPF 0.049 ± 0.049 m
    assert err.trans_mean < 0.05
    assert err.trans_std < 0.1
    assert err.rot_mean_deg < 1.0
    assert png.stat().st_size > 10_000


@needs_data
@pytest.mark.slow
def test_exp2_runs_and_counts_no_return_beams(tmp_path):
    from controller.slam import SlamConfig

    recs = read_dat(DATA / "exp2.dat")
    cfg = SlamConfig(**slam_cmd.FORMAT_DEFAULTS["dat"])
    times, poses, proc = slam_cmd.run(recs, cfg, use_odometry=True)
    zeros = sum(int((r.scan.ranges == 0).sum()) for r in recs)
    assert proc.stats.zero == zeros > 0
    assert proc.stats.total == 641 * 682
    assert proc.stats.used + proc.stats.dropped == proc.stats.total
    assert np.isfinite(poses).all()
    # the path length agrees with the wheel odometry within 10 %
    odo = np.array([r.odom_pose for r in recs])
    l_odo = np.hypot(*np.diff(odo[:, :2], axis=0).T).sum()
    l_slam = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert abs(l_slam / l_odo - 1.0) < 0.1
    slam_cmd.save_map_png(proc, str(tmp_path / "exp2.png"), poses)
    assert (tmp_path / "exp2.png").stat().st_size > 10_000


@needs_data
def test_every_k_keeps_every_kth_scan_and_reports_recoveries(tmp_path):
    """``--every 4`` on a slice of MIT CSAIL (the first 400 scans: 100 kept, steps of 0.8 s):
    the trajectory has the kept scans, the summary names the recovery searches and the time
    per scan, and the printed relation error is the interpolated one of that trajectory."""
    traj = tmp_path / "traj.txt"
    rc, stdout = _run_cli(DATA / "mit-csail.clf", tmp_path, "--limit", "400", "--every", "4",
                          "--relations", str(DATA / "mit-csail.relations"), "--out", str(traj))
    assert rc == 0
    summary, last = stdout.strip().splitlines()[-2:]
    assert summary.startswith("100 scans (every 4)") and "ms/scan" in summary
    assert "recovery search on" in summary and "gap search on" in summary
    data = np.loadtxt(traj)
    recs = read_carmen(DATA / "mit-csail.clf")
    assert data[:, 0] == pytest.approx([r.timestamp for r in recs[:400:4]])
    rel = read_relations(DATA / "mit-csail.relations")
    rel = rel[rel[:, :2].max(axis=1) <= data[-1, 0] + 1e-3]
    err = relation_error(data[:, 0], data[:, 1:], rel, interpolate=True)
    assert f"{err.trans_mean:.4f}" in last and f"({len(rel)} relations" in last
    assert len(rel) > 50 and np.isfinite(err.trans_mean)
    assert err.trans_mean < 0.05                       # measured 0.035 (issue 12's target)


@needs_data
def test_every_8_on_a_slice_of_mit_csail_holds_with_the_gap_search(tmp_path):
    """``--every 8 --limit 400`` (50 scans kept, 1.7 s and up to 2 m / 160° between them),
    scan only: the gap search keeps the relation error under 0.1 m (measured 0.067 m; without
    it, ``--set gap_search=0``, 0.44 m, max 7.2 m), and it ran on the kept scans."""
    rc, stdout = _run_cli(DATA / "mit-csail.clf", tmp_path, "--limit", "400", "--every", "8",
                          "--relations", str(DATA / "mit-csail.relations"))
    assert rc == 0
    summary, last = stdout.strip().splitlines()[-2:]
    searched = int(summary.split("gap search on ")[1].split(" scans")[0])
    assert searched >= 40
    mean = float(last.split()[1])
    assert last.startswith("translation") and mean < 0.1


@needs_data
def test_every_8_with_deferred_gap_decisions_on_a_slice_of_mit_csail(tmp_path):
    """``--set gap_defer=1`` (docs/slam.md, "A way back from a wrong match") on the same
    slice: the forks are summarised, the trajectory has one pose a kept scan, the relation
    error stays under 0.1 m (measured 0.0664, as without it); scan only, so ``--odometry``
    is refused."""
    traj = tmp_path / "traj.txt"
    rc, stdout = _run_cli(DATA / "mit-csail.clf", tmp_path, "--limit", "400", "--every", "8",
                          "--relations", str(DATA / "mit-csail.relations"), "--out", str(traj),
                          "--set", "gap_defer=1")
    assert rc == 0
    deferred, last = stdout.strip().splitlines()[-2:]
    assert deferred.startswith("deferred gap decisions: ") and " forks (" in deferred
    assert np.loadtxt(traj).shape == (50, 4)
    assert last.startswith("translation") and float(last.split()[1]) < 0.1
    with pytest.raises(SystemExit, match="scan only"):
        _run_cli(DATA / "mit-csail.clf", tmp_path, "--limit", "40", "--every", "8",
                 "--odometry", "--set", "gap_defer=1")


@needs_data
def test_every_k_on_exp2_keeps_the_path_length():
    from controller.slam import SlamConfig

    recs = read_dat(DATA / "exp2.dat")[::2]
    cfg = SlamConfig(**slam_cmd.FORMAT_DEFAULTS["dat"])
    _, poses, proc = slam_cmd.run(recs, cfg, use_odometry=True)
    odo = np.array([r.odom_pose for r in recs])
    l_odo = np.hypot(*np.diff(odo[:, :2], axis=0).T).sum()
    l_slam = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert abs(l_slam / l_odo - 1.0) < 0.1


@needs_data
def test_loop_closure_flag_on_a_slice_of_mit_csail(tmp_path):
    """``--loop-closure`` on the first 250 scans: every scan a graph node, constraints found
    against the finished submaps, and the trajectory written and scored is the graph's."""
    traj = tmp_path / "traj.txt"
    rc, stdout = _run_cli(DATA / "mit-csail.clf", tmp_path, "--limit", "250", "--loop-closure",
                          "--loop-set", "submap_scans=20", "--relations",
                          str(DATA / "mit-csail.relations"), "--out", str(traj))
    assert rc == 0
    lines = stdout.strip().splitlines()
    summary = next(line for line in lines if line.startswith("loop closure:"))
    assert "250 nodes" in summary and "solves" in summary
    constraints = int(summary.split(" nodes, ")[1].split(" constraints")[0])
    assert constraints > 0
    data = np.loadtxt(traj)
    assert data.shape == (250, 4) and np.isfinite(data).all()
    rel = read_relations(DATA / "mit-csail.relations")
    rel = rel[rel[:, :2].max(axis=1) <= data[-1, 0] + 1e-3]
    err = relation_error(data[:, 0], data[:, 1:], rel)
    assert f"{err.trans_mean:.4f}" in lines[-1]
    assert err.trans_mean < 0.05  # the front end alone: 0.02 m on this slice
