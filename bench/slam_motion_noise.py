"""The platform's white-noise acceleration densities from a dense SLAM trajectory (docs/slam.md,
"Gaps", item 6): where ``gap_accel_psd`` and ``gap_angular_accel_psd`` come from.

For every scan i and a gap of K scans, the constant-velocity prediction of pose i from poses
i − 2K and i − K (the motion between them repeated, ``compose(p₁, relative(p₀, p₁))``) misses
pose i by e (x, y in the predicted frame, θ). A constant-velocity model driven by continuous
white-noise acceleration of density q has the variance q·dt³/3 after dt s, so the mean of
3e²/dt³ estimates q: per axis for x and y (q_xy), and for θ (q_θ). Printed for K = 2, 4, 8
with the RMS heading error and what q_θ predicts for it.

    snake-console slam ../shared/data/slam/mit-csail.clf --out traj.txt
    python -m bench.slam_motion_noise traj.txt
"""

from __future__ import annotations

import sys

import numpy as np

from controller.slam.se2 import compose, relative


def psd_table(times: np.ndarray, poses: np.ndarray, gaps=(2, 4, 8)) -> list[dict]:
    """One row per gap K: dt (median, s), q_xy (m²/s³ per axis), q_θ (rad²/s³), RMS heading
    error (deg). ``times`` (N,) s, ``poses`` (N, 3) (x m, y m, θ rad)."""
    rows = []
    for k in gaps:
        e = np.array([relative(compose(poses[i - k], relative(poses[i - 2 * k], poses[i - k])),
                               poses[i]) for i in range(2 * k, len(poses))])
        dt = times[2 * k:] - times[k:-k]
        rows.append({"K": k, "dt": float(np.median(dt)),
                     "q_xy": float(np.mean(3 * 0.5 * (e[:, 0] ** 2 + e[:, 1] ** 2) / dt ** 3)),
                     "q_theta": float(np.mean(3 * e[:, 2] ** 2 / dt ** 3)),
                     "rms_heading_deg": float(np.degrees(np.sqrt(np.mean(e[:, 2] ** 2))))})
    return rows


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__)
        return 2
    data = np.loadtxt(argv[0])
    rows = psd_table(data[:, 0], data[:, 1:])
    q_th = max(r["q_theta"] for r in rows)
    for r in rows:
        pred = np.degrees(np.sqrt(q_th * r["dt"] ** 3 / 3))
        print(f"K={r['K']} dt={r['dt']:.3f} s: q_xy {r['q_xy']:.3f} m²/s³, q_θ "
              f"{r['q_theta']:.3f} rad²/s³; RMS heading error {r['rms_heading_deg']:.1f}° "
              f"(the largest q_θ predicts {pred:.1f}°)")
    print(f"largest: q_xy {max(r['q_xy'] for r in rows):.3f}, q_θ {q_th:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
