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
* **Search.** The root nodes (every heading, offsets every 2^D cells) are scored on P_D. Dives
  from the best ``keep`` roots, always into the best child, give leaves whose ``keep``-th best
  score is the threshold T; the candidates are the best separated leaves among all leaves ≥ T.
  **Best first** (the default): the open nodes with the highest bounds are split first, in
  vectorised rounds, and the search ends when no open node's bound reaches max(T, the k-th
  separated pick found so far); Cartographer's depth-first search prunes by the best score
  so far in the same way (Hess et al., Sec. V), here with the k-th pick because k candidates
  are kept. **Breadth first** (``best_first=False``, the search before issue 12's stop 22):
  depth by depth every node whose bound reaches T is split; T, the 16th of 16 dives, is often
  far below the k-th pick where the score landscape is flat (a corridor), and the search then
  scores more nodes than the window has leaves. Both return the same candidates (equal scores
  are ordered alike), best first at a fraction of the nodes (``bench/slam_bench.py``).
* **Budget.** ``max_nodes`` cuts the best-first search; the result says ``complete=False`` and
  holds the best leaves found.

Poses are (x m, y m, θ rad) of the base in the map frame; end points (N, 2) in m, base frame.
"""

from __future__ import annotations

import numpy as np

from .correlative import SearchPrior, SearchResult, pick_separated, window_lookups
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
    """Sums of one grid over the end points of (heading, dx, dy) nodes: one flat gather per
    chunk of nodes. Measured per node of 120 points: int32 indices and ``np.take`` 1.6× faster
    than int64 fancy indexing; chunks of 256 nodes (120 kB temporaries) 5× faster than of 4096
    (2 MB temporaries, freshly mapped memory each time: page faults).

    With a ``prior`` (``correlative.SearchPrior``) a node's value is its bound minus the
    prior's least penalty over the node's box (its heading's, plus the block's nearest
    translation's): still a bound of score − penalty over the box, exact at a leaf."""

    def __init__(self, grids: list[np.ndarray], base: np.ndarray, width: int,
                 prior: SearchPrior | None = None, dtheta: np.ndarray | None = None,
                 res: float = 1.0):
        self.flat = [g.ravel() for g in grids]
        self.base = base.astype(np.int32)  # (H, P) flat index of each heading's points at (0, 0)
        self.width = width
        self.prior, self.res = prior, res
        self.heading_pen = None if prior is None else prior.heading_penalty(dtheta)

    def penalty(self, d: int, h: np.ndarray, dx: np.ndarray, dy: np.ndarray):
        """The prior's least penalty over nodes of depth ``d`` (0 without a prior)."""
        if self.prior is None:
            return 0.0
        return self.heading_pen[h] + self.prior.block_penalty(dx, dy, 1 << d, self.res)

    def __call__(self, d: int, h: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                 chunk: int = 256) -> np.ndarray:
        out = np.empty(len(h), dtype=np.float64)
        shift = (dy * self.width + dx).astype(np.int32)
        for a in range(0, len(h), chunk):
            b = a + chunk
            idx = self.base[h[a:b]] + shift[a:b, None]
            out[a:b] = np.take(self.flat[d], idx).sum(axis=1)
        return out - self.penalty(d, h, dx, dy)


def _scored_children(score: _Scorer, h, dx, dy, d: int, n_xy: int, chunk: int = 64):
    """The 4 children (depth d − 1) of nodes of depth d inside the window, with their scores
    on the next finer grid: the same values as ``score(d − 1, *_children(...))``, with each
    parent's index row gathered once for its 4 children (~20 % less per node, measured).
    Returns (h, dx, dy, score), parent by parent."""
    half = 1 << (d - 1)
    ox = np.array([0, 0, half, half])
    oy = np.array([0, half, 0, half])
    step = (oy * score.width + ox).astype(np.int32)[None, :, None]
    shift = (dy * score.width + dx).astype(np.int32)
    flat = score.flat[d - 1]
    sc = np.empty((len(h), 4))
    for a in range(0, len(h), chunk):
        b = a + chunk
        rows = score.base[h[a:b]] + shift[a:b, None]
        sc[a:b] = np.take(flat, rows[:, None, :] + step).sum(axis=2)
    cx, cy = (dx[:, None] + ox).ravel(), (dy[:, None] + oy).ravel()
    keep = (cx <= n_xy) & (cy <= n_xy)
    ch, cx, cy = np.repeat(h, 4)[keep], cx[keep], cy[keep]
    return ch, cx, cy, sc.ravel()[keep] - score.penalty(d - 1, ch, cx, cy)


def _children(h, dx, dy, d: int, n_xy: int):
    """The 4 children (depth d − 1) of nodes of depth d, inside the window (offsets ≤ n_xy),
    offset by offset ((0, 0), (0, ½), (½, 0), (½, ½) of the parent's block in x, y)."""
    half = 1 << (d - 1)
    ox = np.array([0, 0, half, half])[:, None]
    oy = np.array([0, half, 0, half])[:, None]
    cx, cy = (dx[None, :] + ox).ravel(), (dy[None, :] + oy).ravel()
    keep = (cx <= n_xy) & (cy <= n_xy)
    return np.broadcast_to(h, (4, len(h))).ravel()[keep], cx[keep], cy[keep]


def _separated(h: np.ndarray, y: np.ndarray, x: np.ndarray, candidates: int,
               min_separation: float) -> np.ndarray:
    """Indices of the first ``candidates`` nodes (integer heading, y, x steps, best first) more
    than ``min_separation`` steps (L1) from every one taken before: ``pick_separated`` on
    arrays, one vectorised pass per pick."""
    free = np.ones(len(h), dtype=bool)
    chosen: list[int] = []
    while len(chosen) < candidates:
        left = np.flatnonzero(free)
        if len(left) == 0:
            break
        i = int(left[0])
        chosen.append(i)
        free &= (np.abs(h - h[i]) + np.abs(y - y[i]) + np.abs(x - x[i])) > min_separation
    return np.asarray(chosen, dtype=np.int64)


class _Leaves:
    """The leaves scored so far (heading, dx, dy, score) and the greedy pick of the best
    ``candidates`` separated ones among them, best score first. Equal scores are common
    (nearby poses hit the same cells) and are ordered as the breadth-first search ordered
    them, so both searches pick the same poses: the leaf that search made last goes first
    (``_generation``; the window of ± ``n_xy`` cells, roots of ``depth``, ``n_headings``)."""

    def __init__(self, candidates: int, min_separation: float, n_xy: int, depth: int,
                 n_headings: int):
        self.k, self.sep = candidates, min_separation
        self.n_xy, self.depth = n_xy, depth
        self.n_offs = len(range(-n_xy, n_xy + 1, 1 << depth))  # roots a side
        self.n_roots = n_headings * self.n_offs ** 2
        self.h = self.x = self.y = np.empty(0, dtype=np.int64)
        self.s = np.empty(0)

    def add(self, h, dx, dy, s) -> None:
        self.h, self.x = np.concatenate((self.h, h)), np.concatenate((self.x, dx))
        self.y, self.s = np.concatenate((self.y, dy)), np.concatenate((self.s, s))

    def _generation(self, h, dx, dy) -> np.ndarray:
        """Where the breadth-first search made each leaf: its parents' order kept, each split
        appending the children offset by offset ((0, 0), (0, ½), (½, 0), (½, ½)), so the
        position is ordered by the last split's offset, then the one before, …, then the
        root's index (heading, x, y)."""
        u, v = dx + self.n_xy, dy + self.n_xy
        gen = np.zeros(len(h), dtype=np.int64)
        for d in range(self.depth):
            gen = 4 * gen + 2 * ((u >> d) & 1) + ((v >> d) & 1)
        root = (h * self.n_offs + (u >> self.depth)) * self.n_offs + (v >> self.depth)
        return gen * self.n_roots + root

    def pick(self) -> tuple[np.ndarray, float]:
        """(indices of the picks, best first; the k-th pick's score, −inf with fewer picks).
        Only the best leaves are sorted (every leaf scoring at least the m-th best, ties
        included), more when they hold fewer than k picks."""
        n, m = len(self.s), 32 * self.k
        while True:
            if m >= n:
                top = np.arange(n)
            else:
                top = np.flatnonzero(self.s >= -np.partition(-self.s, m)[m])
            gen = self._generation(self.h[top], self.x[top], self.y[top])
            top = top[np.lexsort((-gen, -self.s[top]))]
            chosen = _separated(self.h[top], self.y[top], self.x[top], self.k, self.sep)
            if len(chosen) == self.k or m >= n:
                picks = top[chosen]
                return picks, (float(self.s[picks[-1]]) if len(chosen) == self.k else -np.inf)
            m *= 4


DIVE_BONUS = 3.0
"""Score units added to an open node's priority per level below the roots (the order of
splitting only; the end test is on the bound alone, so a complete search is unchanged):
among near-equal bounds the deeper nodes go first, so leaves, and with them the threshold,
come sooner, and a search cut by its budget holds better leaves (on the 8 slowest windows of
MIT every 8th, cut at 40 000 nodes: the true best leaf in 6 of 8, against 1 of 8 without)."""


BATCH_SHARE = 8
"""A round splits at least this share (1/8) of the open nodes above the threshold (at least
``batch``): fewer rounds where many nodes are open; each round costs ~0.2 ms of numpy calls."""


class _Open:
    """The nodes made so far, in growing buffers (no copies of the whole set per round: at
    ~10⁵ nodes those cost more than the scoring, freshly mapped memory each time): heading,
    dx, dy, depth (int32 rows) and bound; a node once split has bound −inf."""

    def __init__(self, h, dx, dy, depth: int, bound):
        n = len(h)
        self.n, self.cap = n, max(4 * n, 1024)
        self.nodes = np.empty((self.cap, 4), dtype=np.int32)
        self.nodes[:n] = np.column_stack((h, dx, dy, np.full(n, depth)))
        self.bound = np.full(self.cap, -np.inf)
        self.bound[:n] = bound

    def add(self, h, dx, dy, depth: int, bound) -> None:
        m = len(h)
        if self.n + m > self.cap:
            self.cap = 2 * (self.n + m)
            nodes = np.empty((self.cap, 4), dtype=np.int32)
            nodes[:self.n] = self.nodes[:self.n]
            b = np.full(self.cap, -np.inf)
            b[:self.n] = self.bound[:self.n]
            self.nodes, self.bound = nodes, b
        rows = self.nodes[self.n:self.n + m]
        rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = h, dx, dy, depth
        self.bound[self.n:self.n + m] = bound
        self.n += m


def _best_first(score: _Scorer, h, dx, dy, bound, depth: int, n_xy: int, candidates: int,
                min_separation: float, floor: float, max_nodes: int, batch: int,
                n_headings: int, spent: int = 0):
    """Best-first branch and bound from the root nodes (h, dx, dy) of ``depth`` with their
    ``bound``, over the leaves scoring at least ``floor`` (the dives' threshold): the open
    nodes with the highest priority (bound, ``DIVE_BONUS``) are split first, ``batch`` a
    round, and the search ends when no open node's bound reaches max(floor, the k-th pick's
    score): the picks are then those among *all* leaves ≥ ``floor``, as the breadth-first
    search finds them. ``max_nodes`` > 0 cuts it after that many nodes scored, the roots and
    the ``spent`` nodes of the dives included (once it holds a leaf ≥ ``floor``, diving for
    one if it has none: a cut search returns its best leaves). Open nodes below the threshold stay open:
    adding a better leaf can lower the k-th pick (it may block two picks). Returns (leaves,
    picks, nodes scored, complete)."""
    leaves = _Leaves(candidates, min_separation, n_xy, depth, n_headings)
    tree = _Open(h, dx, dy, depth, bound)
    evaluated, complete = len(h) + spent, True
    thr = floor
    while True:
        pool = np.flatnonzero(tree.bound[:tree.n] >= thr)
        if len(pool) == 0:
            break
        past = bool(max_nodes) and evaluated >= max_nodes
        if past and len(leaves.s):
            complete = False
            break
        n_take = max(batch, len(pool) // BATCH_SHARE)
        if past:  # over the budget without a leaf: dive, the deepest open nodes first
            pool = pool[tree.nodes[pool, 3] == tree.nodes[pool, 3].min()]
            n_take = 2 * candidates
        elif max_nodes:
            n_take = max(min(n_take, (max_nodes - evaluated) // 4), 1)
        if len(pool) > n_take:
            prio = tree.bound[pool] - DIVE_BONUS * tree.nodes[pool, 3]
            pool = pool[np.argpartition(-prio, n_take)[:n_take]]
        split = tree.nodes[pool].astype(np.int64)
        tree.bound[pool] = -np.inf
        best_new = -np.inf
        for d in np.unique(split[:, 3]).tolist():
            part = split[split[:, 3] == d]
            ch, cx, cy, sc = _scored_children(score, part[:, 0], part[:, 1], part[:, 2], d,
                                              n_xy)
            evaluated += len(ch)
            if d == 1:
                ok = sc >= floor
                leaves.add(ch[ok], cx[ok], cy[ok], sc[ok])
                best_new = max(best_new, float(sc.max(initial=-np.inf)))
            else:
                tree.add(ch, cx, cy, d - 1, sc)
        if best_new >= thr:  # only a leaf reaching the k-th pick can change the picks
            thr = max(floor, leaves.pick()[1])
    picks, _ = leaves.pick()
    return leaves, picks, evaluated, complete


def _dive_threshold(score: _Scorer, h, dx, dy, bound, depth: int, n_xy: int, keep: int):
    """The ``keep``-th best leaf reached by diving from each of the ``keep`` best roots,
    always into the best child (every leaf at least as good is what both searches return);
    (threshold, nodes scored)."""
    dive, evaluated = [], 0
    for k in np.argsort(bound)[::-1][:keep]:
        nh, nxo, nyo = h[k:k + 1], dx[k:k + 1], dy[k:k + 1]
        for d in range(depth, 0, -1):
            nh, nxo, nyo = _children(nh, nxo, nyo, d, n_xy)
            sc = score(d - 1, nh, nxo, nyo)
            evaluated += len(nh)
            b = int(np.argmax(sc))
            nh, nxo, nyo, best = nh[b:b + 1], nxo[b:b + 1], nyo[b:b + 1], sc[b]
        dive.append(best)
    return float(np.sort(dive)[::-1][min(keep, len(dive)) - 1]), evaluated


def _breadth_first(score: _Scorer, h, dx, dy, bound, depth: int, n_xy: int, candidates: int,
                   min_separation: float, keep: int):
    """The search before issue 12's stop 22 (the baseline in ``bench/slam_bench.py``): dives
    from the ``keep`` best roots give a threshold (their ``keep``-th best leaf), then depth by
    depth every node whose bound reaches it is split; the picks are among the leaves that
    reach it. Returns (leaves, picks, nodes scored)."""
    threshold, evaluated = _dive_threshold(score, h, dx, dy, bound, depth, n_xy,
                                           max(keep, candidates))
    evaluated += len(h)
    live = bound >= threshold
    h, dx, dy = h[live], dx[live], dy[live]
    for d in range(depth, 0, -1):
        h, dx, dy = _children(h, dx, dy, d, n_xy)
        sc = score(d - 1, h, dx, dy)
        evaluated += len(h)
        live = sc >= threshold
        h, dx, dy, sc = h[live], dx[live], dy[live], sc[live]
    leaves = _Leaves(candidates, min_separation, n_xy, depth, 1)
    order = np.argsort(sc, kind="stable")[::-1]
    leaves.add(h[order], dx[order], dy[order], sc[order])
    nodes = zip(leaves.h.tolist(), leaves.y.tolist(), leaves.x.tolist(), strict=True)
    picks = np.array([i for i, _ in pick_separated(nodes, candidates, min_separation)],
                     dtype=np.int64)
    return leaves, picks, evaluated


def branch_and_bound_search(level: GridLevel, pooled: np.ndarray, pose_world: np.ndarray,
                            points_base: np.ndarray, window_xy: float, window_theta: float,
                            candidates: int = 4, max_points: int = 200, depth: int = 3,
                            keep: int = 16, min_separation: float = 2.0,
                            best_first: bool = True, max_nodes: int = 0,
                            batch: int = 1024, prior: SearchPrior | None = None
                            ) -> SearchResult:
    """The best poses of the window around ``pose_world`` on ``level`` (module docstring).

    The arguments up to ``max_points`` and ``min_separation`` are ``correlative_search``'s
    (the same window, points and score); in addition:

    depth : D, the coarsest max grid (root nodes span 2^D × 2^D cells).
    best_first : the best-first search (the exhaustive search's picks); False: the
        breadth-first search with the dives' threshold that it replaced (``keep``: that
        threshold is the ``keep``-th best leaf of the dives).
    max_nodes : best first only: stop after scoring this many nodes (0: no limit); the result
        then says ``complete=False`` and holds the best picks found.
    batch : best first only: open nodes split per round (numpy's batch size).
    prior : the motion prior subtracted from the score of every pose, and its least value
        over a node's box from the node's bound (``correlative.SearchPrior``; None: the scan
        alone). The picks are then the best separated poses by score − penalty, exactly.
    """
    pose_world = np.asarray(pose_world, dtype=float)
    # lookups at offsets −n_xy … n_xy + 2^D − 1: a node's block reaches 2^D − 1 beyond it
    win = window_lookups(level, pooled, pose_world, points_base, window_xy, window_theta,
                         max_points, 1 << depth)
    if win is None:
        return SearchResult(pose_world[None].copy(), np.zeros(1), 0)
    headings, res, n_xy, sub, base = win
    score = _Scorer(max_grids(sub, depth), base, sub.shape[1], prior,
                    headings - pose_world[2], res)
    # root nodes: every heading × offsets −n_xy, −n_xy + 2^D, … ≤ n_xy
    offs = np.arange(-n_xy, n_xy + 1, 1 << depth)
    H, X, Y = np.meshgrid(np.arange(len(headings)), offs, offs, indexing="ij")
    h, dx, dy = H.ravel(), X.ravel(), Y.ravel()
    bound = score(depth, h, dx, dy)
    complete = True
    if best_first:
        floor, dived = _dive_threshold(score, h, dx, dy, bound, depth, n_xy,
                                       max(keep, candidates))
        leaves, picks, evaluated, complete = _best_first(
            score, h, dx, dy, bound, depth, n_xy, candidates, min_separation, floor,
            max_nodes, batch, len(headings), dived)
    else:
        leaves, picks, evaluated = _breadth_first(score, h, dx, dy, bound, depth, n_xy,
                                                  candidates, min_separation, keep)
    poses = np.column_stack((pose_world[0] + leaves.x[picks] * res,
                             pose_world[1] + leaves.y[picks] * res, headings[leaves.h[picks]]))
    return SearchResult(poses, leaves.s[picks].astype(float), int(evaluated), complete)
