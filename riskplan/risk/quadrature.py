"""Edge quadrature of the published approach (21-node Gauss-Legendre), compiled with numba.

After whitening, Green's theorem turns the standard-normal mass of a CCW polygon into a sum of
line integrals over its edges,

    P = - sum_edges int_{x_1}^{x_2} phi(x) (Phi(y(x)) - 1/2) dx,

(the ``- 1/2`` integrates to zero over a closed curve and only improves conditioning), and each
edge integral is taken with a fixed Gauss-Legendre rule along the edge. This is fast but not
exact: when the whitened edges are long (small standard deviations) the fixed nodes
under-sample the Gaussian and the result can be far off, even outside [0, 1].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

GL_NODES = 21
_s, _w = np.polynomial.legendre.leggauss(GL_NODES)
_S21 = (0.5 * (1.0 + _s)).copy()
_W21 = (0.5 * _w).copy()
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
_INV_SQRT2 = 1.0 / math.sqrt(2.0)


@nb.njit(cache=True, fastmath=False)
def gl_polygon_mass(zx: np.ndarray, zy: np.ndarray, n: int) -> float:
    """Gauss-Legendre (21 nodes per edge) mass of the CCW polygon ``(zx[:n], zy[:n])``, unclipped."""
    p = 0.0
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        x1 = zx[k]
        y1 = zy[k]
        dx = zx[k1] - x1
        dy = zy[k1] - y1
        if dx == 0.0:
            continue
        acc = 0.0
        for i in range(GL_NODES):
            x = x1 + _S21[i] * dx
            y = y1 + _S21[i] * dy
            acc += _W21[i] * math.exp(-0.5 * x * x) * math.erf(y * _INV_SQRT2)
        p -= 0.5 * _INV_SQRT_2PI * dx * acc
    return p
