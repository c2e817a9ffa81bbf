"""Correlative search over a pose window, for recovery from large steps (docs/slam.md).

One job: given a map level, a guess and the scan end points, score *every* pose of a window
(±``window_xy`` m in x and y, ±``window_theta`` rad) on a coarse grid of poses and return the
best few as starting points for the Gauss–Newton refinement (``matcher.coarse_to_fine``).

Exhaustive multi-resolution search, our own code after two descriptions:

* Olson, "Real-Time Correlative Scan Matching", ICRA 2009: the score of a pose is a lookup sum
  over the projected points, evaluated for a whole grid of poses at once; a low-resolution
  table whose cell holds the *maximum* of the high-resolution cells it covers gives an upper
  bound, so a coarse pass can pick where the fine pass looks.
* Hess, Kohler, Rapp, Andor, "Real-Time Loop Closure in 2D LIDAR SLAM", ICRA 2016
  (Cartographer's real-time correlative matcher): the angular step is chosen so that the
  farthest point moves by about one cell, δθ ≈ r / d_max.

Here the coarse pass runs on a map level (cell c = res·2^k) max-pooled over 3 × 3 cells, so
a pose within one cell and one angular step of the truth still scores every hit; translations
step by one cell and headings by δθ = c / d_90 (d_90 the 90th percentile range, so a few far
outliers do not multiply the headings). The score of a pose is Σ max(M − 0.5, 0) over the
points: unknown (0.5) and free cells add nothing, so a scan pushed into unexplored space does
not look good. The best poses, at least ``min_separation`` cells apart, are returned; the
refinement (Gauss–Newton, coarse to fine) and the final choice are the caller's.

All (heading, translation, point) lookups are one vectorised gather: headings × (2w/c + 1)² ×
points, with the points thinned to at most ``max_points``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter  # ~35 ms at import, not in the first gap search

from .grid import GridLevel


@dataclass(frozen=True)
class SearchResult:
    """Candidates of a correlative search, best first.

    poses_world : (K, 3) candidate poses (x m, y m, θ rad) of the base in the map frame.
    scores : (K,) their coarse scores (Σ max(M − 0.5, 0) over the thinned points).
    evaluated : number of poses (or branch-and-bound nodes) scored.
    complete : False when a budget cut the search before it was exhaustive (then the
        candidates are the best found, not necessarily the window's best).
    """

    poses_world: np.ndarray
    scores: np.ndarray
    evaluated: int
    complete: bool = True


@dataclass(frozen=True)
class SearchPrior:
    """The motion prior inside a window search's score (docs/slam.md, "Gaps", item 8).

    A pose's score becomes S − w·Σᵢ eᵢ²/σᵢ², e = pose − window centre (the prediction) per axis
    x, y (m, map frame) and θ (rad), S the search score (Σ max(M − 0.5, 0) over the thinned
    points). The penalty is separable per axis, so over a box of poses (a branch-and-bound
    node: a block of translations at one heading) its minimum is exact: each axis's squared
    distance from 0 to its interval (0 if the interval holds 0), and S's bound minus that
    minimum bounds S − penalty over the box (the search stays exact). Cartographer's
    real-time correlative matcher weighs the distance from the initial guess in the same
    place, multiplying the score by exp(−(w_t·|t| + w_r·|θ|)²) with fixed weights
    (``real_time_correlative_scan_matcher_2d.cc``, ``ScoreCandidates``); here the weights are
    the prior's own.

    inv_var : (1/σ_x², 1/σ_y², 1/σ_θ²) (m⁻², m⁻², rad⁻²): the diagonal of the prior's
        covariance (the extrapolator's is diagonal, equal in x and y, so the map frame and
        the guess's frame give the same penalty).
    weight : w, score units per unit of eᵀ Σ⁻¹ e (``from_covariance``).
    """

    inv_var: tuple[float, float, float]
    weight: float

    @classmethod
    def from_covariance(cls, cov: np.ndarray, scan_sigma: float, n_points: int,
                        max_points: int) -> SearchPrior:
        """The prior of covariance ``cov`` (3 × 3; its diagonal) in the search score's units.

        ``recovery.gap_score`` ranks refined poses by −2 log of scan likelihood × prior,
        Σ(1 − M)²/σ_M² per level + eᵀ Σ⁻¹ e, over all ``n_points`` end points. On the search's
        pooled gain G = max(M − 0.5, 0) ∈ [0, ½] the chord (1 − M)² ≈ ¼ − G/2 (exact at an
        unknown cell and at a certain hit), and the search scores n = min(n_points,
        ``max_points``) thinned points, so −2 log L ≈ const − S·n_points / (2 n σ_M²): in S's
        units the prior weighs w = 2 n σ_M² / n_points (0.06 for MIT's 361 points, σ_M 0.3)."""
        n = max(min(n_points, max_points), 1)
        diag = np.diag(np.asarray(cov, dtype=float))
        return cls(tuple(float(v) for v in 1.0 / diag),
                   2.0 * n * scan_sigma ** 2 / max(n_points, 1))

    def heading_penalty(self, dtheta: np.ndarray) -> np.ndarray:
        """w·Δθ²/σ_θ² for headings ``dtheta`` (rad) from the centre's, Δθ wrapped to ±π (a
        window of ±π holds the half turn at both ends: the same heading, the same penalty)."""
        d = np.angle(np.exp(1j * np.asarray(dtheta, dtype=float)))
        return self.weight * self.inv_var[2] * d ** 2

    def block_penalty(self, dx: np.ndarray, dy: np.ndarray, span: int, res: float
                      ) -> np.ndarray:
        """The least translation penalty over blocks of ``span`` × ``span`` cells starting at
        offsets (dx, dy) (cells from the centre; cell ``res`` m): w·Σ (nearest offset·res)²/σ²
        per axis, the offset of the block nearest 0 (0 when the block holds it)."""
        def nearest(lo):
            lo = np.asarray(lo, dtype=float)
            hi = lo + (span - 1)
            return np.where(lo > 0, lo, np.where(hi < 0, hi, 0.0)) * res

        return self.weight * (self.inv_var[0] * nearest(dx) ** 2
                              + self.inv_var[1] * nearest(dy) ** 2)


def pooled_gain(prob: np.ndarray) -> np.ndarray:
    """max(M − 0.5, 0) of ``prob`` (float32) max-pooled over 3 × 3 cells, zero beyond it."""
    gain = np.maximum(prob - 0.5, 0.0).astype(np.float32)
    return maximum_filter(gain, size=3, mode="constant")


class PooledLevel:
    """A map level max-pooled over 3 × 3 cells, recomputed only when the level changed."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self.grid: np.ndarray | None = None

    def get(self, level: GridLevel) -> np.ndarray:
        key = (id(level), level.n_updates)
        if key != self._key:
            self.grid = pooled_gain(level.prob)
            self._key = key
        return self.grid


def _pooled_crop(level: GridLevel, pooled: np.ndarray | None, y0: int, y1: int, x0: int,
                 x1: int) -> np.ndarray:
    """Rows y0:y1, columns x0:x1 (inside the level) of the level's pooled gain: a crop of
    ``pooled``, or, when it is None, pooled from the cells of that crop and a 1-cell margin
    (the same values; at every 8th MIT scan the map changes between most searches, and
    pooling the whole 1280² level cost 15 ms a search, median, against ~1 ms for a crop)."""
    if pooled is not None:
        return pooled[y0:y1, x0:x1]
    ny, nx = level.prob.shape
    a, b = max(y0 - 1, 0), min(y1 + 1, ny)
    c, d = max(x0 - 1, 0), min(x1 + 1, nx)
    return pooled_gain(level.prob[a:b, c:d])[y0 - a:y1 - a, x0 - c:x1 - c]


def correlative_search(level: GridLevel, pooled: np.ndarray, pose_world: np.ndarray,
                       points_base: np.ndarray, window_xy: float, window_theta: float,
                       candidates: int = 4, max_points: int = 200,
                       min_separation: float = 2.0,
                       prior: SearchPrior | None = None) -> SearchResult:
    """Score every pose of the window around ``pose_world`` (see the module docstring).

    Parameters
    ----------
    level : the map level searched (cell size ``level.resolution`` m).
    pooled : that level's max-pooled gain (``PooledLevel.get(level)``), same shape; None:
        pooled here over the cells the window reads.
    pose_world : centre of the window (x m, y m, θ rad).
    points_base : scan end points in the base frame (m), shape (N, 2).
    window_xy : half width of the translation window (m).
    window_theta : half width of the heading window (rad).
    candidates : how many poses to return.
    max_points : points kept (evenly thinned) for scoring.
    min_separation : candidates closer than this (cells, or headings steps) to a better one
        are skipped.
    prior : the motion prior subtracted from every pose's score (``SearchPrior``; None: the
        scan alone).
    """
    pose_world = np.asarray(pose_world, dtype=float)
    win = window_lookups(level, pooled, pose_world, points_base, window_xy, window_theta,
                         max_points, 1)
    if win is None:
        return SearchResult(pose_world[None].copy(), np.zeros(1), 0)
    headings, res, n_xy, sub, base = win
    offs = np.arange(-n_xy, n_xy + 1)
    w = sub.shape[1]
    shift = (offs[:, None] * w + offs[None, :]).ravel()  # (T,) dy rows, dx columns
    flat = sub.ravel()
    scores = np.empty((len(headings), len(shift)), dtype=np.float32)
    for h in range(len(headings)):  # (T, P) gather per heading keeps memory small
        scores[h] = flat[base[h][None, :] + shift[:, None]].sum(axis=1)
    if prior is not None:
        ty, tx = np.divmod(np.arange(len(shift)), len(offs))
        scores -= (prior.heading_penalty(headings - pose_world[2])[:, None]
                   + prior.block_penalty(offs[tx], offs[ty], 1, res)[None, :]
                   ).astype(np.float32)
    order = np.argsort(scores, axis=None)[::-1]
    n_off = len(offs)
    nodes = ((h, *divmod(t, n_off)) for h, t in (divmod(int(k), len(shift)) for k in order))
    chosen = [node for _, node in pick_separated(nodes, candidates, min_separation)]
    poses = np.array([[pose_world[0] + offs[tx] * res, pose_world[1] + offs[ty] * res,
                       headings[h]] for h, ty, tx in chosen])
    vals = np.array([scores[h, ty * n_off + tx] for h, ty, tx in chosen], dtype=float)
    return SearchResult(poses, vals, int(scores.size))


def window_lookups(level: GridLevel, pooled: np.ndarray, pose_world: np.ndarray,
                   points_base: np.ndarray, window_xy: float, window_theta: float,
                   max_points: int, reach: int):
    """What a window search looks up: (headings (H,) rad, cell size m, n_xy (the translation
    half width in cells), ``sub`` (a crop of ``pooled`` holding every lookup at offsets
    −n_xy … n_xy + ``reach`` − 1 cells, zero outside the map), ``base`` (H, P) the flat index
    in ``sub`` of each heading's points at offset (0, 0)); None without points. The points are
    thinned evenly to ``max_points``; headings step by δθ = c / d₉₀ over ±min(window_theta, π).
    """
    pts = np.asarray(points_base, dtype=float)
    if len(pts) == 0:
        return None
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    res = level.resolution
    ranges = np.hypot(pts[:, 0], pts[:, 1])
    d90 = max(float(np.percentile(ranges, 90)), 2.0 * res)
    dth = res / d90
    n_th = int(np.ceil(min(window_theta, np.pi) / dth))
    headings = pose_world[2] + dth * np.arange(-n_th, n_th + 1)
    n_xy = int(np.ceil(window_xy / res))
    # rotated points in cells, relative to the window centre: (H, P)
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    centre = level.pose_world_to_cell(pose_world)
    px = (c * pts[:, 0] - s * pts[:, 1]) / res + centre[0]
    py = (s * pts[:, 0] + c * pts[:, 1]) / res + centre[1]
    ix = np.floor(px + 0.5).astype(np.int64)
    iy = np.floor(py + 0.5).astype(np.int64)
    ny, nx = level.prob.shape
    # pad so that every shifted lookup stays inside: out-of-grid reads are zero
    lo_x, hi_x = ix.min() - n_xy - 1, ix.max() + n_xy + 1 + reach
    lo_y, hi_y = iy.min() - n_xy - 1, iy.max() + n_xy + 1 + reach
    sub = np.zeros((hi_y - lo_y, hi_x - lo_x), dtype=np.float32)
    gx0, gx1 = max(lo_x, 0), min(hi_x, nx)
    gy0, gy1 = max(lo_y, 0), min(hi_y, ny)
    if gx0 < gx1 and gy0 < gy1:
        sub[gy0 - lo_y:gy1 - lo_y, gx0 - lo_x:gx1 - lo_x] = _pooled_crop(level, pooled, gy0, gy1,
                                                                      gx0, gx1)
    base = (iy - lo_y) * sub.shape[1] + (ix - lo_x)
    return headings, res, n_xy, sub, base


def pick_separated(nodes, candidates: int, min_separation: float
                   ) -> list[tuple[int, tuple[int, int, int]]]:
    """The first ``candidates`` of ``nodes`` (integer (heading, y, x) steps, best first) that
    are more than ``min_separation`` steps (L1) from every one taken before; (index, node)."""
    chosen: list[tuple[int, tuple[int, int, int]]] = []
    for i, (h, ty, tx) in enumerate(nodes):
        if all(abs(h - a) + abs(ty - b) + abs(tx - d) > min_separation
               for _, (a, b, d) in chosen):
            chosen.append((i, (h, ty, tx)))
            if len(chosen) == candidates:
                break
    return chosen
