"""``snake-console run``: a headless run (docs/design.md §9).

Nobody drives, so a run says what does: ``--autopilot`` (pure pursuit along the field's
path, through the head's local check unless ``--no-head-check``), ``--goal X,Y`` (the head
plans its own way there on the SLAM map, docs/autonomy.md) or ``--explore`` (frontiers until
none is reachable). For the last two the operator stand-in holds the autonomy enable.

On the simulator it runs as fast as the CPU allows. With ``--bus`` (and ``--laser``) it runs
in real time on the robot's serial devices (a real robot placed at the field's start, or
``snake-console emulate``), the autopilot steering from the loop's own pose estimate.

Prints a progress bar on a terminal (stderr) and, as its last stdout line, one JSON summary:
collisions, true minimum clearance, goal reached, sim and wall time, pose error (the ground
truth figures only on the simulator).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--field", default="A", help="a shipped field (A, B, C, moving) or a field file")
    p.add_argument("--case", default="1", help="obstacle source: 1 sensors, 2 map, 3 both, "
                   "or 'oracle' (true geometry, tests only)")
    p.add_argument("--obstacles", choices=["oracle"], help="same as --case oracle")
    p.add_argument("--pose", choices=["truth", "odometry", "slam"], default="slam",
                   help="pose source: slam (default, as on the robot), truth (the simulator's "
                   "ground truth, for tests and analysis), odometry")
    p.add_argument("--slam-prior", choices=["odometry", "command", "none"], default="odometry",
                   help="the SLAM's motion prior: kinematic odometry (default), the commanded "
                   "velocity, or none (the paper's pure Hector)")
    p.add_argument("--slam-loop-closure", action="store_true",
                   help="loop closure in the live SLAM worker (with --bus; off by default, "
                   "docs/slam.md \"Loop closure\")")
    p.add_argument("--slam-set", action="append", default=[], metavar="KEY=VALUE",
                   help="any SlamConfig field over the snake's SLAM defaults, e.g. --slam-set "
                   "refine=1 (repeatable; with --pose slam; docs/slam.md)")
    p.add_argument("--duration", type=float, default=120.0, help="simulated seconds (max)")
    p.add_argument("--autopilot", action="store_true", help="pure pursuit along the field's path")
    p.add_argument("--goal", metavar="X,Y", help="plan the head's way to (X, Y) (m, map frame) "
                   "on the SLAM map; 'field' for the field's goal")
    p.add_argument("--goal-radius", type=float, default=0.2,
                   help="with --goal X,Y: the goal disc's radius (m) that counts as reached")
    p.add_argument("--explore", action="store_true",
                   help="frontier-based exploration until no frontier is reachable")
    p.add_argument("--no-head-check", action="store_true",
                   help="--autopilot without the head's local check (the paper's operator)")
    p.add_argument("--record", metavar="FILE.mcap", help="record the session")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--modes", choices=["reduced", "full"], default="reduced")
    p.add_argument("--no-avoid", action="store_true", help="a_o = 0 (obstacle avoidance off)")
    p.add_argument("--config", help="robot config (TOML/JSON)")
    p.add_argument("--rate", type=float, default=100.0, help="control rate (Hz)")
    p.add_argument("--speed", type=float, default=0.05, help="autopilot speed v_t (m/s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--autopilot-pose", choices=["truth", "estimate"], default="truth",
                   help="what the simulated autopilot steers from (the real robot: estimate)")
    p.add_argument("--bus", help="run on the real robot: serial device of the servo bus")
    p.add_argument("--laser", help="with --bus: serial device of the Hokuyo laser")


def run_headless(args: argparse.Namespace, progress=None) -> dict:
    """Run one session from parsed arguments and return its summary."""
    from controller.params import ControllerParams
    from controller.robot import load_robot

    case = "oracle" if args.obstacles == "oracle" else (int(args.case) if args.case.isdigit()
                                                       else args.case)
    goal, explore = getattr(args, "goal", None), getattr(args, "explore", False)
    if sum(map(bool, (args.autopilot, goal, explore))) != 1:
        raise SystemExit("run: give one of --autopilot, --goal X,Y or --explore (there is no "
                         "operator)")
    robot = load_robot(args.config)
    params = ControllerParams(mode_set=args.modes, a_o=0.0 if args.no_avoid else 30.0)
    settings = slam_settings(args)
    if getattr(args, "bus", None):
        return _run_bus(args, case, params, progress, settings)
    if getattr(args, "slam_loop_closure", False):
        raise SystemExit("run: --slam-loop-closure runs in the live SLAM worker, i.e. with "
                         "--bus; headless runs keep the SLAM inline (for the logs: "
                         "snake-console slam LOG --loop-closure)")
    from controller.navigation.params import load_navigation

    return simulate(args.field, case=case, pose=args.pose, seed=args.seed, robot=robot,
                    params=params, duration=args.duration, rate=args.rate, speed=args.speed,
                    autopilot_pose=getattr(args, "autopilot_pose", "truth"), record=args.record,
                    progress=progress, slam_prior=getattr(args, "slam_prior", "odometry"),
                    goal=goal, goal_radius=getattr(args, "goal_radius", 0.2), explore=explore,
                    head_check=args.autopilot and not getattr(args, "no_head_check", False),
                    nav=load_navigation(args.config), slam_settings=settings)


def slam_settings(args: argparse.Namespace) -> dict:
    """``--slam-set KEY=VALUE`` items as typed :class:`~controller.slam.SlamConfig` fields."""
    from controller.slam import SlamConfig

    from .settings import parse_settings

    items = getattr(args, "slam_set", None) or []
    if items and args.pose != "slam":
        raise SystemExit(f"run: --slam-set needs --pose slam (this run's pose is {args.pose})")
    return parse_settings(items, SlamConfig(), "--slam-set", "run")


def simulate(field, case, pose: str, seed: int, robot, params, duration: float,
             rate: float = 100.0, speed: float = 0.05, autopilot_pose: str = "truth",
             record: str | None = None, progress=None, slam_prior: str = "odometry",
             goal: str | None = None, goal_radius: float = 0.2, explore: bool = False,
             head_check: bool = False, nav=None, slam_settings: dict | None = None) -> dict:
    """One headless simulated run (``run`` and every sweep run): the summary of
    :class:`~console.record.analysis.RunMonitor` plus sim and wall time.

    ``field`` is a :class:`~controller.world.field.Field`, a shipped name or a file. The head
    follows the autopilot (``head_check``: with the autonomy's local check of the head,
    docs/autonomy.md §3; False is the paper's operator), or with ``goal`` ("X,Y" in m, map
    frame, or "field") plans its own way there, or with ``explore`` explores. The run stops
    one second after the goal is reached (or the autonomy's task ends), or after
    ``duration`` s. ``slam_settings`` are :class:`~controller.slam.SlamConfig` fields over
    the snake's SLAM defaults (``--slam-set``), with ``pose`` "slam".
    """
    from console.operator.autonomy import held_autonomy
    from console.record.analysis import RunMonitor
    from console.schema.actions import ExploreAction, GoalAction
    from controller.navigation.params import NavParams

    from ..session import build_sim_session

    nav = nav or NavParams()
    autonomous = bool(goal or explore)
    session = build_sim_session(field, case=case, pose=pose, seed=seed, robot=robot,
                                params=params, rate=rate, speed=speed,
                                autopilot_pose=autopilot_pose, slam_prior=slam_prior,
                                autopilot=not autonomous,
                                command_source=held_autonomy if autonomous else None,
                                head_check=head_check and not autonomous,
                                nav=nav.updated(speed=speed), slam_settings=slam_settings)
    loop, fld = session.loop, session.field
    center, radius = fld.goal_center, fld.goal_radius
    if goal and goal != "field":
        center, radius = _parse_goal(goal), goal_radius
    monitor = RunMonitor(robot, center, radius)
    loop.observers.append(monitor)
    if progress is not None:
        loop.observers.append(lambda rec: progress(rec.t, duration))
    if record:
        loop.start_recording(record)
    if goal:
        loop.post(GoalAction(x=float(center[0]), y=float(center[1]),
                             tolerance=min(nav.goal_tolerance, radius / 2)))
    elif explore:
        loop.post(ExploreAction())
    wall0 = time.perf_counter()
    settle = [None]
    autonomy = session.autonomy

    def done() -> bool:  # stop one second after the end, so the robot is seen at rest
        ended = (autonomy is not None and autonomy.navigator.report.task is not None
                 and not autonomy.navigator.active)  # its task was set, and is over
        finished = ended if autonomous else (monitor.goal_reached or ended)
        if finished and settle[0] is None:
            settle[0] = loop.sim_time()
        return settle[0] is not None and loop.sim_time() >= settle[0] + 1.0

    asyncio.run(loop.run(duration=duration, until=done))
    wall = time.perf_counter() - wall0
    sim = loop.sim_time()
    out = {"field": fld.name, "case": case, "pose": pose,
           "slam_prior": slam_prior if pose == "slam" else None,
           "slam_settings": dict(slam_settings or {}) if pose == "slam" else None, "seed": seed,
           "modes": params.mode_set, "a_o": params.a_o, **monitor.summary(),
           "sim_time": round(sim, 3), "wall_time": round(wall, 3),
           "realtime_factor": round(sim / wall, 2) if wall > 0 else None,
           "mode_switches": sum(1 for e in loop.events if e["type"] == "mode_switch"),
           "range_self_masked": int(session.backend.health().metrics.get("range_self_masked", 0)),
           "faults": [e for e in loop.events if e["type"] == "fault"][:5]}
    if goal:
        out["goal"] = {"center": [float(center[0]), float(center[1])], "radius": radius}
    if autonomy is not None:
        out["autonomy"] = autonomy.summary()
    if record:
        out["record"] = record
    return out


def _parse_goal(text: str):
    import numpy as np

    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise SystemExit(f"run: --goal takes X,Y in metres (or 'field'), got {text!r}") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise SystemExit(f"run: --goal must be finite, got {text!r}")
    return np.array([x, y])


def _run_bus(args: argparse.Namespace, case, params, progress, slam_settings: dict) -> dict:
    """The same run on the serial devices, in real time (no ground truth here)."""
    from ..session import build_bus_session

    if not args.autopilot:
        raise SystemExit("run --bus: only --autopilot for now (the robot has no ground truth to "
                         "judge a goal by)")
    session = build_bus_session(args.bus, args.laser, args.config, case=case, pose=args.pose,
                                params=params, field=args.field, autopilot=True,
                                rate=args.rate, speed=args.speed,
                                slam_prior=getattr(args, "slam_prior", "odometry"),
                                head_check=not getattr(args, "no_head_check", False),
                                slam_loop_closure=getattr(args, "slam_loop_closure", False),
                                slam_settings=slam_settings)
    loop, fld = session.loop, session.field
    head: list[list[float]] = []
    loop.observers.append(lambda rec: head.append([round(rec.t, 3), *map(float, rec.q[:3])]))
    if progress is not None:
        loop.observers.append(lambda rec: progress(rec.t, args.duration))
    if args.record:
        loop.start_recording(args.record)
    settle = [None]

    def done() -> bool:  # one second after the estimated head pose reaches the goal
        if settle[0] is None and head and _in_goal(head[-1][1:3], fld):
            settle[0] = loop.sim_time()
        return settle[0] is not None and loop.sim_time() >= settle[0] + 1.0

    from console.runtime.thread import LoopThread

    wall0 = time.perf_counter()
    LoopThread(loop, duration=args.duration, until=done).start().join()  # real-time thread
    statuses: dict[str, int] = {}
    for e in loop.events:
        if e["type"] in ("fault", "halt", "device"):
            statuses[e["type"]] = statuses.get(e["type"], 0) + 1
    return {"field": fld.name, "case": case, "pose": args.pose, "backend": "bus", "bus": args.bus,
            "laser": args.laser, "goal_reached_estimate": settle[0] is not None,
            "goal_time_estimate": settle[0], "wall_time": round(time.perf_counter() - wall0, 3),
            "sim_time": round(loop.sim_time(), 3), "ticks": loop.tick_count,
            "missed_deadlines": loop.stats.missed,
            "last_status": None if loop.last is None else loop.last.status.value,
            "events": statuses, "faults": [e for e in loop.events if e["type"] == "fault"][:5],
            "head_estimate": head[::100]}


def _in_goal(xy, fld) -> bool:
    return float(((xy[0] - fld.goal_center[0]) ** 2 + (xy[1] - fld.goal_center[1]) ** 2) ** 0.5) \
        <= fld.goal_radius


def progress_bar(stream=None):
    """A one-line progress bar on a terminal; None elsewhere (CI logs stay clean)."""
    stream = stream or sys.stderr
    if not stream.isatty():
        return None
    last = [0.0]

    def show(t: float, total: float) -> None:
        now = time.monotonic()
        if now - last[0] < 0.2 and t < total:
            return
        last[0] = now
        frac = min(t / total, 1.0) if total else 1.0
        bar = "#" * int(40 * frac)
        stream.write(f"\r[{bar:<40s}] {t:6.1f}/{total:.0f} s")
        stream.flush()
    return show


def main(args: argparse.Namespace) -> int:
    show = None if args.quiet else progress_bar()
    summary = run_headless(args, show)
    if show is not None:
        sys.stderr.write("\n")
    print(json.dumps(summary), flush=True)
    return 0
