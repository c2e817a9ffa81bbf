"""Bilinear interpolation of occupancy and its gradient (Kohlbrecher et al. 2011, eqs. 4–6).

One job, pure numpy, no state. For a point ``P_m = (x, y)`` in continuous cell coordinates with
the four surrounding integer points ``P00 = (x0, y0)``, ``P10``, ``P01``, ``P11`` and fractions
``fx = x − x0``, ``fy = y − y0``:

.. math::

    M(P_m) = (1-f_y)\\,[(1-f_x) M_{00} + f_x M_{10}] + f_y\\,[(1-f_x) M_{01} + f_x M_{11}]

    \\partial M/\\partial x = (1-f_y)(M_{10}-M_{00}) + f_y (M_{11}-M_{01})

    \\partial M/\\partial y = (1-f_x)(M_{01}-M_{00}) + f_x (M_{11}-M_{10})

which is the exact derivative of the bilinear patch (hector's ``interpMapValueWithDerivatives``
weights the differences with the other axis' fraction swapped; we use the exact form). Points
whose 2×2 neighbourhood is not inside the grid read ``M = 0`` with zero gradient, as in hector.
Gradients are per cell; divide by the cell size for per metre.
"""

from __future__ import annotations

import numpy as np


def interpolate(grid: np.ndarray, x: np.ndarray, y: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value and gradient of ``grid`` (indexed ``[iy, ix]``) at cell coordinates ``x``, ``y``.

    Parameters
    ----------
    grid : shape (ny, nx), e.g. occupancy probabilities in [0, 1].
    x, y : shape (N,), continuous cell coordinates.

    Returns
    -------
    (M, dM/dx, dM/dy), each shape (N,); derivatives in 1/cell.
    """
    ny, nx = grid.shape
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x0f = np.floor(x)
    y0f = np.floor(y)
    fx = x - x0f
    fy = y - y0f
    x0 = x0f.astype(np.int64)
    y0 = y0f.astype(np.int64)
    # negative indices wrap to huge unsigned values: one comparison per axis tests both bounds
    valid = (x0.view(np.uint64) < nx - 1) & (y0.view(np.uint64) < ny - 1)
    i00 = y0 * nx + x0
    i00[~valid] = 0
    flat = grid.reshape(-1)
    m00 = flat.take(i00)
    m10 = flat.take(i00 + 1)
    m01 = flat.take(i00 + nx)
    m11 = flat.take(i00 + (nx + 1))
    a = m10 - m00
    b = m11 - m01
    low = m00 + fx * a
    value = low + fy * (m01 + fx * b - low)
    dx = a + fy * (b - a)
    dy = (m01 - m00) + fx * (b - a)
    value[~valid] = 0.0
    dx[~valid] = 0.0
    dy[~valid] = 0.0
    return value, dx, dy
