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

    from ..loop_process import LoopProcess
    from ..teleop import TeleopGate
    from ..web import ConsoleSettings, create_app
    from ..web.server import serve

    settings = ConsoleSettings(host=args.host, port=args.port, token=args.token,
                               scene=not args.no_scene).with_token()
    gate = TeleopGate()
    # The loop (simulator, controller, SLAM, recorder) runs in a process of its own, so the
    # web server never shares an interpreter lock with it (see console/loop_process.py).
    loop = LoopProcess(gate, field=args.field, case=args.case, pose=args.pose, seed=args.seed,
                       robot=load_robot(args.config), params=ControllerParams(mode_set=args.modes),
                       recordings_dir=args.recordings, record=args.record).start()
    try:
        serve(create_app(loop, gate, settings, on_shutdown=[loop.stop]), settings)
    finally:
        loop.stop()
    return 0
