"""``snake-console demo``: the operator console with the simulator (DESIGN §9, §10).

FastAPI/uvicorn on 127.0.0.1:8000 serves the page and the API; viser runs on a loopback port
behind the /viser proxy; the simulator runs field A in real time, the autopilot off: the
operator drives. A non-loopback ``--host`` needs an access token (``--token`` or generated).
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--field", default="A", help="a shipped field (A, B, C, moving) or a field file")
    p.add_argument("--case", type=int, choices=[1, 2, 3], default=3, help="obstacle source")
    p.add_argument("--pose", choices=["slam", "truth", "odometry"], default="slam")
    p.add_argument("--modes", choices=["reduced", "full"], default="reduced")
    p.add_argument("--host", default="127.0.0.1", help="public address (loopback by default)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--token", help="access token (required off loopback; generated if absent)")
    p.add_argument("--record", metavar="FILE.mcap", help="record from the start")
    p.add_argument("--recordings", default="recordings", help="folder for recordings")
    p.add_argument("--config", help="robot config (TOML/JSON)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-scene", action="store_true", help="no 3D view (API and page only)")


def main(args: argparse.Namespace) -> int:
    from controller.params import ControllerParams
    from controller.robot import load_robot
    from hardware.backend import WallClock

    from ..live import console_app
    from ..scheduler import AheadScheduler
    from ..session import build_sim_session
    from ..teleop import TeleopGate
    from ..web import ConsoleSettings
    from ..web.server import serve

    robot = load_robot(args.config)
    gate = TeleopGate()
    session = build_sim_session(args.field, case=args.case, pose=args.pose, seed=args.seed,
                                robot=robot, params=ControllerParams(mode_set=args.modes),
                                autopilot=False, command_source=gate.command, clock=WallClock(),
                                recordings_dir=args.recordings)
    session.loop.scheduler = AheadScheduler()
    if args.record:
        session.loop.start_recording(args.record)
    settings = ConsoleSettings(host=args.host, port=args.port, token=args.token,
                               scene=not args.no_scene).with_token()
    app, _ = console_app(session.loop, gate, settings)
    serve(app, settings)
    return 0
