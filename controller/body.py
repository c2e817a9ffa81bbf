"""The body in the vertical plane (docs/body.md, docs/design.md §3a): heights, pitch
attitudes, floor contacts and static pitch torques from the pitch angles ψ.

Geometry (paper §II; derived in docs/body.md). Pitch joint k (ψ_k, k = 1..n−1) sits on the
wheel axle of link k+1, at that link's centre (the planar model of eq. 1 puts the axle
there), and turns the rear half of link k+1, and everything behind it, about the axle.
Yaw joints do not act in the vertical plane, so the body is a chain of n rigid *segments*
hinged at the axles J_1..J_{n−1}:

* S_0: link 1 and the front half of link 2 (from the head's nose, −l, to J_1, 2l);
* S_k, k = 1..n−2: the rear half of link k+1 and the front half of link k+2 (J_k to J_{k+1});
* S_{n−1}: the rear half of link n (J_{n−1} to the tail end).

Coordinates: u is the horizontal distance backward from the head centre, z is up, both in
metres. γ_k = ψ_1 + … + ψ_k is the attitude of S_k relative to S_0; a segment's attitude is
positive when its rear end is higher (REP-103 pitch about the link's y axis, i.e. nose down),
and ψ_k > 0 raises the side behind joint k. The floor touches: the caster, a ball under the
head centre whose lowest point is ``caster_height`` below link 1's axis; the wheels, circles
of ``wheel_radius`` around the axles; and, if the body sags that far, the underside corners
of the segments (``body_height`` / 2 below the axis).

Statics: with the joints held, the body is one rigid body. Resting on a flat floor under
gravity with contact forces ≥ 0, it lies on the edge of the lower convex hull of those
contact points (circles) under which its centre of gravity falls (:func:`rest`). Everything
within ``contact_tolerance`` of the floor touches it. The loads of the touching points are
the minimum-norm non-negative forces that balance gravity (equal compliant tyres), and the
static pitch torque of joint k is the moment of the loads behind it about its axle
(:func:`statics`).

The paper's small-angle assumption (§II) stays: the yaw kinematics ignore the pitch, and the
vertical plane is the body unrolled along its axis (docs/body.md gives the error bound).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import RobotParams

G = 9.81
"""Gravity (m/s²)."""

STATIC_MARGIN = 0.01
"""A mode's rest must hold its centre of gravity at least this far (m) inside the span of its
floor contacts (caster to last grounded wheel): closer, the first jolt of a switch (the
paper's "jerky" switches, §V) or the sag of the servos tips it."""

MAX_TILT = 1.0
"""Body tilts beyond this (rad) are not rests: the candidate pair would stand the body up."""


# ---- the rigid shape for given ψ --------------------------------------------------------------
def segment_attitudes(psi: np.ndarray) -> np.ndarray:
    """γ (..., n): attitude of every segment relative to S_0, γ_0 = 0, γ_k = Σ_{j≤k} ψ_j (rad)."""
    psi = np.asarray(psi, dtype=float)
    return np.concatenate([np.zeros(psi.shape[:-1] + (1,)), np.cumsum(psi, axis=-1)], axis=-1)


def _shape(psi: np.ndarray, robot: RobotParams):
    """The body in its own frame (head centre at the origin, S_0 along +u).

    Returns (gamma (..., n), axles (..., n−1, 2) J_1..J_{n−1}, candidate centres (..., K, 2),
    candidate radii (K,), candidate segment (K,), masses (M,), mass points (..., M, 2),
    mass segment (M,)). Candidates: index 0 the caster, 1..n−1 the wheels of links 2..n,
    then two underside corners per segment (front, rear).
    """
    n, l = robot.n, robot.l
    gamma = segment_attitudes(psi)
    d = np.stack([np.cos(gamma), np.sin(gamma)], axis=-1)  # (..., n, 2) along each segment
    up = np.stack([-np.sin(gamma), np.cos(gamma)], axis=-1)  # its upward normal
    head = np.zeros(gamma.shape[:-1] + (1, 2))
    axles = np.cumsum(2 * l * d[..., : n - 1, :], axis=-2)  # J_k = J_{k−1} + 2l d_{k−1}
    front = np.concatenate([head - l * d[..., :1, :], axles], axis=-2)  # segment front ends
    rear = np.concatenate([axles, axles[..., -1:, :] + l * d[..., -1:, :]], axis=-2)
    depth = robot.body_height / 2
    corners = np.stack([front - depth * up, rear - depth * up], axis=-2).reshape(
        gamma.shape[:-1] + (2 * n, 2))
    centres = np.concatenate([head, axles, corners], axis=-2)
    radii = np.concatenate([[robot.caster_height], np.full(n - 1, robot.wheel_radius),
                            np.zeros(2 * n)])
    owner = np.concatenate([[0], np.arange(1, n), np.repeat(np.arange(n), 2)])
    # Masses: each link uniform along its length, i.e. half at the middle of each half. The
    # front half of link i lies on S_{i−2}, its rear half on S_{i−1}.
    m = np.asarray(robot.mass_vector(), dtype=float)
    pts = np.concatenate([head, axles - 0.5 * l * d[..., : n - 1, :],
                          axles + 0.5 * l * d[..., 1:, :]], axis=-2)
    mass = np.concatenate([m[:1], m[1:] / 2, m[1:] / 2])
    mseg = np.concatenate([[0], np.arange(n - 1), np.arange(1, n)])
    return gamma, axles, centres, radii, owner, mass, pts, mseg


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _pairs(k: int) -> tuple[np.ndarray, np.ndarray]:
    if k not in _PAIRS:
        _PAIRS[k] = np.triu_indices(k, 1)
    return _PAIRS[k]


@dataclass
class BodyPose:
    """The resting pose of the body for pitch angles ψ (all arrays with the batch shape of ψ).

    Heights are above the floor (m), attitudes in rad (positive: rear end higher).
    """

    psi: np.ndarray
    """(..., n−1) the pitch angles."""
    attitude: np.ndarray
    """(..., n) world attitude β_k of segment S_k (S_0 carries the head)."""
    tilt: np.ndarray
    """(...) rotation of the whole body from its own frame to the floor, β_0 (rad)."""
    z: np.ndarray
    """(..., n) height of each link centre on its axis: link 1 the head centre, links 2..n
    their axles (= wheel_radius when the wheels touch)."""
    wheel_clearance: np.ndarray
    """(..., n−1) height of the lowest point of each wheel (links 2..n)."""
    caster_clearance: np.ndarray
    """(...) height of the caster's lowest point."""
    underside_clearance: np.ndarray
    """(...) lowest point of the body's underside."""
    contact: np.ndarray
    """(..., n−1) bool: the wheels of links 2..n touch the floor."""
    caster: np.ndarray
    """(...) bool: the caster touches the floor."""
    belly: np.ndarray
    """(...) bool: some part of the body's underside touches the floor."""
    u: np.ndarray
    """(..., n) horizontal position (m, backward from the head centre) of each link centre."""
    cog: np.ndarray
    """(..., 2) the centre of gravity: horizontal position (as ``u``) and height (m)."""

    @property
    def head_pitch(self) -> np.ndarray:
        """Pitch of the head (rad, REP-103: positive nose down): the attitude of S_0."""
        return self.attitude[..., 0]


def rest(psi: np.ndarray, robot: RobotParams) -> BodyPose:
    """The pose in which the rigid body with joint angles ψ (..., n−1) rests on a flat floor.

    For every pair of contact points (circles) the body is turned so that both are lowest;
    the pair is the rest when no other point is below them and the centre of gravity lies
    between them (gravity, rigid links, contact forces ≥ 0). Vectorised over ψ's batch.
    """
    psi = np.asarray(psi, dtype=float)
    if psi.shape[-1] != robot.n - 1:
        raise ValueError(f"psi must have n−1 = {robot.n - 1} entries, got {psi.shape[-1]}")
    batch = psi.shape[:-1]
    gamma, axles, c, rho, _, mass, mpts, _ = _shape(psi.reshape(-1, robot.n - 1), robot)
    cog = np.einsum("bmk,m->bk", mpts, mass) / mass.sum()
    n = robot.n
    # The caster and the wheels first: the underside corners sit higher, so they can only
    # matter when that rest puts one of them below the floor (then all points are tried).
    a, f0, found = _rest_pairs(c[:, :n], rho[:n], cog)
    heights = c[..., 0] * np.sin(a)[:, None] + c[..., 1] * np.cos(a)[:, None] - rho - f0[:, None]
    redo = ~found | np.any(heights < -1e-9, axis=-1)
    if np.any(redo):
        a[redo], f0[redo], _ = _rest_pairs(c[redo], rho, cog[redo])
        ar = a[redo][:, None]
        heights[redo] = (c[redo][..., 0] * np.sin(ar) + c[redo][..., 1] * np.cos(ar) - rho
                         - f0[redo][:, None])
    ca1, sa1 = np.cos(a)[:, None], np.sin(a)[:, None]
    tol = robot.contact_tolerance
    axis_z = (axles[..., 1] * ca1 + axles[..., 0] * sa1) - f0[:, None]  # (B, n−1)
    u_axles = axles[..., 0] * ca1 - axles[..., 1] * sa1

    def out(x, tail=()):
        return x.reshape(batch + tail)

    under = heights[:, n:].min(axis=-1)
    return BodyPose(
        psi=psi, attitude=out(gamma + a[:, None], (n,)), tilt=out(a),
        z=out(np.concatenate([-f0[:, None], axis_z], axis=-1), (n,)),  # head centre: origin
        wheel_clearance=out(heights[:, 1:n], (n - 1,)), caster_clearance=out(heights[:, 0]),
        underside_clearance=out(under), contact=out(heights[:, 1:n] <= tol, (n - 1,)),
        caster=out(heights[:, 0] <= tol), belly=out(under <= tol),
        u=out(np.concatenate([np.zeros((len(a), 1)), u_axles], axis=-1), (n,)),
        cog=out(np.stack([cog[:, 0] * ca1[:, 0] - cog[:, 1] * sa1[:, 0],
                          cog[:, 1] * ca1[:, 0] + cog[:, 0] * sa1[:, 0] - f0], axis=-1), (2,)))


def _rest_pairs(c: np.ndarray, rho: np.ndarray, cog: np.ndarray):
    """Rest over the contact circles (centres c (B, K, 2), radii rho (K,)) of bodies with
    centres of gravity cog (B, 2): (tilt (B,), floor height in the turned frame (B,), whether
    a valid pair was found (B,)). Every pair of circles is turned to touch a horizontal
    floor together; the rest is the pair with nothing below it and the centre of gravity
    between its two contacts (several pairs only when more contacts are collinear, and then
    they agree)."""
    ia, ib = _pairs(c.shape[-2])
    du = c[:, ia, 0] - c[:, ib, 0]
    dz = c[:, ia, 1] - c[:, ib, 1]
    R = np.hypot(du, dz)
    distinct = R > 1e-9  # coincident points (corners at a straight joint) make no pair
    alpha = np.where(distinct, _pair_tilt(du, dz, rho[ia] - rho[ib], np.where(distinct, R, 1.0)),
                     0.0)
    ca, sa = np.cos(alpha), np.sin(alpha)  # (B, P)
    # World heights of every circle's lowest point for every pair's tilt.
    low = c[:, None, :, 0] * sa[..., None] + c[:, None, :, 1] * ca[..., None] - rho  # (B, P, K)
    floor = low[:, np.arange(len(ia)), ia]
    above = np.all(low >= floor[..., None] - 1e-9, axis=-1)
    ua = c[:, ia, 0] * ca - c[:, ia, 1] * sa  # contacts lie under the circle centres
    ub = c[:, ib, 0] * ca - c[:, ib, 1] * sa
    ug = cog[:, None, 0] * ca - cog[:, None, 1] * sa
    lo, hi = np.minimum(ua, ub), np.maximum(ua, ub)
    ok = (np.abs(alpha) <= MAX_TILT) & distinct
    valid = above & ok & (ug >= lo - 1e-12) & (ug <= hi + 1e-12)
    # With no valid pair (numerically marginal) the least violating one.
    score = np.where(valid, 0.0, np.maximum(lo - ug, ug - hi).clip(0)
                     + np.where(above, 0.0, 1.0) + np.where(ok, 0.0, 10.0))
    best = np.argmin(score, axis=-1)
    rows = np.arange(len(best))
    return alpha[rows, best], floor[rows, best], valid[rows, best]


def _pair_tilt(du, dz, dr, R):
    """The tilt α (rad, |α| ≤ π/2 where one exists) at which two circles touch the same
    horizontal floor: du sin α + dz cos α = dr (differences of centre u, z and radius)."""
    phi = np.arctan2(dz, du)
    s = np.arcsin(np.clip(dr / R, -1.0, 1.0))
    a1 = (s - phi + np.pi) % (2 * np.pi) - np.pi
    a2 = (np.pi - s - phi + np.pi) % (2 * np.pi) - np.pi
    return np.where(np.abs(a1) <= np.abs(a2), a1, a2)


def rest_reference(psi: np.ndarray, robot: RobotParams) -> tuple[float, np.ndarray]:
    """The naive form of :func:`rest` for one ψ (the benchmark's baseline and the tests'
    cross-check): a plain loop over the contact pairs. Returns (tilt, heights (K,))."""
    _, _, c, rho, _, mass, mpts, _ = _shape(np.asarray(psi, float), robot)
    cog = mass @ mpts / mass.sum()
    best = None
    K = len(c)
    for i in range(K):
        for j in range(i + 1, K):
            du, dz, dr = c[i, 0] - c[j, 0], c[i, 1] - c[j, 1], rho[i] - rho[j]
            R = float(np.hypot(du, dz))
            if R < 1e-9:
                continue
            phi, s0 = float(np.arctan2(dz, du)), float(np.arcsin(np.clip(dr / R, -1, 1)))
            a1 = (s0 - phi + np.pi) % (2 * np.pi) - np.pi
            a2 = (np.pi - s0 - phi + np.pi) % (2 * np.pi) - np.pi
            a = a1 if abs(a1) <= abs(a2) else a2
            if abs(a) > MAX_TILT:
                continue
            s, co = np.sin(a), np.cos(a)
            low = [c[k, 0] * s + c[k, 1] * co - rho[k] for k in range(K)]
            if min(low) < low[i] - 1e-9:
                continue
            ui, uj = c[i, 0] * co - c[i, 1] * s, c[j, 0] * co - c[j, 1] * s
            ug = cog[0] * co - cog[1] * s
            if min(ui, uj) - 1e-12 <= ug <= max(ui, uj) + 1e-12:
                best = (a, np.array(low) - low[i])
                break
        if best is not None:
            break
    if best is None:
        raise ValueError("no rest found")
    return best


def contact(psi: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(..., n−1) bool: which wheels (links 2..n) touch a flat floor for pitch angles ψ."""
    return rest(psi, robot).contact


def head_rotation(theta1: float, pitch: float) -> np.ndarray:
    """(3, 3) rotation of the head frame (x forward, y left, z up) in ``map``: yaw θ_1 − π
    (docs/design.md §1), then pitch about the head's y axis (positive nose down)."""
    yaw = theta1 - np.pi
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return Rz @ Ry


# ---- statics: loads and pitch torques -------------------------------------------------------
@dataclass
class Statics:
    """Loads and torques of one resting pose."""

    pose: BodyPose
    wheel_force: np.ndarray
    """(n−1,) load on each wheel pair (N), 0 off the floor."""
    caster_force: float
    underside_force: float
    """Load on the body's underside (N): nonzero only when the body rests on it."""
    u_cog: float
    """Horizontal position of the centre of gravity (m, backward from the head centre)."""
    torque: np.ndarray
    """(n−1,) static moment (N·m) of gravity and floor loads behind each pitch joint about
    its axle; positive tends to raise the rear. The servo must hold −torque."""

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.torque))) if len(self.torque) else 0.0


def contact_forces(u: np.ndarray, weight: float, u_cog: float) -> np.ndarray:
    """Minimum-norm loads f ≥ 0 (N) at horizontal positions u (k,) balancing ``weight`` (N)
    with its centre at ``u_cog``: Σf = W, Σ f u = W u_cog. The solution is f = max(0, λ + μu)
    (equal compliant tyres); the loaded set is all points, or all but some at one end."""
    u = np.asarray(u, dtype=float)
    order = np.argsort(u)
    us = u[order]
    k = len(us)
    best = None
    for lo in range(k):  # drop the lo smallest or the hi−… largest positions
        for hi in range(k, lo, -1):
            s = us[lo:hi]
            if len(s) == 1:
                lam, mu = (weight, 0.0) if abs(s[0] - u_cog) < 1e-9 else (np.nan, np.nan)
            else:
                A = np.array([[len(s), s.sum()], [s.sum(), (s * s).sum()]])
                if abs(np.linalg.det(A)) < 1e-15:
                    continue
                lam, mu = np.linalg.solve(A, [weight, weight * u_cog])
            if not np.isfinite(lam):
                continue
            f = lam + mu * us
            inner, outer = f[lo:hi], np.r_[f[:lo], f[hi:]]
            if np.all(inner >= -1e-9) and np.all(outer <= 1e-9):
                best = np.zeros(k)
                best[lo:hi] = np.maximum(inner, 0.0)
                break
        if best is not None:
            break
    if best is None:  # the centre of gravity is outside the contacts: no static solution
        best = np.full(k, np.nan)
    out = np.empty(k)
    out[order] = best
    return out


def statics(psi: np.ndarray, robot: RobotParams) -> Statics:
    """Rest pose, floor loads and static pitch torques for one ψ (n−1,)."""
    psi = np.asarray(psi, dtype=float)
    pose = rest(psi, robot)
    gamma, axles, c, rho, owner, mass, mpts, mseg = _shape(psi, robot)
    a = float(pose.tilt)
    ca, sa = np.cos(a), np.sin(a)
    uc = c[:, 0] * ca - c[:, 1] * sa
    um = mpts[:, 0] * ca - mpts[:, 1] * sa
    uj = axles[:, 0] * ca - axles[:, 1] * sa
    n = robot.n
    heights = np.concatenate([[pose.caster_clearance], pose.wheel_clearance,
                              _corner_heights(psi, robot, a, c, rho)])
    touching = heights <= robot.contact_tolerance
    weight = G * mass.sum()
    u_cog = float(mass @ um / mass.sum())
    f = np.zeros(len(c))
    f[touching] = contact_forces(uc[touching], weight, u_cog)
    torque = np.empty(n - 1)
    for k in range(1, n):  # joint k at J_k: everything on segments k..n−1
        rear_c, rear_m = owner >= k, mseg >= k
        torque[k - 1] = (np.sum((uc[rear_c] - uj[k - 1]) * f[rear_c])
                         - G * np.sum((um[rear_m] - uj[k - 1]) * mass[rear_m]))
    return Statics(pose=pose, wheel_force=f[1:n], caster_force=float(f[0]),
                   underside_force=float(np.sum(f[n:])), u_cog=u_cog, torque=torque)


def _corner_heights(psi, robot, a, c, rho) -> np.ndarray:
    low = c[:, 0] * np.sin(a) + c[:, 1] * np.cos(a) - rho
    floor = low.min()
    return (low - floor)[robot.n:]


# ---- pitch references from the model --------------------------------------------------------
def psi_for_clearances(h: np.ndarray, robot: RobotParams) -> np.ndarray:
    """ψ (..., n−1) that puts the caster on the floor and the wheels of links 2..n at the
    clearances h (..., n−1) (m): every segment between two axles is set to the line through
    them, S_0 through the caster and J_1, and the tail half S_{n−1} level."""
    h = np.asarray(h, dtype=float)
    l, r = robot.l, robot.wheel_radius
    axis = r + h  # axle heights of links 2..n
    s0 = (axis[..., :1] - robot.caster_height) / (2 * l)
    sk = (axis[..., 1:] - axis[..., :-1]) / (2 * l)
    beta = np.arcsin(np.clip(np.concatenate([s0, sk], axis=-1), -1.0, 1.0))  # S_0..S_{n−2}
    beta = np.concatenate([beta, np.zeros(beta.shape[:-1] + (1,))], axis=-1)  # S_{n−1} level
    return np.diff(beta, axis=-1)


def mode_clearances(lifted: frozenset[int], robot: RobotParams) -> np.ndarray:
    """(n−1,) target wheel clearances of a mode: ``lift_clearance`` for its links, 0 elsewhere."""
    h = np.zeros(robot.n - 1)
    for i in lifted:
        if not 2 <= i <= robot.n:
            raise ValueError(f"lifted link {i} is not a wheeled link (2..{robot.n})")
        h[i - 2] = robot.lift_clearance
    return h


def pitch_reference(lifted: frozenset[int], robot: RobotParams) -> np.ndarray:
    """Pitch references ψ_d (n−1,) (rad) that lift exactly the links of a mode by
    ``lift_clearance`` and keep every other wheel and the caster on the floor."""
    return psi_for_clearances(mode_clearances(frozenset(lifted), robot), robot)


LIFT_STEPS = 16
"""λ grid on which :func:`lift_duration` finds the fastest-moving joint."""


def lift_duration(h_from: np.ndarray, h_to: np.ndarray, robot: RobotParams) -> np.ndarray:
    """Time (s) of the lift from clearances h_from to h_to (each (..., n−1)) along
    :func:`lift_path` with no pitch joint faster than ``pitch_speed``."""
    lam = np.linspace(0.0, 1.0, LIFT_STEPS + 1)
    h_from, h_to = np.asarray(h_from, float), np.asarray(h_to, float)
    path = psi_for_clearances(h_from[..., None, :] + lam[:, None] * (h_to - h_from)[..., None, :],
                              robot)  # (..., S+1, n−1)
    step = np.abs(np.diff(path, axis=-2)).max(axis=(-1, -2))
    return 1.02 * LIFT_STEPS * step / robot.pitch_speed


def lift_path(h_from: np.ndarray, h_to: np.ndarray, lam: float) -> np.ndarray:
    """Clearances at fraction λ ∈ [0, 1] of a lift: linear in λ, so a wheel on the floor in
    both end poses stays on it and every other wheel moves monotonically."""
    lam = min(max(float(lam), 0.0), 1.0)
    return (1.0 - lam) * np.asarray(h_from, float) + lam * np.asarray(h_to, float)
