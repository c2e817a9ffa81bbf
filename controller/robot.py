"""Robot parameters: one dataclass, loaded from TOML (or JSON) with the defaults of docs/design.md §4.

The paper does not publish the T² Snake-2s dimensions; the defaults below are the
project's (docs/design.md §4). Every quantity is SI. Keys whose name ends in ``_deg`` are the only
ones given in degrees; they are converted on load.

Unknown keys and impossible values raise :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration key is unknown or its value is impossible. The message names the key."""


@dataclass(frozen=True)
class RangeSensorParams:
    """Link range sensors as devices (docs/design.md §4, docs/hardware.md "Link range sensors").

    The defaults are the ``vl53l0x`` preset: ST VL53L0X time-of-flight rangers (4.4 × 2.4 ×
    1.0 mm, fits a 0.1 m link), figures from the ST datasheet DocID029104: typical full field
    of view 25° (a cone of half-angle 12.5°), ranging up to 2 m, ±3 % typical accuracy below
    1.2 m, default mode timing budget ~33 ms (30 Hz), maximum range in default mode about
    1.2 m on a white and 0.7 m on a 17 % grey target indoors. ``preset = "ideal"`` is the
    model before issue 11: zero-width rays, constant σ, no latency.
    """

    preset: str = "vl53l0x"
    """Named device class whose values the other keys start from (``vl53l0x``, ``ideal``)."""
    per_side: int = 1
    """Sensors on each side of every link, spread evenly along the link (m positions at
    u = −l + (2k+1) l / per_side from the link centre)."""
    direction: float = 0.0
    """Beam direction from the side's outward normal (rad, positive toward the link's front);
    config key ``direction_deg``."""
    forward_on_head: bool = True
    """Mount one forward-looking sensor on the front end of link 1."""
    cone_half_angle: float = math.radians(12.5)
    """Half-angle of the beam cone (rad; config key ``cone_half_angle_deg``); 0 is a ray."""
    cone_rays: int = 7
    """Rays cast across the cone in the horizontal plane (odd; 1 casts the axis only)."""
    min_range: float = 0.02
    """Shortest reading (m)."""
    max_range: float = 1.2
    """Longest reading on a bright (matte) target seen head-on (m); at incidence angle i,
    max_range · √cos i (Lambertian target: energy ∝ cos i / r²)."""
    below_min: str = "none"
    """What a target closer than ``min_range`` reads: ``none`` (no return, NaN: the driver drops
    readings whose range status is not valid) or ``min`` (reads ``min_range``)."""
    rate: float = 30.0
    """Update rate (Hz)."""
    latency: float = 0.033
    """Time (s) from the measurement to the reading being available (the timing budget)."""
    sigma: float = 0.005
    """Range noise floor σ (m): σ(r) = max(sigma, sigma_rel · r)."""
    sigma_rel: float = 0.015
    """Range-proportional noise (1): the datasheet's ±3 % read as 2σ."""
    dropout: float = 0.0
    """Probability that one reading is missing (NaN) on any target (no datasheet figure)."""
    dark_max_range: float = 0.7
    """Longest reading on a ``dark`` surface (m); beyond it no return, and before it the
    return drops out with probability (r / dark_max_range)² (return energy ∝ 1/r²)."""
    height: float = 0.03
    """Height of the sensor beams above the floor (m)."""
    self_hits: bool = True
    """The robot's own parts in a cone return ranges, as a real ranger's do (the simulator;
    :mod:`controller.self_view`)."""
    filter: bool = True
    """The driver mask (:func:`controller.self_view.mask_self_readings`): a reading at or
    beyond where the cone meets the robot, from the measured joint angles, is masked (NaN)."""
    filter_margin: float = 0.02
    """Margin (m) of the driver mask, beside 3σ(r): the body model's and the encoders' error."""


RANGE_SENSOR_PRESETS: dict[str, dict[str, Any]] = {
    "vl53l0x": {},
    "ideal": {"cone_half_angle": 0.0, "cone_rays": 1, "max_range": 1.0, "latency": 0.0,
              "sigma": 0.005, "sigma_rel": 0.0, "dark_max_range": 1.0, "self_hits": False,
              "filter": False},
}
"""Named link sensor classes: the values that differ from the dataclass defaults."""


@dataclass(frozen=True)
class LaserParams:
    """Head laser scanner (docs/design.md §4), mounted on link 1 at its centre. The defaults
    are the ``utm-30lx`` preset (Hokuyo UTM-30LX specification: 270°, 1081 steps of 0.25°,
    25 ms per scan, 0.1–30 m on white Kent sheet, accuracy ±30 mm to 10 m and ±50 mm to
    30 m, read as σ(r) = max(0.01 m, 0.001 r))."""

    preset: str = "utm-30lx"
    """Named device (``utm-30lx``, ``urg-04lx``, ``ideal``) whose values the other keys start from."""
    beams: int = 1081
    """Number of beams over the field of view."""
    fov: float = math.radians(270.0)
    """Field of view (rad), centered on the head's forward direction."""
    rate: float = 40.0
    """Scan rate (Hz)."""
    min_range: float = 0.1
    """Shortest valid range (m)."""
    max_range: float = 30.0
    """Longest valid range (m) on a bright target seen head-on; at incidence angle i a
    return comes back to max_range · √cos i (Lambertian target, energy ∝ cos i / r²), so
    grazing surfaces return nothing."""
    sigma: float = 0.01
    """Range noise floor σ (m): σ(r) = max(sigma, sigma_rel · r)."""
    sigma_rel: float = 0.001
    """Range-proportional noise (1)."""
    height: float = 0.08
    """Height of the scan origin above the floor with the body level (m): lower obstacles
    are invisible to a level scan."""
    tilt: bool = True
    """The scan plane follows the head's attitude (body model): a pitched head sees the floor."""
    self_hits: bool = True
    """The robot's own links and wheels in the field of view return ranges."""
    mixed_pixels: float = 0.25
    """Weight of each neighbouring beam direction in a beam's footprint (0 = none): at a depth
    edge the return lies between foreground and background."""
    dark_max_range: float = 10.0
    """Longest range on a ``dark`` surface (m; UTM-30LX: 10 m at 10 % diffuse reflectance);
    returns drop out with probability (r / dark_max_range)²."""
    surfaces: bool = True
    """Obstacle surfaces act (``dark`` shorter range and dropouts, ``glass`` invisible);
    False sees every surface as matte."""
    filter: bool = True
    """The driver filter (:mod:`controller.laser_filter`) masks self-hits and floor returns."""
    filter_margin: float = 0.02
    """Margin (m) around the known body shape inside which the filter masks a return."""
    floor_margin: float = 0.02
    """A return whose point lies below this height above the floor (m) is a floor return."""
    shadow_angle: float = math.radians(10.0)
    """The filter's shadow (veiling) test (config key ``shadow_angle_deg``; 0 turns it off):
    a return whose surface, as seen with a neighbouring return, runs within this angle (rad)
    of its own beam is a mixed pixel between a foreground and a background and is masked."""


LASER_PRESETS: dict[str, dict[str, Any]] = {
    "utm-30lx": {},
    # Hokuyo URG-04LX specification: 240°, 0.36° steps (682 beams), 100 ms per scan,
    # 0.02–4 m guaranteed (5.6 m max), accuracy ±10 mm to 1 m and 1 % beyond. Dark range:
    # no datasheet figure; a third of its range as for the UTM-30LX (Kneip et al. 2009
    # measured faulty returns on dark surfaces).
    "urg-04lx": {"beams": 682, "fov": math.radians(240.0), "rate": 10.0, "min_range": 0.02,
                 "max_range": 4.0, "sigma": 0.01, "sigma_rel": 0.01, "dark_max_range": 1.33},
    # The model before issue 11: a level plane, constant σ, no self-hits, edges or surfaces.
    "ideal": {"min_range": 0.02, "sigma_rel": 0.0, "tilt": False, "self_hits": False,
              "mixed_pixels": 0.0, "surfaces": False,
              "filter": False, "shadow_angle": 0.0},
}
"""Named laser scanners: the values that differ from the dataclass defaults."""


@dataclass(frozen=True)
class RobotParams:
    """Geometry, limits and sensors of the snake robot (docs/design.md §1, §4). SI units throughout."""

    n: int = 9
    """Number of links (≥ 3). Link 1 is the head."""
    l: float = 0.05
    """Half link length (m); each link is 2l long."""
    body_width: float = 0.1
    """Width of a link body (m), used for collision ground truth and display."""
    tread: float = 0.1
    """Wheel tread 2b (m): distance between the two wheels of a link."""
    link_mass: float = 0.25
    """Mass of each link (kg); equal masses unless ``masses`` is given."""
    masses: tuple[float, ...] | None = None
    """Per-link masses (kg), length n, or None for ``link_mass`` on every link."""
    yaw_limit: float = math.pi / 2
    """Yaw joint angle limit |φ_i| ≤ yaw_limit (rad)."""
    yaw_speed_limit: float = 2.0
    """Yaw joint speed limit |u_i| ≤ yaw_speed_limit (rad/s)."""
    wheel_radius: float = 0.03
    """Radius r of the passive wheels (m); a grounded link's axis (and pitch joint) is r above
    the floor (docs/body.md)."""
    wheel_width: float = 0.012
    """Width of one wheel (m): its footprint (2r × width at ±b) is part of the body shape for
    collisions; with ``tread`` ≥ ``body_width`` the wheels stand out of the body."""
    caster_height: float = 0.03
    """Height of link 1's axis above the floor when its ball caster touches (m); equal to the
    wheel radius, the body is level with every ψ_i = 0."""
    body_height: float = 0.04
    """Height of a link body (m), centred on the link axis: its underside is
    ``wheel_radius − body_height/2`` above the floor when grounded."""
    pitch_stall_torque: float = 4.1
    """Stall torque of a pitch servo (N·m): Dynamixel XM430-W350 at 12 V. A mode whose static
    pitch torque exceeds it is infeasible."""
    pitch_speed: float = 0.5
    """Speed of the pitch joints during a lift (rad/s): the servos' profile velocity on the
    robot, the simulated servos' speed limit."""
    lift_clearance: float = 0.01
    """Floor clearance of a lifted link's wheels (m): pitch references lift exactly the mode's
    links by this much and keep every other wheel and the caster down."""
    contact_tolerance: float = 0.001
    """A wheel (or the caster) within this height of the floor touches it (m): the sag of the
    tyres and position-controlled servos under load, and the margin for encoder noise."""
    modes: tuple[frozenset[int], ...] | None = None
    """Optional user mode list (each a set of lifted link numbers in 2..n)."""
    range_sensor: RangeSensorParams = field(default_factory=RangeSensorParams)
    laser: LaserParams = field(default_factory=LaserParams)

    @property
    def b(self) -> float:
        """Half tread b (m)."""
        return self.tread / 2.0

    def mass_vector(self) -> tuple[float, ...]:
        """Per-link masses (kg), length n."""
        return self.masses if self.masses is not None else (self.link_mass,) * self.n

    def validate(self) -> RobotParams:
        """Raise :class:`ConfigError` naming the first impossible value; return self."""
        _check(isinstance(self.n, int) and self.n >= 3, "n", "must be an integer ≥ 3")
        for key in ("l", "body_width", "tread", "link_mass", "yaw_limit", "yaw_speed_limit",
                    "wheel_radius", "wheel_width", "caster_height", "body_height",
                    "pitch_stall_torque", "pitch_speed", "lift_clearance", "contact_tolerance"):
            value = getattr(self, key)
            _check(_finite(value) and value > 0, key, "must be a finite number > 0")
        _check(self.yaw_limit <= math.pi, "yaw_limit", "must be ≤ π rad")
        _check(self.body_height < 2 * self.wheel_radius, "body_height",
               "must be below 2 × wheel_radius (the body would rest on its underside)")
        _check(self.contact_tolerance < self.lift_clearance / 2, "contact_tolerance",
               "must be below half the lift_clearance")
        _check(self.lift_clearance < self.l, "lift_clearance", "must be below l (a minute lift)")
        _check(abs(self.caster_height - self.wheel_radius) < self.l, "caster_height",
               "must be within l of the wheel radius")
        if self.masses is not None:
            _check(len(self.masses) == self.n, "masses", f"needs {self.n} values")
            _check(all(_finite(m) and m > 0 for m in self.masses), "masses", "must be > 0")
        if self.modes is not None:
            for mode in self.modes:
                _check(all(isinstance(i, int) and 2 <= i <= self.n for i in mode), "modes",
                       f"lifted links must be integers in 2..{self.n}, got {sorted(mode)}")
                _check(self.n - 1 - len(mode) >= 3, "modes",
                       f"mode {sorted(mode)} leaves fewer than 3 grounded wheeled links")
        self._validate_sensors()
        return self

    def _validate_sensors(self) -> None:
        rs, la = self.range_sensor, self.laser
        _check(rs.preset in RANGE_SENSOR_PRESETS, "range_sensor.preset",
               f"must be one of {', '.join(RANGE_SENSOR_PRESETS)}, got {rs.preset!r}")
        _check(_count(rs.per_side) and rs.per_side >= 1, "range_sensor.per_side",
               "must be an integer ≥ 1")
        _check(_finite(rs.direction) and abs(rs.direction) < math.pi / 2,
               "range_sensor.direction", "must be within ±90°")
        _check(_finite(rs.cone_half_angle) and 0 <= rs.cone_half_angle < math.pi / 2,
               "range_sensor.cone_half_angle", "must be in [0, 90°)")
        _check(_count(rs.cone_rays) and rs.cone_rays >= 1 and rs.cone_rays % 2 == 1,
               "range_sensor.cone_rays", "must be an odd integer ≥ 1")
        _check(0 <= rs.min_range < rs.max_range, "range_sensor.max_range", "must exceed min_range")
        _check(rs.below_min in ("none", "min"), "range_sensor.below_min",
               f"must be 'none' or 'min', got {rs.below_min!r}")
        _check(rs.rate > 0, "range_sensor.rate", "must be > 0")
        _check(_finite(rs.latency) and rs.latency >= 0, "range_sensor.latency", "must be ≥ 0")
        _check(0 <= rs.dropout < 1, "range_sensor.dropout", "must be in [0, 1)")
        for key in ("sigma", "sigma_rel"):
            _check(_finite(getattr(rs, key)) and getattr(rs, key) >= 0, f"range_sensor.{key}",
                   "must be ≥ 0")
            _check(_finite(getattr(la, key)) and getattr(la, key) >= 0, f"laser.{key}",
                   "must be ≥ 0")
        _check(rs.dark_max_range > 0, "range_sensor.dark_max_range", "must be > 0")
        _check(_finite(rs.filter_margin) and rs.filter_margin >= 0, "range_sensor.filter_margin",
               "must be ≥ 0")
        _check(la.preset in LASER_PRESETS, "laser.preset",
               f"must be one of {', '.join(LASER_PRESETS)}, got {la.preset!r}")
        _check(isinstance(la.beams, int) and la.beams >= 2, "laser.beams", "must be an integer ≥ 2")
        _check(0 < la.fov <= 2 * math.pi, "laser.fov", "must be in (0, 2π] rad")
        _check(0 <= la.min_range < la.max_range, "laser.max_range", "must exceed min_range")
        _check(la.rate > 0, "laser.rate", "must be > 0")
        _check(_finite(la.mixed_pixels) and 0 <= la.mixed_pixels < 0.5, "laser.mixed_pixels",
               "must be in [0, 0.5)")
        for key in ("dark_max_range", "filter_margin", "floor_margin"):
            _check(_finite(getattr(la, key)) and getattr(la, key) > 0, f"laser.{key}",
                   "must be a finite number > 0")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (modes as sorted lists), the form recordings carry in /snake/meta."""
        out = asdict(self)
        out["modes"] = None if self.modes is None else [sorted(m) for m in self.modes]
        out["masses"] = None if self.masses is None else list(self.masses)
        return out


def _count(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(ok: bool, key: str, why: str) -> None:
    if not ok:
        raise ConfigError(f"robot config: '{key}' {why}")


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    """Build dataclass ``cls`` from ``data``: unknown keys are errors, ``*_deg`` keys convert."""
    known = {f.name: f for f in fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = key[:-4] if key.endswith("_deg") else key
        if not prefix and name in _REPLACED:
            raise ConfigError(f"robot config: '{key}' is no longer a key: {_REPLACED[name]}")
        if name not in known or (key.endswith("_deg") and name not in _ANGLE_KEYS):
            raise ConfigError(f"robot config: unknown key '{prefix}{key}'")
        if name in kwargs:
            raise ConfigError(f"robot config: '{prefix}{name}' given twice")
        if key.endswith("_deg"):
            if not _finite(value):
                raise ConfigError(f"robot config: '{prefix}{key}' must be a number")
            value = math.radians(value)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # pragma: no cover - dataclass signature mismatch
        raise ConfigError(f"robot config: {exc}") from exc


def _with_preset(cls: type, presets: dict[str, dict[str, Any]], sub: dict[str, Any],
                 section: str) -> Any:
    """A sensor section: its preset's values (``preset`` key, default the class default),
    then the keys the table gives."""
    name = sub.get("preset", cls().preset)
    if name not in presets:
        raise ConfigError(f"robot config: '{section}.preset' must be one of "
                          f"{', '.join(presets)}, got {name!r}")
    given = _build(cls, sub, f"{section}.")
    explicit = {f.name: getattr(given, f.name) for f in fields(cls)
                if f.name in sub or f"{f.name}_deg" in sub}
    return replace(cls(), **{**presets[name], **explicit, "preset": name})


def sensor_preset(section: str, name: str) -> dict[str, Any]:
    """The full key set (dict form, SI) of preset ``name`` of ``section`` (``range_sensor`` or
    ``laser``), e.g. to reset a section of a robot dict to a preset."""
    cls, presets = {"range_sensor": (RangeSensorParams, RANGE_SENSOR_PRESETS),
                    "laser": (LaserParams, LASER_PRESETS)}[section]
    if name not in presets:
        raise ConfigError(f"robot config: '{section}.preset' must be one of "
                          f"{', '.join(presets)}, got {name!r}")
    return asdict(replace(cls(), **presets[name], preset=name))


_ANGLE_KEYS = {"yaw_limit", "fov", "direction", "cone_half_angle", "shadow_angle"}

_REPLACED = {
    "lift_angle": "pitch references now come from the body model: set 'lift_clearance' (m)",
    "lift_time": "a lift now takes as long as the pitch joints need at 'pitch_speed' (rad/s)",
}
"""Keys of older configs, with what replaced them (docs/body.md)."""


def robot_from_dict(data: dict[str, Any]) -> RobotParams:
    """Build and validate :class:`RobotParams` from a plain dict (the TOML/JSON document)."""
    if not isinstance(data, dict):
        raise ConfigError("robot config: the document must be a table/object")
    data = dict(data)
    # The [hardware] table (servo IDs, baud rate, sensor boards) belongs to the serial backend
    # and is read and validated by ``hardware.bus.config``; the controller does not need it.
    data.pop("hardware", None)
    data.pop("camera", None)  # the head camera: ``hardware.camera.config`` reads it
    # The [navigation] table (the head's autonomy) is read by ``controller.navigation.params``.
    data.pop("navigation", None)
    sections = {"range_sensor": (RangeSensorParams, RANGE_SENSOR_PRESETS),
                "laser": (LaserParams, LASER_PRESETS)}
    nested: dict[str, Any] = {}
    for key, (cls, presets) in sections.items():
        if key in data:
            sub = data.pop(key)
            if not isinstance(sub, dict):
                raise ConfigError(f"robot config: '{key}' must be a table")
            nested[key] = _with_preset(cls, presets, sub, key)
    if "modes" in data and data["modes"] is not None:
        modes = data["modes"]
        if not isinstance(modes, list) or not all(isinstance(m, list) for m in modes):
            raise ConfigError("robot config: 'modes' must be a list of lists of link numbers")
        data["modes"] = tuple(frozenset(m) for m in modes)
    if "masses" in data and data["masses"] is not None:
        data["masses"] = tuple(data["masses"])
    robot = _build(RobotParams, data, "")
    if nested:
        robot = replace(robot, **nested)
    for key in ("n", "l", "body_width", "tread", "link_mass"):
        value = getattr(robot, key)
        if key == "n" and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError("robot config: 'n' must be an integer ≥ 3")
    return robot.validate()


def read_config(path: str | Path) -> dict[str, Any]:
    """The document of a robot config file (``.toml`` or ``.json``; a single ``robot`` table
    is unwrapped), not yet validated."""
    path = Path(path)
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"robot config {path}: cannot parse: {exc}") from exc
    if "robot" in data and isinstance(data["robot"], dict) and len(data) == 1:
        data = data["robot"]
    return data


def load_robot(path: str | Path | None = None) -> RobotParams:
    """Load a robot config from a ``.toml`` or ``.json`` file; ``None`` gives the defaults."""
    if path is None:
        return RobotParams().validate()
    return robot_from_dict(read_config(path))
