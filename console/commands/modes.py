"""``snake-console modes --check``: what the body model says about every mode (docs/body.md).

For each mode of the full set (every choice of lifted links that leaves three wheeled links
grounded, 219 for n = 9) one JSON line: the lifted links, the smallest floor clearance of
their wheels, the head's pitch, the peak static pitch torque and the joint that needs it,
whether the body model realises the mode and the pitch servos can hold it, why not, and
whether the mode is in the paper's reduced set. The last line is the summary: how many modes
remain in ``full`` and ``reduced`` for this robot, and every dropped mode with its reason.
"""

from __future__ import annotations

import argparse
import json


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--check", action="store_true", required=True,
                   help="rest the body at every mode's pitch references and check it")
    p.add_argument("--config", help="robot config (TOML/JSON); default the default robot")
    p.add_argument("--figure", metavar="FILE.png",
                   help="also draw the body's side view for a few modes (docs/body.md)")


def check(robot) -> tuple[list[dict], dict]:
    """Per-mode rows and the summary for a robot."""
    from controller.mode_check import check_modes
    from controller.modes import full_modes, reduced_modes

    full = full_modes(robot.n)
    reduced = set(reduced_modes(robot.n))
    rows = []
    for k, c in enumerate(check_modes(tuple(full), robot)):
        rows.append({"mode": k, **c.to_dict(), "reduced": c.lifted in reduced})
    kept = [r for r in rows if r["feasible"]]
    summary = {
        "n": robot.n, "full": len(rows), "full_feasible": len(kept),
        "reduced": len(reduced), "reduced_feasible": sum(1 for r in kept if r["reduced"]),
        "lift_clearance": robot.lift_clearance, "pitch_stall_torque": robot.pitch_stall_torque,
        "max_peak_torque_feasible": max((r["peak_torque"] for r in kept), default=None),
        "dropped": [{"lifted": r["lifted"], "reason": r["reason"]} for r in rows
                    if not r["feasible"]]}
    return rows, summary


def main(args: argparse.Namespace) -> int:
    from controller.robot import load_robot

    robot = load_robot(args.config)
    rows, summary = check(robot)
    for row in rows:
        print(json.dumps(row))
    if args.figure:
        side_view(robot, args.figure)
        summary["figure"] = args.figure
    print(json.dumps({"summary": summary}), flush=True)
    return 0


FIGURE_MODES = ([], [3, 4], [5], [9], [2, 3], [7, 8, 9])


def _outline(psi, robot):
    """Side view (u, z) in the floor frame: axis polyline, wheel centres, caster, pose."""
    import numpy as np

    from controller.body import _shape, rest

    pose = rest(np.asarray(psi, float), robot)
    gamma, axles, c, _, _, _, _, _ = _shape(np.asarray(psi, float)[None], robot)
    a = float(pose.tilt)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    floor = float(pose.z[0])  # the head centre's height
    l = robot.l
    d0 = np.array([np.cos(gamma[0, 0]), np.sin(gamma[0, 0])])
    dn = np.array([np.cos(gamma[0, -1]), np.sin(gamma[0, -1])])
    pts = np.vstack([-l * d0, np.zeros(2), axles[0], axles[0, -1] + l * dn])
    world = pts @ R.T + [0.0, floor]
    return world, pose


def side_view(robot, path: str, modes=FIGURE_MODES) -> None:
    """The body in the vertical plane, resting on the floor at each mode's pitch references,
    height changes exaggerated ×5, with the rule the model replaced for mode {3, 4}."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from controller.body import pitch_reference
    from controller.mode_check import check_mode

    old = np.zeros(robot.n - 1)
    old[1], old[3] = 0.1, -0.1  # the old rule for {3, 4}: ψ_2 = +δ, ψ_4 = −δ
    cases = [(f"mode {sorted(m) or '{}'}", pitch_reference(frozenset(m), robot),
              check_mode(frozenset(m), robot)) for m in modes]
    cases.append(("old rule for {3, 4} (ψ_2 = +0.1, ψ_4 = −0.1)", old, None))
    fig, axes = plt.subplots(len(cases), 1, figsize=(9, 1.3 * len(cases)), sharex=True)
    ex, r = 5.0, robot.wheel_radius

    def show(z):  # a height on the display: the axis at r, its changes ×ex
        return 1000 * (r + ex * (np.asarray(z) - r))

    for ax, (title, psi, chk) in zip(axes, cases, strict=True):
        axis, pose = _outline(psi, robot)
        ax.axhline(0, color="0.3", lw=1)
        ax.plot(axis[:, 0], show(axis[:, 1]), color="tab:blue", lw=3, solid_capstyle="butt")
        for k, (u, _) in enumerate(axis[2:-1]):
            zc = pose.z[k + 1]
            col = "k" if pose.contact[k] else "magenta"
            bottom = show(zc) - 1000 * r  # the wheel, true size, under its exaggerated axle
            ax.plot([u, u], [show(zc), bottom], color=col, lw=1.5)
            ax.plot([u - 0.015, u + 0.015], [bottom, bottom], color=col, lw=2.5)
            ax.plot(u, show(zc), "o", ms=5, color=col)
        hu, hz = axis[1]
        bottom = show(hz) - 1000 * robot.caster_height
        ax.plot([hu], [bottom], "v", color="k" if pose.caster else "magenta", ms=7)
        ax.plot([pose.cog[0]], [show(pose.cog[1])], "+", color="tab:red", ms=10, mew=2)
        note = "" if chk is None else (
            f": feasible, head pitch {chk.head_pitch:+.3f} rad, peak torque "
            f"{chk.peak_torque:.2f} N·m" if chk.feasible else f": dropped, {chk.reason}")
        if chk is None:
            lifted = [int(k) + 2 for k in np.flatnonzero(~pose.contact)]
            note = f": off the floor {lifted}" + ("" if pose.caster else " and the caster")
        ax.set_title(title + note, fontsize=8, loc="left")
        ax.set_ylim(-8, 95)
        ax.set_ylabel("z (mm)", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("u: distance behind the head centre (m). Height changes ×5 (wheels true "
                        "size). Black: on the floor, magenta: off it; + centre of gravity; "
                        "▼ caster", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
