"""Readers for recorded laser logs (the only module of the package that reads files).

* CARMEN ``.clf`` ``FLASER`` lines (Freiburg SLAM benchmark):
  ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_ts``.
  Beams span 180° counter-clockwise from −90°; the scan's timestamp is ``ipc_timestamp``, the
  third value from the end, which is the time the benchmark's relations refer to.
* BreezySLAM / CoreSLAM ``.dat`` (e.g. ``exp2.dat``): one scan a line, column 0 the timestamp in
  µs, columns 2 and 3 the left and right wheel encoder ticks, columns 24 .. 24 + n − 1 the ranges
  in mm (0 = no return); the line's last token is not a range.
* Freiburg relation files: ``t1 t2 x y z roll pitch yaw`` per line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..kinematics import wrap_angle
from .processor import LaserScan


@dataclass(frozen=True)
class LogRecord:
    """One scan of a log with the odometry pose (x m, y m, θ rad, odometry frame) at that scan."""

    scan: LaserScan
    odom_pose: np.ndarray | None

    @property
    def timestamp(self) -> float:
        return self.scan.timestamp


@dataclass(frozen=True)
class WheelOdometry:
    """Differential-drive encoder model (defaults: the exp2.dat rover of BreezySLAM).

    ticks_per_rev : encoder ticks per wheel revolution.
    wheel_radius : m.
    half_axle : half the distance between the wheels, m.
    """

    ticks_per_rev: float = 2000.0
    wheel_radius: float = 0.077
    half_axle: float = 0.165

    def integrate(self, left_ticks: np.ndarray, right_ticks: np.ndarray) -> np.ndarray:
        """Odometry poses (N, 3) from cumulative tick counts, from the origin (midpoint rule)."""
        k = 2.0 * np.pi * self.wheel_radius / self.ticks_per_rev
        dl = np.diff(np.asarray(left_ticks, dtype=float)) * k
        dr = np.diff(np.asarray(right_ticks, dtype=float)) * k
        ds = 0.5 * (dl + dr)
        dth = (dr - dl) / (2.0 * self.half_axle)
        poses = np.zeros((len(dl) + 1, 3))
        for i in range(len(dl)):
            x, y, th = poses[i]
            mid = th + 0.5 * dth[i]
            poses[i + 1] = (x + ds[i] * np.cos(mid), y + ds[i] * np.sin(mid),
                            float(wrap_angle(th + dth[i])))
        return poses


def detect_format(path: str | Path) -> str:
    """``"carmen"`` if the file has FLASER lines, ``"dat"`` if its lines are all numbers."""
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            tok = line.split()
            if not tok or tok[0].startswith("#"):
                continue
            if tok[0] in ("FLASER", "PARAM", "ODOM", "ROBOTLASER1", "SYNC", "RAWLASER1"):
                return "carmen"
            try:
                [float(t) for t in tok]
            except ValueError:
                continue
            return "dat"
    raise ValueError(f"{path}: no CARMEN FLASER or .dat scan lines found")


def read_carmen(path: str | Path, fov: float = np.pi, range_max: float = 81.9
                ) -> list[LogRecord]:
    """Read the ``FLASER`` scans of a CARMEN log.

    Parameters
    ----------
    fov : field of view in rad, beams evenly spread from −fov/2 (default π, as in CARMEN).
    range_max : readings at or beyond it are "no return" (the SICK code 81.91 m).
    """
    records = []
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            if not line.startswith("FLASER"):
                continue
            tok = line.split()
            n = int(tok[1])
            ranges = np.array(tok[2:2 + n], dtype=float)
            rest = tok[2 + n:]
            odom = np.array(rest[3:6], dtype=float)
            t = float(tok[-3])
            angles = -0.5 * fov + fov * np.arange(n) / max(n - 1, 1)
            records.append(LogRecord(LaserScan(ranges, angles, range_max, t), odom))
    return records


def read_dat(path: str | Path, n_beams: int = 682, fov_deg: float = 240.0,
             first_range_col: int = 24, range_max: float = 4.0,
             odometry: WheelOdometry | None = None, clockwise: bool = False
             ) -> list[LogRecord]:
    """Read a BreezySLAM ``.dat`` log (layout in the module docstring).

    Parameters
    ----------
    n_beams : ranges per line (682 for the URG-04LX).
    fov_deg : field of view in degrees, beams spread evenly, centred on the laser's x axis.
    first_range_col : column of the first range.
    range_max : readings at or beyond it (m) are dropped (URG-04LX: 4 m).
    odometry : wheel model for columns 2 and 3 (default ``WheelOdometry()``).
    clockwise : beams ordered clockwise (the first beam on the left).
    """
    odometry = odometry or WheelOdometry()
    data = np.loadtxt(path, dtype=float, ndmin=2)
    t = data[:, 0] * 1e-6
    ranges = data[:, first_range_col:first_range_col + n_beams] * 1e-3
    fov = np.deg2rad(fov_deg)
    angles = -0.5 * fov + fov * np.arange(n_beams) / (n_beams - 1)
    if clockwise:
        angles = angles[::-1]
    poses = odometry.integrate(data[:, 2], data[:, 3])
    return [LogRecord(LaserScan(ranges[i], angles, range_max, float(t[i])), poses[i])
            for i in range(len(t))]


def read_log(path: str | Path) -> list[LogRecord]:
    """Read a CARMEN or .dat log, detecting the format."""
    return read_carmen(path) if detect_format(path) == "carmen" else read_dat(path)


def read_relations(path: str | Path) -> np.ndarray:
    """Freiburg relations as an array (M, 8): t1 t2 x y z roll pitch yaw (s, m, rad)."""
    rel = np.loadtxt(path, dtype=float, ndmin=2)
    if rel.shape[1] < 8:
        raise ValueError(f"{path}: expected 8 columns, got {rel.shape[1]}")
    return rel[:, :8]


def find_shared_logs(start: str | Path) -> Path | None:
    """The project's shared real logs (``shared/data/slam``) beside ``start`` or one of its
    parents (a clone at ``X/repo`` finds ``X/shared``, a worktree ``X/wt/repo`` too); None if
    there is none."""
    for parent in Path(start).resolve().parents:
        cand = parent / "shared" / "data" / "slam"
        if cand.is_dir():
            return cand
    return None
