"""Sweep specs (docs/design.md §9): a TOML file → the list of runs, each one full configuration.

```toml
fields = ["A", "B"]        # shipped names, field files, or {generate = {kind = "corridor", seeds = [0, 1, 2]}}
cases = [1, 3]
seeds = [0]
duration = 60              # simulated seconds per run
[vary]                     # the cross product of these keys, on top of fields × cases × seeds
a_o = [10.0, 30.0]
```

Optional top-level keys: ``poses`` (pose sources, default ``["slam"]``), ``speed`` (autopilot
m/s), ``rate`` (Hz), ``autopilot_pose``, ``drive`` (what drives the head: ``autopilot``, the
paper's operator, the default; ``checked``, the autopilot through the autonomy's head check;
``goal``, the autonomy's own plan to the field's goal; ``explore``), ``config`` (a robot config
file), ``name``, ``[set]``
(keys fixed for every run) and ``[[points]]`` (a listed set of parameter points; each is
crossed with ``[vary]``). A key in ``set``, ``vary`` or ``points`` is a run key (``case``,
``seed``, ``pose``, ``duration``, ``speed``, ``rate``, ``autopilot_pose``, ``drive``), a
controller key
(:class:`controller.params.ControllerParams`: ``a_o``, ``d0``, ``dT``, ``mode_set``, …) or a
robot key in the config's dict form (``body_width``, ``range_sensor.sigma``, ``laser.rate``,
``laser.fov_deg``, …) or a navigation key (``navigation.check_margin``, …: the
``[navigation]`` table of :class:`controller.navigation.params.NavParams`, which the
``config`` file's own table starts from). Unknown keys, and bad values, are :class:`SpecError` naming the key,
before anything runs.

A run's configuration holds everything the run depends on (the field document itself, the
full robot, controller and navigation parameters, the version); its id is a hash of it, so a second
invocation runs only what is missing, and a changed field or default runs again.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from controller.navigation.params import NavParams, load_navigation, nav_params_from_dict
from controller.params import ControllerParams, params_from_dict
from controller.robot import (
    ConfigError,
    LaserParams,
    RangeSensorParams,
    RobotParams,
    load_robot,
    robot_from_dict,
    sensor_preset,
)
from controller.world.field import FieldError, load_field, shipped_fields

RUN_KEYS = {"case": int, "seed": int, "pose": str, "duration": float, "speed": float,
            "rate": float, "autopilot_pose": str, "drive": str, "slam_prior": str}
DRIVES = ("autopilot", "checked", "goal", "explore")
"""What drives the head (``drive``): the autopilot as the paper's operator (no check), the
autopilot through the autonomy's head check, the autonomy planning its own way to the
field's goal, or exploring (docs/autonomy.md)."""
_TOP = {"fields", "cases", "seeds", "poses", "duration", "speed", "rate", "autopilot_pose",
        "drive", "config", "name", "set", "vary", "points"}
_AXES = {"cases": "case", "seeds": "seed", "poses": "pose"}
_DEFAULTS = {"case": 3, "seed": 0, "pose": "slam", "duration": 120.0, "speed": 0.05,
             "rate": 100.0, "autopilot_pose": "truth", "drive": "autopilot",
             "slam_prior": "odometry"}


class SpecError(ValueError):
    """A sweep spec is malformed; the message names the key."""


@dataclass
class Spec:
    """A parsed sweep: the fields (name → document), the axes and the parameter points."""

    name: str
    fields: dict[str, dict[str, Any]]
    axes: dict[str, list]
    """``case``, ``seed``, ``pose``: the values crossed with every field."""
    points: list[dict[str, Any]]
    """Parameter points (key → value), the vary product crossed with the listed points."""
    base: dict[str, Any]
    """Run keys and ``set`` keys that hold for every run."""
    robot: dict[str, Any]
    """The base robot in dict form (``RobotParams.to_dict()``)."""
    navigation: dict[str, Any] = field(default_factory=lambda: NavParams().to_dict())
    """The base navigation parameters in dict form (the config's ``[navigation]`` table)."""
    varied: list[str] = field(default_factory=list)
    """Keys that take more than one value across the points (the result columns)."""
    generated: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Generated field documents by name (written next to the results)."""


def load_spec(path: str | Path) -> Spec:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"sweep spec {path}: not valid TOML: {exc}") from exc
    except OSError as exc:
        raise SpecError(f"sweep spec {path}: {exc.strerror}") from exc
    return parse_spec(data, base_dir=path.parent, name=path.stem)


def parse_spec(data: dict[str, Any], base_dir: Path = Path("."), name: str = "sweep") -> Spec:
    """Validate a spec document (the TOML as a dict) and build :class:`Spec`."""
    for key in data:
        if key not in _TOP:
            raise SpecError(f"sweep spec: unknown key '{key}' (known: {', '.join(sorted(_TOP))})")
    if "fields" not in data:
        raise SpecError("sweep spec: 'fields' is missing")
    try:
        config = _path(data["config"], base_dir) if "config" in data else None
        robot, navigation = load_robot(config), load_navigation(config)
    except (ConfigError, OSError) as exc:
        raise SpecError(f"sweep spec: 'config': {exc}") from exc
    fields_, generated = _fields(data["fields"], base_dir, robot)
    vary = _table(data, "vary")
    listed = data.get("points", [{}]) or [{}]
    if not isinstance(listed, list) or not all(isinstance(p, dict) for p in listed):
        raise SpecError("sweep spec: 'points' must be a list of tables ([[points]])")
    fixed = _table(data, "set")
    base = dict(_DEFAULTS)
    for key in ("duration", "speed", "rate", "autopilot_pose", "drive"):
        if key in data:
            base[key] = _run_value(key, data[key], key)
    for key, value in fixed.items():
        _classify(key, "set")
        base[key] = _run_value(key, value, f"set.{key}") if key in RUN_KEYS else value
    axes: dict[str, list] = {}
    for top, key in _AXES.items():
        values = data.get(top, [base[key]])
        if not isinstance(values, list) or not values:
            raise SpecError(f"sweep spec: '{top}' must be a non-empty list")
        axes[key] = [_run_value(key, v, f"{top}[{i}]") for i, v in enumerate(values)]
    for key, values in vary.items():
        _classify(key, "vary")
        if not isinstance(values, list) or not values:
            raise SpecError(f"sweep spec: 'vary.{key}' must be a non-empty list of values")
        if _AXES.get(key + "s") and (key + "s") in data:
            raise SpecError(f"sweep spec: 'vary.{key}' and '{key}s' both set the same axis")
        if key in RUN_KEYS:
            vary[key] = [_run_value(key, v, f"vary.{key}[{j}]") for j, v in enumerate(values)]
    product = [dict(zip(vary, combo, strict=True)) for combo in itertools.product(*vary.values())]
    points = []
    for i, listed_point in enumerate(listed):
        for key in listed_point:
            _classify(key, f"points[{i}]")
            if key in vary:
                raise SpecError(f"sweep spec: 'points[{i}].{key}' is also in [vary]")
        listed_point = {k: _run_value(k, v, f"points[{i}].{k}") if k in RUN_KEYS else v
                        for k, v in listed_point.items()}
        for combo in product:
            points.append({**listed_point, **combo})
    varied = [k for k in dict.fromkeys(k for p in points for k in p)
              if len({json.dumps(p.get(k), sort_keys=True) for p in points}) > 1
              or k in vary]
    spec = Spec(name=str(data.get("name", name)), fields=fields_, axes=axes, points=points,
                base=base, robot=robot.to_dict(), navigation=navigation.to_dict(),
                varied=varied, generated=generated)
    for point in points:  # every value is checked before anything runs
        _robot_and_params(spec, point)
    return spec


def _path(value: Any, base_dir: Path) -> Path:
    p = Path(str(value))
    return p if p.is_absolute() else base_dir / p


def _table(data: dict, key: str) -> dict[str, Any]:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise SpecError(f"sweep spec: '{key}' must be a table ([{key}])")
    return t


def _classify(key: str, where: str) -> str:
    """'run', 'controller', 'robot' or 'navigation'; an unknown key is an error naming it."""
    if key in RUN_KEYS:
        return "run"
    if key in {f.name for f in fields(ControllerParams)}:
        return "controller"
    head, _, sub = key.partition(".")
    if head == "navigation" and sub == "speed":
        raise SpecError(f"sweep spec: '{where}.{key}': the head's speed is the run key 'speed'")
    if head == "navigation" and sub in {f.name for f in fields(NavParams)}:
        return "navigation"
    name = lambda k: k[:-4] if k.endswith("_deg") else k  # noqa: E731
    sections = {"range_sensor": RangeSensorParams, "laser": LaserParams}
    if sub and head in sections and name(sub) in {f.name for f in fields(sections[head])}:
        return "robot"
    if not sub and name(key) in {f.name for f in fields(RobotParams)} - set(sections):
        return "robot"
    raise SpecError(f"sweep spec: unknown key '{where}.{key}': not a run key "
                    f"({', '.join(sorted(RUN_KEYS))}), a controller parameter, a robot key "
                    "(e.g. body_width, range_sensor.sigma, laser.rate) or a navigation key "
                    "(e.g. navigation.check_margin)")


def _run_value(key: str, value: Any, where: str) -> Any:
    kind = RUN_KEYS[key]
    ok = (isinstance(value, kind) or (kind is float and isinstance(value, int))) \
        and not isinstance(value, bool)
    if not ok:
        raise SpecError(f"sweep spec: '{where}' must be a {kind.__name__}, got {value!r}")
    if key == "pose" and value not in ("slam", "truth", "odometry"):
        raise SpecError(f"sweep spec: '{where}' must be slam, truth or odometry, got {value!r}")
    if key == "case" and value not in (1, 2, 3):
        raise SpecError(f"sweep spec: '{where}' must be 1, 2 or 3, got {value!r}")
    if key == "autopilot_pose" and value not in ("truth", "estimate"):
        raise SpecError(f"sweep spec: '{where}' must be truth or estimate, got {value!r}")
    if key == "slam_prior" and value not in ("odometry", "command", "none"):
        raise SpecError(f"sweep spec: '{where}' must be odometry, command or none, got {value!r}")
    if key == "drive" and value not in DRIVES:
        raise SpecError(f"sweep spec: '{where}' must be one of {', '.join(DRIVES)}, got {value!r}")
    if kind is float and not value > 0:
        raise SpecError(f"sweep spec: '{where}' must be > 0, got {value!r}")
    return kind(value)


def _fields(entries: Any, base_dir: Path, robot: RobotParams):
    from controller.world.generate import GeneratorError, generate

    if not isinstance(entries, list) or not entries:
        raise SpecError("sweep spec: 'fields' must be a non-empty list")
    out: dict[str, dict] = {}
    generated: dict[str, dict] = {}
    for i, entry in enumerate(entries):
        where = f"fields[{i}]"
        if isinstance(entry, str):
            try:
                fld = load_field(entry if entry in shipped_fields() else _path(entry, base_dir))
            except FieldError as exc:
                raise SpecError(f"sweep spec: '{where}': {exc}") from exc
            docs = [fld.raw]
        elif isinstance(entry, dict) and set(entry) == {"generate"} and isinstance(entry["generate"], dict):
            g = dict(entry["generate"])
            kind = g.pop("kind", None)
            seeds = _seeds(g, where)
            try:
                docs = [generate(kind, s, robot, g) for s in seeds]
            except GeneratorError as exc:
                raise SpecError(f"sweep spec: '{where}.generate': {exc}") from exc
            generated.update({d["name"]: d for d in docs})
        else:
            raise SpecError(f"sweep spec: '{where}' must be a field name, a file, or "
                            "{generate = {kind = ..., seeds = [...]}}")
        for doc in docs:
            if doc["name"] in out and out[doc["name"]] != doc:
                raise SpecError(f"sweep spec: '{where}': two different fields are named "
                                f"'{doc['name']}'")
            out[doc["name"]] = doc
    return out, generated


def _seeds(g: dict, where: str) -> list[int]:
    if "seeds" in g:
        seeds = g.pop("seeds")
        if "seed" in g or "count" in g:
            raise SpecError(f"sweep spec: '{where}.generate': give 'seeds', or 'seed' and 'count'")
    else:
        first, count = g.pop("seed", 0), g.pop("count", 1)
        if not (isinstance(first, int) and isinstance(count, int) and count >= 1):
            raise SpecError(f"sweep spec: '{where}.generate': 'seed' and 'count' must be integers")
        seeds = list(range(first, first + count))
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) for s in seeds):
        raise SpecError(f"sweep spec: '{where}.generate.seeds' must be a list of integers")
    return seeds


def _robot_and_params(spec: Spec, point: dict[str, Any]) -> tuple[dict, dict, dict]:
    """The robot (dict form), controller parameters and navigation parameters (dicts) of one
    point, validated."""
    robot = copy.deepcopy(spec.robot)
    ctrl = ControllerParams().to_dict()
    nav = dict(spec.navigation)
    items = {**spec.base, **point}
    # A sensor preset resets its section first; the point's other keys then apply on top.
    for key, value in sorted(items.items(), key=lambda kv: not kv[0].endswith(".preset")):
        kind = _classify(key, "vary") if key not in RUN_KEYS else "run"
        if kind == "controller":
            ctrl[key] = value
        elif kind == "navigation":
            nav[key.partition(".")[2]] = value
        elif kind == "robot":
            head, _, sub = key.partition(".")
            target, leaf = (robot[head], sub) if sub else (robot, key)
            if leaf == "preset":
                try:
                    robot[head] = target = sensor_preset(head, value)
                except ConfigError as exc:
                    raise SpecError(f"sweep spec: {exc}") from exc
            if leaf.endswith("_deg"):
                target.pop(leaf[:-4], None)
            target[leaf] = value
    try:
        params = params_from_dict(ctrl)
        robot_obj = robot_from_dict(robot)
        nav_obj = nav_params_from_dict(nav)
    except ConfigError as exc:
        raise SpecError(f"sweep spec: {exc}") from exc
    return robot_obj.to_dict(), params.to_dict(), nav_obj.to_dict()


def runs(spec: Spec) -> list[dict[str, Any]]:
    """Every run's full configuration, in a fixed order (fields × axes × points)."""
    from importlib.metadata import version
    __version__ = version("snake-console")

    out = []
    for fname, doc in spec.fields.items():
        for case, seed, pose in itertools.product(spec.axes["case"], spec.axes["seed"],
                                                  spec.axes["pose"]):
            for point in spec.points:
                cfg = {**{k: v for k, v in spec.base.items() if k in RUN_KEYS},
                       "case": case, "seed": seed, "pose": pose}
                cfg.update({k: v for k, v in point.items() if k in RUN_KEYS})
                robot, ctrl, nav = _robot_and_params(spec, point)
                cfg.update(field=doc, robot=robot, controller=ctrl, navigation=nav,
                           version=__version__)
                cfg["columns"] = {"field": fname, "case": cfg["case"], "seed": cfg["seed"],
                                  "pose": cfg["pose"], **{k: point.get(k, spec.base.get(k))
                                                         for k in spec.varied}}
                cfg["id"] = run_id(cfg)
                out.append(cfg)
    return out


def run_id(cfg: dict[str, Any]) -> str:
    """A hash of everything the run depends on (the columns and the id itself excluded)."""
    core = {k: v for k, v in cfg.items() if k not in ("id", "columns")}
    return hashlib.sha256(json.dumps(core, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]

