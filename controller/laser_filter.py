"""The laser driver filter: mask the robot's own body and the floor in a head laser scan.

It runs wherever a scan enters the controller, on the simulator and on the real Hokuyo
(``hardware.sim.simulator`` and ``hardware.bus.backend`` call :func:`filter_scan` on every
scan they return), from what the robot knows: the *measured* joint angles φ, ψ and the
body model (:func:`controller.body.rest`, docs/body.md).

Frames. The *head frame* has its origin at the head centre on the floor's vertical, x
forward, y left, z up, yawed with the head but level (the floor is z = −z_head); the laser
sits ``laser.height − caster_height`` above the head axis and pitches with the head by
β_0 (REP-103: positive nose down). Beam k of a scan leaves the laser along
R_y(β_0) (cos a_k, sin a_k, 0).

* **Self-hits**: a return whose 3D point lies inside a part of the body (the links 2..n and
  their wheels, :func:`body_boxes`, inflated by ``laser.filter_margin``) is masked.
* **Floor returns**: a return whose point lies lower than ``laser.floor_margin`` above the
  floor is masked.
* **Shadows** (mixed pixels): at a depth edge a beam's footprint covers foreground and
  background and the return lies between them, on a "surface" that runs nearly along the
  beam. Of two returns (up to :data:`SHADOW_WINDOW` beams apart) whose connecting line makes
  an angle below ``laser.shadow_angle`` with the nearer one's beam, or above π − it, the
  farther is masked, so a thin pole keeps its returns (the veiling test of laser_filters'
  ScanShadowsFilter; Tuley, Vandapel and Hebert, "Analysis and removal of artifacts in 3-D
  LADAR data", ICRA 2005). Real surfaces that graze the beam
  that much are lost too; they return little at such incidence anyway.
* The remaining ranges are projected on the horizontal plane (r · |horizontal part of the
  beam|) so that the 2D SLAM places them right. The beam's horizontal *bearing* also shifts
  a little under pitch (≤ (1 − cos β_0)/2 rad); it is not corrected.

Masked beams read NaN (no return).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from .body import rest
from .robot import RobotParams


@dataclass(frozen=True)
class BodyBoxes:
    """The parts of the body the laser can see, as vertical prisms in the head frame."""

    corners: np.ndarray
    """(P, 4, 2) rectangle corners (m, head frame, horizontal)."""
    z_lo: np.ndarray
    """(P,) bottom of each part above the floor (m)."""
    z_hi: np.ndarray
    """(P,) top of each part above the floor (m)."""


@dataclass(frozen=True)
class LaserGeometry:
    """Where the laser is for pitch angles ψ: its origin (head frame: x0 forward of the head
    centre, z0 above the floor, m), the head pitch β_0 (rad) and the head centre's height (m)."""

    x0: float
    z0: float
    pitch: float
    z_head: float


def rest_heights(psi: np.ndarray, robot: RobotParams) -> tuple[np.ndarray, float]:
    """Link heights (n,) (m) and head pitch (rad) of the body model's rest for ψ, the last
    few cached (the measured ψ repeats from tick to tick: encoder ticks)."""
    psi = np.ascontiguousarray(psi, dtype=float)
    try:
        return _rest_cached(psi.tobytes(), robot)
    except TypeError:  # an unhashable robot
        pose = rest(psi, robot)
        return pose.z, float(pose.head_pitch)


@lru_cache(maxsize=64)
def _rest_cached(psi_bytes: bytes, robot: RobotParams) -> tuple[np.ndarray, float]:
    pose = rest(np.frombuffer(psi_bytes, dtype=float), robot)
    z = pose.z.copy()
    z.flags.writeable = False
    return z, float(pose.head_pitch)


def laser_geometry(psi: np.ndarray, robot: RobotParams, tilt: bool | None = None) -> LaserGeometry:
    """The laser's height and pitch from the body model's rest for ψ (n−1,) (rad); with
    ``tilt`` False (default: ``robot.laser.tilt``) a level scan at ``laser.height``."""
    tilt = robot.laser.tilt if tilt is None else tilt
    if not tilt:
        return LaserGeometry(x0=0.0, z0=robot.laser.height, pitch=0.0,
                             z_head=robot.caster_height)
    z, pitch = rest_heights(psi, robot)
    z_head = float(z[0])
    mount = robot.laser.height - robot.caster_height
    return LaserGeometry(x0=mount * np.sin(pitch), z0=z_head + mount * np.cos(pitch),
                         pitch=pitch, z_head=z_head)


def beam_directions(angles: np.ndarray, pitch: float) -> np.ndarray:
    """(K, 3) unit beam directions in the head frame for beam angles (K,) (rad) and head
    pitch (rad, positive nose down): R_y(pitch) (cos a, sin a, 0)."""
    ca, sa = np.cos(angles), np.sin(angles)
    cp, sp = np.cos(pitch), np.sin(pitch)
    return np.stack([cp * ca, sa, -sp * ca], axis=-1)


def body_boxes(phi: np.ndarray, psi: np.ndarray, robot: RobotParams) -> BodyBoxes:
    """Links 2..n and their wheels for yaw angles φ (n−1,) and pitch angles ψ (n−1,) (rad),
    head frame: :func:`controller.self_view.body_parts_map` without link 1, which carries the
    laser."""
    from .self_view import body_parts_map  # self_view builds on this module's rest heights

    q = np.concatenate([[0.0, 0.0, np.pi], np.asarray(phi, dtype=float)])  # head frame
    parts = body_parts_map(q, psi, robot)
    seen = parts.link >= 2
    return BodyBoxes(corners=parts.corners[seen], z_lo=parts.z_lo[seen], z_hi=parts.z_hi[seen])


def inside_boxes(points: np.ndarray, boxes: BodyBoxes, margin: float = 0.0) -> np.ndarray:
    """(K,) bool: 3D points (K, 3) (head frame, z above the floor) within ``margin`` (m) of a
    box (rectangle sides and z range each grown by the margin)."""
    c = boxes.corners  # (P, 4, 2)
    origin = c[:, 0]
    ex, ey = c[:, 1] - c[:, 0], c[:, 3] - c[:, 0]
    lx, ly = np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1)
    rel = points[:, None, :2] - origin[None]  # (K, P, 2)
    u = np.einsum("kpi,pi->kp", rel, ex / lx[:, None])
    v = np.einsum("kpi,pi->kp", rel, ey / ly[:, None])
    zin = (points[:, None, 2] >= boxes.z_lo - margin) & (points[:, None, 2] <= boxes.z_hi + margin)
    inside = ((u >= -margin) & (u <= lx + margin) & (v >= -margin) & (v <= ly + margin) & zin)
    return inside.any(axis=1)


@dataclass(frozen=True)
class FilterResult:
    """A filtered scan's ranges and what was masked."""

    ranges: np.ndarray
    """(K,) horizontal ranges (m), NaN where masked or where there was no valid return."""
    self_hits: np.ndarray
    """(K,) bool: masked as the robot's own body."""
    floor: np.ndarray
    """(K,) bool: masked as the floor."""
    shadows: np.ndarray | None = None
    """(K,) bool: masked as a mixed pixel (shadow test)."""


SHADOW_WINDOW = 2
"""Neighbours on each side that the shadow test compares a return with."""


def shadow_mask(r: np.ndarray, angles: np.ndarray, min_angle: float,
                window: int = SHADOW_WINDOW) -> np.ndarray:
    """(K,) bool: shadow returns in ranges r (K,) (m, NaN = none) along beams at ``angles``
    (K,) (rad). A pair of valid returns within ``window`` beams is a shadow pair when the line
    between their points makes an angle with the nearer one's beam below ``min_angle`` or
    above π − ``min_angle`` (rad); of the pair the *farther* return is masked, so a thin
    foreground object (a pole) keeps its returns and what lies behind its edge goes. For
    ranges r_i, r_j and the angle Δ between the beams the angle at point i is
    atan2(r_j sin Δ, r_i − r_j cos Δ)."""
    out = np.zeros(len(r), dtype=bool)
    if min_angle <= 0 or len(r) < 2:
        return out
    with np.errstate(invalid="ignore"):
        for k in range(1, window + 1):
            ri, rj = r[:-k], r[k:]
            delta = np.abs(angles[k:] - angles[:-k])
            near_i = ri <= rj
            rn, rf = np.where(near_i, ri, rj), np.where(near_i, rj, ri)
            a = np.abs(np.arctan2(rf * np.sin(delta), rn - rf * np.cos(delta)))
            steep = (a < min_angle) | (a > np.pi - min_angle)
            shadow = np.isfinite(ri) & np.isfinite(rj) & steep
            out[:-k] |= shadow & ~near_i  # i is the farther one
            out[k:] |= shadow & near_i
    return out


def filter_ranges(ranges: np.ndarray, angles: np.ndarray, phi: np.ndarray, psi: np.ndarray,
                  robot: RobotParams) -> FilterResult:
    """The driver filter on one scan: ranges (K,) (m) along beams at ``angles`` (K,) (rad,
    laser frame) with the measured φ, ψ (n−1,) (rad). See the module docstring."""
    r = np.asarray(ranges, dtype=float)
    la = robot.laser
    geo = laser_geometry(psi, robot)
    d = beam_directions(np.asarray(angles, dtype=float), geo.pitch)
    origin = np.array([geo.x0, 0.0, geo.z0])
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(r)
    pts = origin + np.where(valid, r, 0.0)[:, None] * d
    floor = valid & (pts[:, 2] < la.floor_margin)
    own = np.zeros(len(r), dtype=bool)
    boxes = body_boxes(phi, psi, robot)
    m = la.filter_margin
    lo, hi = boxes.corners.min(axis=(0, 1)) - m, boxes.corners.max(axis=(0, 1)) + m
    near = np.all((pts[:, :2] >= lo) & (pts[:, :2] <= hi), axis=1)  # the body's bounding box
    idx = np.flatnonzero(valid & ~floor & near & (pts[:, 2] <= boxes.z_hi.max() + m))
    if len(idx):
        own[idx] = inside_boxes(pts[idx], boxes, m)
    kept = np.where(floor | own, np.nan, r)
    shadows = shadow_mask(kept, np.asarray(angles, dtype=float), la.shadow_angle)
    out = np.where(floor | own | shadows, np.nan, r * np.hypot(d[:, 0], d[:, 1]))
    return FilterResult(ranges=out, self_hits=own, floor=floor, shadows=shadows)


def filter_scan(scan, phi: np.ndarray, psi: np.ndarray, robot: RobotParams):
    """A copy of ``scan`` (a :class:`hardware.backend.Scan`-like object with ``ranges`` and
    ``angles``) with :func:`filter_ranges` applied; the scan itself when the filter is off."""
    if scan is None or not robot.laser.filter:
        return scan
    res = filter_ranges(scan.ranges, scan.angles, phi, psi, robot)
    return replace(scan, ranges=res.ranges)
