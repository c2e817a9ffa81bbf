"""One sweep run: a configuration (:func:`console.sweep.spec.runs`) in, a record out.

:func:`execute` is what a worker process or a Ray task calls. It never raises for a problem of
the run itself: a bad configuration or a crash in the loop becomes a record with ``error``
(the exception) and ``traceback``, so one broken run does not stop a sweep.
"""

from __future__ import annotations

import os
import platform
import time
import traceback
from typing import Any


def drive_arguments(drive: str) -> dict[str, Any]:
    """:func:`console.commands.run.simulate`'s arguments for a ``drive`` (spec.DRIVES)."""
    return {"goal": "field" if drive == "goal" else None, "explore": drive == "explore",
            "head_check": drive == "checked"}


def execute(cfg: dict[str, Any]) -> dict[str, Any]:
    """Run ``cfg`` headless and return its record: ``id``, ``columns``, ``summary`` (the
    ``run`` command's JSON summary) or ``error``, and where and how long it ran."""
    from console.commands.run import simulate
    from controller.navigation.params import nav_params_from_dict
    from controller.params import params_from_dict
    from controller.robot import robot_from_dict
    from controller.world.field import field_from_dict

    t0 = time.time()
    record: dict[str, Any] = {"id": cfg["id"], "columns": cfg["columns"],
                              "host": platform.node(), "pid": os.getpid()}
    try:
        fld = field_from_dict(cfg["field"], source=cfg["field"].get("name", "field"))
        robot = robot_from_dict(cfg["robot"])
        params = params_from_dict(cfg["controller"])
        nav = nav_params_from_dict(cfg["navigation"]) if "navigation" in cfg else None
        record["summary"] = simulate(fld, case=cfg["case"], pose=cfg["pose"], seed=cfg["seed"],
                                     robot=robot, params=params, duration=cfg["duration"],
                                     rate=cfg["rate"], speed=cfg["speed"],
                                     autopilot_pose=cfg["autopilot_pose"],
                                     slam_prior=cfg.get("slam_prior", "odometry"), nav=nav,
                                     **drive_arguments(cfg.get("drive", "autopilot")))
    except Exception as exc:  # the run's own failure: recorded, the sweep goes on
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["elapsed"] = round(time.time() - t0, 3)
    return record
