"""Negative information of a scan: beams that pass through cells the map holds occupied.

One job: the see-through residual of a pose, the part of a beam model (Thrun, Burgard, Fox,
"Probabilistic Robotics", 2005, §6.3) that the end-point cost Σ(1 − M)² of the matcher leaves
out. A beam that ends at range r says the cells before r are free; where the map holds one of
them occupied, the laser has seen through a wall, and the pose is contradicted. The end-point
cost cannot tell two poses apart when both put the end points on mapped walls, e.g. in a
straight corridor seen ahead and seen turned 180° (docs/slam.md, "Gaps"); the walls the turned
pose's beams then cross (the far end of the mapped corridor, doors, a junction) can.

For each beam the residual is ρ = 2·max(M − 0.5, 0) of the most occupied cell along the ray
from the laser to ``margin`` cells before the end point (M the level's occupancy, nearest
cell; unknown and free cells give 0; the margin leaves out the end point's own wall, blurred
over a cell or two), so ρ ∈ [0, 1] is on the scale of the end point's residual 1 − M, and the
see-through cost is Σ ρ².

Poses are (x m, y m, θ rad) of the base in the map frame; end points (N, 2) in m, base frame;
``origin_base`` is the laser's position in the base frame (m).
"""

from __future__ import annotations

import numpy as np

from .grid import GridLevel


def see_through_cost(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray,
                     origin_base: np.ndarray | None = None, max_points: int = 120,
                     margin: float = 2.0) -> float:
    """Σ ρ² over the beams (module docstring), estimated from at most ``max_points`` of them
    (evenly thinned; the sum is scaled back to all N); samples every cell along each ray of
    ``level``; ``margin`` in cells; ``origin_base`` None: the base's origin."""
    pts = np.asarray(points_base, dtype=float)
    if len(pts) == 0:
        return 0.0
    n_all = len(pts)
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    p = level.pose_world_to_cell(pose_world)
    c, s = np.cos(p[2]), np.sin(p[2])
    o = np.zeros(2) if origin_base is None else np.asarray(origin_base, dtype=float)[:2]
    q = np.vstack((o[None], pts)) / level.resolution
    x = c * q[:, 0] - s * q[:, 1] + p[0]
    y = s * q[:, 0] + c * q[:, 1] + p[1]
    ox, oy, ex, ey = x[0], y[0], x[1:], y[1:]
    length = np.hypot(ex - ox, ey - oy)                      # (P,) cells
    n = np.maximum(np.floor(length - margin), 0).astype(int)
    if n.max(initial=0) < 1:
        return 0.0
    k = np.arange(1, n.max() + 1)                            # (S,) samples, one a cell
    f = k[None, :] / np.maximum(length, 1e-9)[:, None]       # (P, S) fraction of the ray
    ix = np.floor(ox + f * (ex - ox)[:, None] + 0.5).astype(np.int64)
    iy = np.floor(oy + f * (ey - oy)[:, None] + 0.5).astype(np.int64)
    ny, nx = level.prob.shape
    valid = (k[None, :] <= n[:, None]) & (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
    m = np.zeros(ix.shape)
    m[valid] = level.prob[iy[valid], ix[valid]]
    rho = 2.0 * np.maximum(m.max(axis=1) - 0.5, 0.0)
    return float(rho @ rho) * n_all / len(pts)
