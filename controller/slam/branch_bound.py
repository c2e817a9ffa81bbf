"""Branch-and-bound correlative search over a pose window (docs/slam.md, "Gaps").

One job: the same answer as scoring every pose of the window on one map level (the exhaustive
search of ``correlative.py``), found without scoring most of them. After Hess, Kohler, Rapp,
Andor, "Real-Time Loop Closure in 2D LIDAR SLAM", ICRA 2016, Sec. V (and Olson, ICRA 2009,
whose low-resolution maximum tables bound the score); our own code, vectorised for numpy.

* **Score** of a pose: Σ G over the (thinned) end points, G = the level's max(M − 0.5, 0)
  max-pooled over 3 × 3 cells (``correlative.PooledLevel``: free and unknown cells add
  nothing); the leaves are one cell in x and y and δθ = c / d₉₀ in θ (c the cell, d₉₀ the 90th
  percentile range), as in the exhaustive search.
* **Precomputed max grids.** P₀ = G and P_d(x, y) = max of G over the 2^d × 2^d block of cells
  starting at (x, y), built by d halvings (P_d = max of P_{d−1} at 4 shifts of 2^{d−1}). A node
  of depth d stands for the 2^d × 2^d translations starting at its offset (one heading); the sum
  of P_d over its points bounds the score of every translation under it (Hess et al., eq. 15).
* **Search.** The root nodes (every heading, offsets every 2^D cells) are scored on P_D. A dive
  from the best few roots, always into the best child, gives leaves whose k-th best score is a
  first threshold; then depth by depth every node whose bound is not below the threshold is
  split into its 4 children and scored on the next finer grid. Every leaf scoring at least the
  threshold is kept: the exact best k leaves of the window (ties aside), at a small fraction of
  the exhaustive cost (measured in ``bench/slam_bench.py``).

Poses are (x m, y m, θ rad) of the base in the map frame; end points (N, 2) in m, base frame.
"""

from __future__ import annotations

import numpy as np

from .correlative import SearchResult, pick_separated, window_lookups
from .grid import GridLevel


def max_grids(gain: np.ndarray, depth: int) -> list[np.ndarray]:
    """[P₀ … P_depth]: P_d(y, x) = max of ``gain`` over rows y … y + 2^d − 1 and columns
    x … x + 2^d − 1 (zero beyond the array). Same shape as ``gain`` (ny, nx)."""
    grids = [gain]
    for d in range(1, depth + 1):
        h = 1 << (d - 1)
        prev = grids[-1]
        cur = prev.copy()
        cur[:, :-h] = np.maximum(cur[:, :-h], prev[:, h:])
        nxt = cur.copy()
        nxt[:-h, :] = np.maximum(nxt[:-h, :], cur[h:, :])
        grids.append(nxt)
    return grids


class _Scorer:
    """Sums of one grid over the end points of (heading, dx, dy) nodes: one flat gather."""

    def __init__(self, grids: list[np.ndarray], base: np.ndarray, width: int):
        self.flat = [g.ravel() for g in grids]
        self.base = base  # (H, P) flat index of each heading's points at offset (0, 0)
        self.width = width

    def __call__(self, d: int, h: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                 chunk: int = 4096) -> np.ndarray:
        out = np.empty(len(h), dtype=np.float64)
        for a in range(0, len(h), chunk):
            b = a + chunk
            idx = self.base[h[a:b]] + (dy[a:b] * self.width + dx[a:b])[:, None]
            out[a:b] = self.flat[d][idx].sum(axis=1)
        return out


def _children(h, dx, dy, d: int, n_xy: int):
    """The 4 children (depth d − 1) of nodes of depth d, inside the window (offsets ≤ n_xy)."""
    half = 1 << (d - 1)
    hs, xs, ys = [], [], []
    for ox in (0, half):
        for oy in (0, half):
            keep = (dx + ox <= n_xy) & (dy + oy <= n_xy)
            hs.append(h[keep])
            xs.append(dx[keep] + ox)
            ys.append(dy[keep] + oy)
    return np.concatenate(hs), np.concatenate(xs), np.concatenate(ys)


def branch_and_bound_search(level: GridLevel, pooled: np.ndarray, pose_world: np.ndarray,
                            points_base: np.ndarray, window_xy: float, window_theta: float,
                            candidates: int = 4, max_points: int = 200, depth: int = 3,
                            keep: int = 16, min_separation: float = 2.0) -> SearchResult:
    """The best poses of the window around ``pose_world`` on ``level`` (module docstring).

    The arguments up to ``max_points`` and ``min_separation`` are ``correlative_search``'s
    (the same window, points and score); in addition:

    depth : D, the coarsest max grid (root nodes span 2^D × 2^D cells).
    keep : the threshold is the ``keep``-th best leaf of the first dives: every leaf at least
        as good is found (the exact best ``keep``), and the candidates are picked from them.
    """
    pose_world = np.asarray(pose_world, dtype=float)
    # lookups at offsets −n_xy … n_xy + 2^D − 1: a node's block reaches 2^D − 1 beyond it
    win = window_lookups(level, pooled, pose_world, points_base, window_xy, window_theta,
                         max_points, 1 << depth)
    if win is None:
        return SearchResult(pose_world[None].copy(), np.zeros(1), 0)
    headings, res, n_xy, sub, base = win
    score = _Scorer(max_grids(sub, depth), base, sub.shape[1])
    # root nodes: every heading × offsets −n_xy, −n_xy + 2^D, … ≤ n_xy
    offs = np.arange(-n_xy, n_xy + 1, 1 << depth)
    H, X, Y = np.meshgrid(np.arange(len(headings)), offs, offs, indexing="ij")
    h, dx, dy = H.ravel(), X.ravel(), Y.ravel()
    bound = score(depth, h, dx, dy)
    evaluated = len(h)
    # first threshold: dive from the best roots into the best child down to a leaf
    keep = max(keep, candidates)
    leaves_h, leaves_x, leaves_y, leaves_s = [], [], [], []
    for k in np.argsort(bound)[::-1][:keep]:
        nh, nxo, nyo = h[k:k + 1], dx[k:k + 1], dy[k:k + 1]
        for d in range(depth, 0, -1):
            nh, nxo, nyo = _children(nh, nxo, nyo, d, n_xy)
            sc = score(d - 1, nh, nxo, nyo)
            evaluated += len(nh)
            b = int(np.argmax(sc))
            nh, nxo, nyo, best = nh[b:b + 1], nxo[b:b + 1], nyo[b:b + 1], sc[b]
        leaves_h.append(nh[0])
        leaves_x.append(nxo[0])
        leaves_y.append(nyo[0])
        leaves_s.append(best)
    threshold = float(np.sort(leaves_s)[::-1][min(keep, len(leaves_s)) - 1])
    # breadth first: split every node whose bound reaches the threshold
    live = bound >= threshold
    h, dx, dy = h[live], dx[live], dy[live]
    for d in range(depth, 0, -1):
        h, dx, dy = _children(h, dx, dy, d, n_xy)
        sc = score(d - 1, h, dx, dy)
        evaluated += len(h)
        live = sc >= threshold
        h, dx, dy, sc = h[live], dx[live], dy[live], sc[live]
    order = np.argsort(sc, kind="stable")[::-1]
    h, dx, dy, sc = h[order], dx[order], dy[order], sc[order]
    nodes = zip(h.tolist(), dy.tolist(), dx.tolist(), strict=True)
    chosen = [i for i, _ in pick_separated(nodes, candidates, min_separation)]
    poses = np.column_stack((pose_world[0] + dx[chosen] * res, pose_world[1] + dy[chosen] * res,
                             headings[h[chosen]]))
    return SearchResult(poses, sc[chosen].astype(float), int(evaluated))
