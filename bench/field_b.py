"""Field B against the paper's text (issue 11 item 3): where the body passes wall A's tip.

The paper (§V, Fig. 12) gives the one quantitative account of field B: in case 1 "the wheel of
the sixth link of the robot collides with wall A at t = 39 s", its min d_i was 0.08 m "just
before the collision" against a true 0.05 m. Fig. 8/9 (the fields' drawings) are images that
are not in the text this project has, so the path's lateral offset from the tip cannot be read.

This drives field B's path with the autopilot (true pose, the paper's parameters, the case's
sensors) and reports, per link, the closest true approach of its shape (body and wheels) to
wall A, when it happened, and the head's path length then; and link 6's centre distance to
wall A's surface (what d_i measures) with the controller's own min d_i at that moment. If link 6 reaches
the tip near t = 39 s the geometry along the path agrees with the paper's timing; its
clearance then is what the physics gives here.

``python -m bench.field_b [--case 1] [--seed 0] [--duration 120]``
"""

from __future__ import annotations

import argparse
import asyncio
import math

import numpy as np

from console.session import build_sim_session
from controller.kinematics import link_centers
from controller.world.field import field_from_dict, load_field
from hardware.sim.truth import link_clearance


def wall_a_only():
    """Field B's world with wall A alone, for clearances to it."""
    raw = load_field("B").raw
    raw = dict(raw, obstacles=[o for o in raw["obstacles"] if o.get("label") == "wall A"])
    return field_from_dict(raw).world.at(0.0)


def run(case: int, seed: int, duration: float) -> dict:
    s = build_sim_session("B", case=case, pose="truth", seed=seed)
    loop, robot = s.loop, s.loop.robot
    snap_a = wall_a_only()
    n = robot.n
    best = [(math.inf, 0.0, 0.0)] * n  # (clearance to wall A, t, head path length)
    link6 = (math.inf, 0.0, None)  # (centre distance, t, controller min d_i)
    path, prev, done = 0.0, None, False

    def observe(rec) -> None:
        nonlocal path, prev, link6, done
        q = np.asarray(rec.meas.truth.q_true, dtype=float)
        if prev is not None:
            path += float(np.hypot(*(q[:2] - prev[:2])))
        prev = q
        clear, _ = link_clearance(q, snap_a, robot)
        for i in range(n):
            if clear[i] < best[i][0]:
                best[i] = (float(clear[i]), rec.t, path)
        d6 = float(snap_a.point_distances(link_centers(q, robot.l)[5]).min())
        if d6 < link6[0]:  # the controller's own min d_i, links 2..n (eq. 9)
            est = float(np.min(rec.terms.d[1:])) if rec.terms is not None else math.inf
            link6 = (d6, rec.t, est)
        done = bool(np.linalg.norm(q[:2] - s.field.goal_center) <= s.field.goal_radius)

    loop.observers.append(observe)
    asyncio.run(loop.run(duration=duration, until=lambda: done))
    return {"links": best, "link6_centre": link6, "t_end": loop.sim_time(), "path": path}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=120.0)
    a = ap.parse_args()
    r = run(a.case, a.seed, a.duration)
    print(f"field B, case {a.case}, seed {a.seed}: {r['t_end']:.1f} s, head path {r['path']:.2f} m")
    print("link  closest to wall A (m)   at t (s)   head path then (m)")
    for i, (c, t, p) in enumerate(r["links"], start=1):
        print(f"{i:4d}  {c:21.3f}   {t:8.1f}   {p:18.2f}")
    d6, t6, est = r["link6_centre"]
    print(f"link 6 centre closest to wall A: {d6:.3f} m at t = {t6:.1f} s "
          f"(controller's min d_i then {est:.3f} m); paper: wheel of link 6 hits wall A at "
          f"t = 39 s, min d_i 0.08 m vs true 0.05 m")


if __name__ == "__main__":
    main()
