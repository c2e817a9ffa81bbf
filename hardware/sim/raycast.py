"""Vectorised ray casting against a :class:`~controller.world.geometry.Snapshot` (map frame, m).

Two fast paths and one reference:

* :func:`cast_rays` — any rays (R origins and directions), dense over rays × edges: fine
  for the ~19 link range sensors.
* :func:`cast_fan` — a laser fan from one origin. Dense 1081 × M is ~3 ms in numpy, so each
  edge (and circle) is instead mapped to the contiguous range of beam indices its angular
  span covers; only those (beam, edge) pairs are intersected, and ``np.minimum.at`` keeps
  the nearest per beam. Cost ∝ the number of pairs (a few thousand), not K × M.
* :func:`cast_rays_loop` — a plain per-ray Python loop, the baseline for ``bench/``.

Only obstacles with ``height ≥`` the ray height are seen. A ray whose origin lies inside a
circle reads 0. Misses (and hits beyond ``max_range``) are inf.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.world.geometry import Snapshot

TWO_PI = 2.0 * np.pi


class Hits(NamedTuple):
    """What each ray hit: range (R,) (m, inf = nothing), obstacle index (R,) (−1 = nothing)
    and the cosine of the incidence angle (R,) (1 = head-on, 0 = grazing; NaN = nothing)."""

    range: np.ndarray
    obstacle: np.ndarray
    cos_incidence: np.ndarray


def cast_rays(snap: Snapshot, origins: np.ndarray, dirs: np.ndarray, height: float,
              max_range: float = np.inf, hidden: np.ndarray | None = None,
              detail: bool = False):
    """Distance (R,) (m) along unit ``dirs`` (R, 2) from ``origins`` (R, 2) to the first
    visible obstacle, inf if none within ``max_range``; obstacles ``hidden`` (O,) bool are
    left out. With ``detail`` a :class:`Hits` (the obstacle index and the incidence too)."""
    o = np.asarray(origins, dtype=float).reshape(-1, 2)
    d = np.asarray(dirs, dtype=float).reshape(-1, 2)
    best = np.full(len(o), np.inf)
    obs = np.full(len(o), -1)
    cosi = np.full(len(o), np.nan)
    seen_e, seen_c = snap.visible(height, hidden)
    a, b = snap.edge_a[seen_e], snap.edge_b[seen_e]
    if len(a):
        e = b - a
        w = a[None] - o[:, None]  # (R, M, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
            s = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
        ok = (t >= 0) & (s >= 0) & (s <= 1)
        t = np.where(ok, t, np.inf)
        k = t.argmin(axis=1)
        best = t[np.arange(len(o)), k]
        if detail:
            hit = np.isfinite(best)
            obs = np.where(hit, snap.edge_obs[seen_e][k], -1)
            cosi = np.where(hit, np.abs(den[np.arange(len(o)), k]) / np.linalg.norm(e[k], axis=1),
                            np.nan)
    c, r = snap.circ_c[seen_c], snap.circ_r[seen_c]
    if len(c):
        f = o[:, None] - c[None]  # (R, C, 2)
        bq = np.sum(f * d[:, None], axis=-1)
        cq = np.sum(f * f, axis=-1) - r**2
        disc = bq * bq - cq
        with np.errstate(invalid="ignore"):
            t = -bq - np.sqrt(disc)
        t = np.where(cq <= 0, 0.0, np.where((disc >= 0) & (t >= 0), t, np.inf))
        k = t.argmin(axis=1)
        tc = t[np.arange(len(o)), k]
        closer = tc < best
        best = np.where(closer, tc, best)
        if detail:
            p = o + tc[:, None] * d - c[k]
            with np.errstate(invalid="ignore", divide="ignore"):
                cc = np.abs(np.sum(p * d, axis=1)) / r[k]
            obs = np.where(closer, snap.circ_obs[seen_c][k], obs)
            cosi = np.where(closer, np.where(cq[np.arange(len(o)), k] <= 0, 1.0, cc), cosi)
    far = best > max_range
    best = np.where(far, np.inf, best)
    if not detail:
        return best
    return Hits(best, np.where(far, -1, obs), np.where(far, np.nan, cosi))


def cast_fan(snap: Snapshot, origin: np.ndarray, angle0: float, increment: float, count: int,
             height: float, max_range: float = np.inf, hidden: np.ndarray | None = None,
             detail: bool = False):
    """Distances (K,) (m) of a fan of ``count`` beams from ``origin`` (2,): beam k points at
    map angle ``angle0 + k * increment`` (rad, increment > 0, span ≤ 2π). ``hidden`` and
    ``detail`` as in :func:`cast_rays`."""
    o = np.asarray(origin, dtype=float)
    k = np.arange(count)
    ang = angle0 + increment * k
    cos_k, sin_k = np.cos(ang), np.sin(ang)
    best = np.full(count, np.inf)
    obs = np.full(count, -1)
    cosi = np.full(count, np.nan)
    seen_e, seen_c = snap.visible(height, hidden)
    wa, wb = snap.edge_a[seen_e] - o, snap.edge_b[seen_e] - o
    if len(wa):
        pha = np.arctan2(wa[:, 1], wa[:, 0])
        delta = np.arctan2(wb[:, 1], wb[:, 0]) - pha
        delta = (delta + np.pi) % TWO_PI - np.pi  # the span not containing the origin
        lo = (pha - angle0) % TWO_PI + np.minimum(delta, 0.0)
        beam, idx = _beam_pairs(lo, lo + np.abs(delta), increment, count)
        e = (wb - wa)[idx]
        w = wa[idx]
        dx, dy = cos_k[beam], sin_k[beam]
        den = dx * e[:, 1] - dy * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
        t = np.where(np.isfinite(t) & (t >= 0), t, np.inf)
        np.minimum.at(best, beam, t)
        if detail:
            win = np.isfinite(t) & (t == best[beam])
            obs[beam[win]] = snap.edge_obs[seen_e][idx[win]]
            cosi[beam[win]] = np.abs(den[win]) / np.linalg.norm(e[win], axis=1)
    c, r = snap.circ_c[seen_c] - o, snap.circ_r[seen_c]
    if len(c):
        dist = np.linalg.norm(c, axis=1)
        if np.any(dist <= r):  # the laser is inside a circle
            z = np.zeros(count)
            inside = snap.circ_obs[seen_c][np.argmax(dist <= r)]
            return Hits(z, np.full(count, inside), np.ones(count)) if detail else z
        half = np.arcsin(r / dist)
        lo = (np.arctan2(c[:, 1], c[:, 0]) - half - angle0) % TWO_PI
        beam, idx = _beam_pairs(lo, lo + 2 * half, increment, count)
        bq = -(cos_k[beam] * c[idx, 0] + sin_k[beam] * c[idx, 1])
        disc = bq * bq - (dist[idx] ** 2 - r[idx] ** 2)
        t = np.where(disc >= 0, -bq - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        before = best.copy()
        np.minimum.at(best, beam, t)
        if detail:
            win = np.isfinite(t) & (t == best[beam]) & (t < before[beam])
            obs[beam[win]] = snap.circ_obs[seen_c][idx[win]]
            cosi[beam[win]] = np.sqrt(np.maximum(disc[win], 0.0)) / r[idx[win]]
    far = best > max_range
    best = np.where(far, np.inf, best)
    if not detail:
        return best
    return Hits(best, np.where(far, -1, obs), np.where(far, np.nan, cosi))


def _beam_pairs(lo: np.ndarray, hi: np.ndarray, inc: float,
                count: int) -> tuple[np.ndarray, np.ndarray]:
    """(beam, item) index pairs for items spanning relative angles [lo, hi] (rad, lo in
    [−π, 2π)), also trying the interval shifted by ±2π so that wrap-around is covered."""
    shift = np.where(lo < 0, TWO_PI, np.where(hi > TWO_PI, -TWO_PI, np.nan))
    lo2 = np.concatenate([lo, lo + shift])
    hi2 = np.concatenate([hi, hi + shift])
    item = np.concatenate([np.arange(len(lo)), np.arange(len(lo))])
    good = np.isfinite(lo2)
    lo2, hi2, item = lo2[good], hi2[good], item[good]
    k0 = np.clip(np.ceil(lo2 / inc - 1e-9), 0, count).astype(int)
    k1 = np.clip(np.floor(hi2 / inc + 1e-9), -1, count - 1).astype(int)
    n = np.maximum(k1 - k0 + 1, 0)
    total = int(n.sum())
    item = np.repeat(item, n)
    starts = np.repeat(np.cumsum(n) - n, n)
    beam = np.repeat(k0, n) + (np.arange(total) - starts)
    return beam, item


def cast_rays_loop(snap: Snapshot, origins: np.ndarray, dirs: np.ndarray, height: float,
                   max_range: float = np.inf) -> np.ndarray:
    """Reference: the same result as :func:`cast_rays`, one ray and one obstacle at a time
    in plain Python (the ``bench/`` baseline)."""
    out = []
    edges = [(tuple(a), tuple(b)) for a, b, o in zip(snap.edge_a, snap.edge_b, snap.edge_obs,
                                                     strict=True) if snap.heights[o] >= height]
    circles = [(tuple(c), r) for c, r, o in zip(snap.circ_c, snap.circ_r, snap.circ_obs,
                                                strict=True) if snap.heights[o] >= height]
    for (ox, oy), (dx, dy) in zip(np.asarray(origins).tolist(), np.asarray(dirs).tolist(),
                                  strict=True):
        best = math.inf
        for (ax, ay), (bx, by) in edges:
            ex, ey = bx - ax, by - ay
            den = dx * ey - dy * ex
            if den == 0:
                continue
            wx, wy = ax - ox, ay - oy
            t = (wx * ey - wy * ex) / den
            s = (wx * dy - wy * dx) / den
            if t >= 0 and 0 <= s <= 1:
                best = min(best, t)
        for (cx, cy), r in circles:
            fx, fy = ox - cx, oy - cy
            bq = fx * dx + fy * dy
            cq = fx * fx + fy * fy - r * r
            disc = bq * bq - cq
            if cq <= 0:
                best = 0.0
            elif disc >= 0 and -bq - math.sqrt(disc) >= 0:
                best = min(best, -bq - math.sqrt(disc))
        out.append(best if best <= max_range else math.inf)
    return np.array(out)
