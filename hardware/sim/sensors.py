"""Simulated sensors as devices: the link range sensors and the head laser, against the true
geometry (docs/hardware.md "Sensor models").

Link range sensors (:class:`LinkRangeSim`, ``RobotParams.range_sensor``). Each sensor's cone
(half-angle ``cone_half_angle``) is cast as ``cone_rays`` rays in the horizontal plane at
``height``; the reading is the *nearest return* of the cone, as a time-of-flight ranger of
that class reports it. A ray returns when its range r is within the surface's reach at the
incidence angle i, r ≤ R √cos i (Lambertian target: energy ∝ cos i / r²), R = ``max_range``
(matte, glass) or ``dark_max_range`` (dark; a dark return also drops out with probability
(r / R√cos i)²). With ``self_hits`` the robot's own parts in a cone return too
(:func:`controller.self_view.self_ranges` at the true φ, ψ). Noise: Gaussian
σ(r) = max(sigma, sigma_rel · r). Below ``min_range`` the
reading is NaN (``below_min = "none"``) or ``min_range`` (``"min"``); a reading also drops out
(NaN) with probability ``dropout``. The simulator delivers it ``latency`` s later.

Head laser (:class:`LaserSim`, ``RobotParams.laser``). The scan's origin and attitude are the
head's (body model, :mod:`controller.laser_filter`): with ``tilt`` a pitched head's beams go
down and return the floor. Obstacles are cast in the beams' horizontal projection at the
origin's height (the height of a pitched beam changes by r·sin β_0 along it; obstacles
shorter than the origin are not seen even where the beam has dropped below their top, and
the horizontal bearing shift under pitch (≤ (1 − cos β_0)/2 rad) is not modelled). With
``self_hits`` the robot's own links and wheels (:func:`controller.laser_filter.body_boxes`
at the true φ, ψ) return ranges. Surfaces: ``glass`` is invisible to the laser, ``dark``
has the shorter reach ``dark_max_range`` and drops out as above; every surface returns
within R √cos i only. Mixed pixels: each beam's footprint also covers its neighbours'
directions with weight ``mixed_pixels``, so at a depth edge the return lies between the
foreground and the background. Noise σ(r) = max(sigma, sigma_rel · r). Ranges below
``min_range`` are NaN, misses inf.

Every draw comes from the simulator's seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

import numpy as np

from controller.laser_filter import beam_directions, body_boxes, laser_geometry, rest_heights
from controller.robot import RobotParams
from controller.self_view import cast_prisms, cone_rays_map, self_ranges
from controller.sensors import sensor_mounting, sigma_of_range
from controller.world.geometry import Snapshot

from ..backend import Scan
from .raycast import cast_fan, cast_rays


def returns(hits, snap: Snapshot, reach: float, dark_reach: float, surfaces: bool,
            rng: np.random.Generator | None) -> np.ndarray:
    """Ranges (R,) of ray ``hits`` (:class:`~hardware.sim.raycast.Hits`) that come back: within
    the surface's reach R √cos i (R = ``dark_reach`` on dark surfaces when ``surfaces``),
    dark returns dropping out with probability (r / R√cos i)² (``rng`` None: no dropouts);
    inf where nothing returns."""
    r = hits.range
    R = np.full(r.shape, float(reach))
    hit = hits.obstacle >= 0
    dark = np.zeros(r.shape, dtype=bool)
    if surfaces:
        dark_obs = snap.surface_mask("dark")
        dark[hit] = dark_obs[hits.obstacle[hit]]
        R = np.where(dark, dark_reach, R)
    with np.errstate(invalid="ignore"):
        limit = R * np.sqrt(np.clip(np.nan_to_num(hits.cos_incidence, nan=1.0), 0.0, 1.0))
        out = np.where(r <= limit, r, np.inf)
        if rng is not None and np.any(dark):
            p = np.where(dark & np.isfinite(out), (r / np.maximum(limit, 1e-12)) ** 2, 0.0)
            out = np.where(rng.random(r.shape) < p, np.inf, out)
    return out


class LinkRangeSim:
    """The link range sensors (index order of :func:`controller.sensors.sensor_mounting`)."""

    def __init__(self, robot: RobotParams, rng: np.random.Generator, noise: bool = True):
        self.robot, self.rng, self.noise = robot, rng, noise
        self.mounting = sensor_mounting(robot)
        rs = robot.range_sensor
        self.period = 1.0 / rs.rate
        self.latency = rs.latency

    def cone_rays(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins (S, C, 2) and unit directions (S, C, 2) (map frame) of every sensor's
        cone for the configuration q (n+2,) (:func:`controller.self_view.cone_rays_map`)."""
        return cone_rays_map(q, self.robot, self.mounting)

    def measure(self, q: np.ndarray, snap: Snapshot, psi: np.ndarray | None = None) -> np.ndarray:
        """(S,) readings (m), NaN = no return, for the true configuration q (n+2,) and pitch
        angles ψ (n−1,) (None: level)."""
        rs = self.robot.range_sensor
        origins, dirs = self.cone_rays(q)
        S, C = origins.shape[:2]
        hits = cast_rays(snap, origins.reshape(-1, 2), dirs.reshape(-1, 2), rs.height,
                         detail=True)
        rng = self.rng if self.noise else None
        r = returns(hits, snap, rs.max_range, rs.dark_max_range, True, rng).reshape(S, C)
        r = r.min(axis=1)  # the nearest return of the cone
        if rs.self_hits:  # the robot's own parts in the cone return too
            r = np.minimum(r, self_ranges(q, psi, self.robot, self.mounting))
        if self.noise:
            sig = sigma_of_range(r, rs.sigma, rs.sigma_rel)
            r = r + np.where(np.isfinite(r), self.rng.normal(0.0, 1.0, r.shape) * sig, 0.0)
            if rs.dropout > 0:
                r = np.where(self.rng.random(r.shape) < rs.dropout, np.nan, r)
        with np.errstate(invalid="ignore"):
            close = r < rs.min_range
            r = np.where(close, rs.min_range if rs.below_min == "min" else np.nan, r)
            return np.where(r <= rs.max_range, r, np.nan)


class LaserSim:
    """The head laser: ``beams`` beams over ``fov`` centred on the head's forward axis."""

    def __init__(self, robot: RobotParams, rng: np.random.Generator, noise: bool = True):
        self.robot, self.rng, self.noise = robot, rng, noise
        la = robot.laser
        self.angle_min = -la.fov / 2.0
        self.angle_increment = la.fov / (la.beams - 1)
        self.angles = self.angle_min + self.angle_increment * np.arange(la.beams)
        self.period = 1.0 / la.rate
        self._level = beam_directions(self.angles, 0.0)
        self._geometry: tuple | None = None  # (psi bytes, LaserGeometry, beam directions)

    def _pose(self, psi: np.ndarray | None):
        robot = self.robot
        if psi is None or not robot.laser.tilt:
            psi = np.zeros(robot.n - 1)
        key = np.asarray(psi, dtype=float).tobytes()
        if self._geometry is None or self._geometry[0] != key:
            geo = laser_geometry(psi, robot)
            self._geometry = (key, geo, beam_directions(self.angles, geo.pitch))
        return self._geometry[1], self._geometry[2]

    def _self_hits(self, r: np.ndarray, q: np.ndarray, psi, geo, d: np.ndarray) -> np.ndarray:
        """Ranges r (K,) with the robot's own links and wheels in front of what they hide.
        Only beams that can come down to the top of the body within its reach are cast."""
        robot = self.robot
        reach = (2 * robot.l * robot.n + abs(geo.x0) + max(robot.body_width, robot.tread) / 2
                 + robot.wheel_radius)  # no part of the body is farther from the laser
        psi = np.zeros(robot.n - 1) if psi is None else psi
        top = float(rest_heights(psi, robot)[0][1:].max()) + robot.wheel_radius  # nor higher
        horiz = np.hypot(d[:, 0], d[:, 1])
        lowest = geo.z0 + np.minimum(d[:, 2], 0.0) / np.maximum(horiz, 1e-12) * reach
        cand = np.flatnonzero(lowest <= top)
        if len(cand) == 0:
            return r
        boxes = body_boxes(q[3:], psi, robot)
        rel = boxes.corners - [geo.x0, 0.0]  # (P, 4, 2) from the laser, head frame
        mid = np.arctan2(rel[..., 1].mean(axis=1), rel[..., 0].mean(axis=1))  # (P,)
        wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
        half = np.abs(wrap(np.arctan2(rel[..., 1], rel[..., 0]) - mid[:, None])).max(axis=1)
        bearing = np.arctan2(d[cand, 1], d[cand, 0])
        cand = cand[np.any(np.abs(wrap(bearing[:, None] - mid[None])) <= half[None] + 1e-9,
                           axis=1)]  # beams within some part's angular span
        if len(cand) == 0:
            return r
        out = r.copy()
        own = cast_prisms(np.array([geo.x0, 0.0, geo.z0]), d[cand], boxes.corners, boxes.z_lo,
                         boxes.z_hi)
        out[cand] = np.minimum(r[cand], own)
        return out

    def measure(self, q: np.ndarray, snap: Snapshot, t: float,
                psi: np.ndarray | None = None) -> Scan:
        """One scan at time t (s) from the true configuration q (n+2,) and true pitch angles
        ψ (n−1,) (None: level)."""
        la = self.robot.laser
        geo, d = self._pose(psi)
        yaw = float(q[2]) - np.pi
        c, s = np.cos(yaw), np.sin(yaw)
        origin = np.array([q[0] + c * geo.x0, q[1] + s * geo.x0])
        horiz = np.hypot(d[:, 0], d[:, 1])  # |horizontal part| of each beam
        hidden = snap.surface_mask("glass") if la.surfaces else None
        hits = cast_fan(snap, origin, yaw + self.angle_min, self.angle_increment, la.beams,
                        geo.z0, hidden=hidden, detail=True)
        rng = self.rng if self.noise else None
        r_h = returns(hits, snap, la.max_range, la.dark_max_range, la.surfaces, rng)
        r = r_h / horiz  # 3D range along the beam
        if la.tilt and geo.pitch != 0.0:  # the floor, at incidence cos i = |d_z|
            with np.errstate(divide="ignore"):
                floor = np.where(d[:, 2] < 0, geo.z0 / -d[:, 2], np.inf)
            floor = np.where(floor <= la.max_range * np.sqrt(np.abs(d[:, 2])), floor, np.inf)
            r = np.minimum(r, floor)
        if la.self_hits:
            r = self._self_hits(r, q, psi, geo, d)
        if la.mixed_pixels > 0:
            r = mix_footprint(r, la.mixed_pixels)
        if self.noise:
            sig = sigma_of_range(r, la.sigma, la.sigma_rel)
            r = r + np.where(np.isfinite(r), self.rng.normal(0.0, 1.0, r.shape) * sig, 0.0)
        r = np.where(r > la.max_range, np.inf, r)
        r = np.where(r < la.min_range, np.nan, r)
        return Scan(t=t, ranges=r, angle_min=self.angle_min,
                    angle_increment=self.angle_increment, range_min=la.min_range,
                    range_max=la.max_range)


def mix_footprint(r: np.ndarray, w: float) -> np.ndarray:
    """Mixed pixels: each beam's return is the weighted mean of the returns in its footprint,
    its own direction (weight 1 − 2w) and its two neighbours' (w each), over the directions
    that return something (a miss adds no energy). (K,) ranges (m), inf = no return."""
    fin = np.isfinite(r)
    val = np.where(fin, r, 0.0)
    wts = np.where(fin, 1.0, 0.0)
    num = (1 - 2 * w) * val
    den = (1 - 2 * w) * wts
    num[1:] += w * val[:-1]
    den[1:] += w * wts[:-1]
    num[:-1] += w * val[1:]
    den[:-1] += w * wts[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(fin, num / den, np.inf)
