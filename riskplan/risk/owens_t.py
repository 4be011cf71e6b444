"""Owen's T function and the per-edge terms of the triangle-fan formula, compiled with numba.

Owen's T function is

    T(h, a) = 1/(2 pi) * int_0^a exp(-h^2 (1 + x^2) / 2) / (1 + x^2) dx.

Method (own derivation, no external code):

* ``0 <= a <= 1``: Gauss-Legendre quadrature on ``[0, a]``. The integrand is analytic except
  for poles at ``x = +-i``; on a Bernstein ellipse of ``[0, 1]`` that stays in ``Re(1 + x^2) > 0``
  the exponential factor has modulus ``<= 1`` for *every* ``h``, so the quadrature error is
  bounded uniformly in ``h`` (ellipse parameter ~3.5: below 1e-17 with 16 nodes). For
  ``h < 2`` the pole is removed first, ``2 pi T = atan(a) - int_0^a (1 - e^{-h^2 (1+x^2)/2}) /
  (1 + x^2) dx`` (an entire integrand), which converges much faster. The node count (4 to 16)
  is taken per (h, a) cell from a table: the smallest count with absolute error <= 1e-16 and
  relative error <= 1e-9 against ``scipy.special.owens_t`` on a grid of the cell. With nodes
  ``x_i = a s_i`` the integrand factors into ``exp(-h^2/2) exp(-(h a)^2 s_i^2/2) / (1 + a^2 s_i^2)``,
  so the two ends of an edge that share ``h a`` share their exponentials
  (:func:`owens_t_core_pair`).
  Measured (tests/risk/test_owens_t.py, dense grid incl. large h, a near 1, a > 1 up to 1e8 and
  inf): absolute error <= 2e-16, relative error <= 1e-9 wherever T > 1e-12.
* ``h >= 9.5``: ``0 <= T(h, a) <= exp(-h^2/2) / 8 < 3e-21``; returns 0.
* ``a > 1``: the identity ``T(h, a) = Q(h)/2 + Q(ah)/2 - Q(h) Q(ah) - T(ah, 1/a)`` with
  ``Q = 1 - Phi`` (upper normal tail, from ``erfc``, so small tails keep relative accuracy).
* ``a < 0`` or ``h < 0``: ``T`` is odd in ``a`` and even in ``h``.

The edge terms of the collision-probability kernels (:func:`edge_term`) compute each
``exp(-x^2/2)`` an edge needs once and share it between the Owen's T rules and the normal tails,
``Q(x) = exp(-x^2/2) R(x)`` with ``R`` a short polynomial (:mod:`riskplan.risk.mills`; more accurate
than ``erfc`` in the tail); ``fast`` selects the :data:`NODES_FAST` node counts (default error
budget) or :data:`NODES_PRECISE`. On the planning batch this took 16 % less time than the same
rules with ``erfc`` and numba's exp (BENCHMARKS.md). The public :func:`owens_t` keeps the ``erfc``
tails. Every exp is :func:`riskplan.risk.vexp.vexp` (arithmetic, 2 ulps): inlined, it lets the
Gauss-Legendre node loops (compiled with reassociation) vectorise, 1.1x the C library's exp on
the wide-uncertainty batch (BENCHMARKS.md, session 21).

All functions here are scalar ``@njit`` functions meant to be inlined into the fused kernels of
:mod:`riskplan.risk.exact`; :func:`owens_t` is a small vectorised wrapper used by the tests.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .mills import q_tail_e
from .vexp import vexp

__all__ = ["owens_t", "H_CUT"]

#: Beyond this distance (whitened units) Owen's T terms are below 3e-21 and are returned as 0.
H_CUT = 9.5
#: Edges whose squared whitened distance from the origin exceeds this contribute < 1e-18; skipped.
D2_CUT = 82.0
_TWO_PI = 2.0 * math.pi
_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_H_SPLIT = 2.0  # below: the split form (atan minus an entire integrand), above: direct


def _gl_table(nmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row ``n``: Gauss-Legendre nodes, squared nodes and weights of the n-point rule on [0, 1]."""
    x1 = np.zeros((nmax + 1, nmax))
    x2 = np.zeros((nmax + 1, nmax))
    w = np.zeros((nmax + 1, nmax))
    for n in range(1, nmax + 1):
        s, ws = np.polynomial.legendre.leggauss(n)
        x = 0.5 * (1.0 + s)
        x1[n, :n] = x
        x2[n, :n] = x * x
        w[n, :n] = 0.5 * ws
    return x1, x2, w


_GL_X1, _GL_X2, _GL_W = _gl_table(20)
# Node-count tables, one row per h bin, one column per a bin ([0, 1/8), ..., [7/8, 1]). Rows 0-3:
# split form, h in [0, .5), [.5, 1), [1, 1.5), [1.5, 2); rows 4-11: direct form, h in [2, 2.75),
# [2.75, 3.5), [3.5, 4.25), [4.25, 5), [5, 6), [6, 7), [7, 8), [8, 9.5). Each entry is the smallest
# n that meets the table's criterion on a 60 x 30 grid of the cell (tools/owens_t_tables.py).
#: Public :func:`owens_t`: absolute error <= 1e-16 and relative error <= 1e-9 against
#: scipy.special.owens_t (re-checked on a denser grid in tests/risk/test_owens_t.py).
NODES_PRECISE = np.array([[4, 4, 5, 5, 5, 5, 6, 6], [4, 5, 5, 6, 6, 7, 7, 7],
                          [5, 5, 6, 7, 7, 8, 8, 9], [5, 6, 6, 7, 8, 8, 9, 9],
                          [5, 6, 8, 9, 10, 10, 11, 12], [5, 6, 8, 9, 10, 10, 11, 12],
                          [5, 6, 8, 8, 10, 10, 11, 12], [5, 6, 7, 8, 9, 10, 11, 12],
                          [5, 6, 7, 9, 9, 11, 12, 12], [5, 7, 8, 9, 11, 12, 12, 14],
                          [5, 7, 9, 10, 11, 12, 14, 15], [5, 7, 9, 11, 12, 14, 15, 16]], dtype=np.int64)
#: Collision-probability kernels at the default error budget: absolute error <= 1e-14 per
#: evaluation (a pair sums at most 16 of them; budget 1e-12), no relative criterion.
NODES_FAST = np.array([[4, 4, 4, 4, 4, 5, 5, 5], [4, 4, 5, 5, 5, 6, 6, 6],
                       [4, 5, 5, 6, 6, 7, 7, 8], [4, 5, 6, 6, 7, 7, 8, 8],
                       [5, 5, 7, 8, 8, 9, 10, 11], [5, 5, 7, 8, 8, 9, 10, 11],
                       [4, 5, 7, 7, 8, 9, 9, 11], [4, 5, 6, 7, 8, 9, 9, 10],
                       [4, 5, 6, 6, 8, 8, 9, 10], [4, 4, 5, 5, 6, 7, 8, 8],
                       [4, 4, 4, 4, 4, 4, 5, 5], [4, 4, 4, 4, 4, 4, 4, 4]], dtype=np.int64)


@nb.njit(cache=True, fastmath=False, inline="always")
def q_tail(x: float) -> float:
    """Upper standard-normal tail Q(x) = 1 - Phi(x) (0 for x > 9.6, where Q < 4e-22)."""
    if x > 9.6:
        return 0.0
    return 0.5 * math.erfc(x * _INV_SQRT2)


@nb.njit(cache=True, fastmath=False, inline="always")
def _n_nodes(h: float, a: float, fast: bool) -> int:
    """Gauss-Legendre node count for T(h, a), 0 <= a <= 1, h < H_CUT, from :data:`NODES_FAST`
    or :data:`NODES_PRECISE` (a flag, not the table: arrays passed down the call chain cost
    numba a struct per call; the global tables are compile-time constants)."""
    ab = int(a * 8.0)
    if ab > 7:
        ab = 7
    if h < _H_SPLIT:
        row = int(h * 2.0)
        if fast:
            return NODES_FAST[row, ab]
        return NODES_PRECISE[row, ab]
    if h < 5.0:
        hb = int((h - 2.0) / 0.75)
        if hb > 3:
            hb = 3
    else:
        hb = 4 + int(h - 5.0)
        if hb > 7:
            hb = 7
    row = 4 + hb
    if fast:
        return NODES_FAST[row, ab]
    return NODES_PRECISE[row, ab]


@nb.njit(cache=True, fastmath=False, inline="always")
def _finish(p: float, a: float, s0: float, s1: float, e: float) -> float:
    """T(p, a) from the rule sums ``s0 = sum w/y``, ``s1 = sum w g/y`` (y = 1 + a^2 x^2) and
    ``e = exp(-p^2/2)``."""
    if p < _H_SPLIT:
        # split form: [atan(a) - a sum w (1 - e g)/y] / (2 pi) -- the integrand is entire
        return (math.atan(a) - a * s0 + a * e * s1) / _TWO_PI
    return a * e * s1 / _TWO_PI


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def owens_t_core(h: float, a: float, fast: bool, eh: float) -> float:
    """Owen's T for ``h >= 0`` and ``0 <= a <= 1`` (Gauss-Legendre, see module docstring), given
    ``eh = exp(-h^2/2)``.

    With nodes ``x_i = a s_i`` the integrand factors as ``exp(-h^2/2) g_i / y_i``,
    ``g_i = exp(-(h a)^2 s_i^2 / 2)``, ``y_i = 1 + a^2 s_i^2``.
    """
    if h >= H_CUT or a <= 0.0:
        return 0.0
    n = _n_nodes(h, a, fast)
    aa = a * a
    c = 0.5 * (h * a) * (h * a)
    s0 = 0.0
    s1 = 0.0
    for i in range(n):
        x2 = _GL_X2[n, i]
        r = _GL_W[n, i] / (1.0 + aa * x2)
        s0 += r
        s1 += r * vexp(-c * x2)
    return _finish(h, a, s0, s1, eh)


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def owens_t_core_pair(q: float, p1: float, p2: float, fast: bool, e1: float, e2: float) -> tuple[float, float]:
    """``(T(p1, q/p1), T(p2, q/p2))`` for ``p1, p2 >= q >= 0``, given ``e1, e2 = exp(-p1^2/2),
    exp(-p2^2/2)``, sharing the factors ``g_i = exp(-q^2 s_i^2 / 2)`` (same ``q = p a`` at both
    ends); the larger node count is used.
    """
    if q <= 0.0:
        return 0.0, 0.0
    on1 = p1 < H_CUT
    on2 = p2 < H_CUT
    if not (on1 or on2):
        return 0.0, 0.0
    a1 = q / p1
    a2 = q / p2
    n = 0
    if on1:
        n = _n_nodes(p1, a1, fast)
    if on2:
        n2 = _n_nodes(p2, a2, fast)
        if n2 > n:
            n = n2
    c = 0.5 * q * q
    aa1 = a1 * a1
    aa2 = a2 * a2
    s01 = 0.0
    s11 = 0.0
    s02 = 0.0
    s12 = 0.0
    for i in range(n):
        x2 = _GL_X2[n, i]
        w = _GL_W[n, i]
        g = vexp(-c * x2)
        y1 = 1.0 + aa1 * x2
        y2 = 1.0 + aa2 * x2
        wi = w / (y1 * y2)              # one division for both ends
        r1 = wi * y2
        r2 = wi * y1
        s01 += r1
        s11 += r1 * g
        s02 += r2
        s12 += r2 * g
    t1 = _finish(p1, a1, s01, s11, e1) if on1 else 0.0
    t2 = _finish(p2, a2, s02, s12, e2) if on2 else 0.0
    return t1, t2


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def owens_t_core_diff(h: float, a1: float, a2: float, fast: bool, eh: float) -> float:
    """``T(h, a2) - T(h, a1)`` for ``0 <= a1 <= a2 <= 1`` as one quadrature over ``[a1, a2]``,
    given ``eh = exp(-h^2/2)``.

    Uses the node count of ``T(h, a2)``: the Bernstein-ellipse error bound of a sub-interval is
    never larger than that of ``[0, a2]`` (same singularities, nested ellipses).
    """
    if h >= H_CUT or a2 <= a1:
        return 0.0
    n = _n_nodes(h, a2, fast)
    lam = 0.5 * h * h
    ln = a2 - a1
    s0 = 0.0
    s1 = 0.0
    for i in range(n):
        x = a1 + ln * _GL_X1[n, i]
        xx = x * x
        r = _GL_W[n, i] / (1.0 + xx)
        s0 += r
        s1 += r * vexp(-lam * xx)
    if h < _H_SPLIT:
        # atan(a2) - atan(a1) = atan((a2 - a1) / (1 + a1 a2)) for a1, a2 >= 0
        return (math.atan(ln / (1.0 + a1 * a2)) - ln * s0 + ln * eh * s1) / _TWO_PI
    return ln * eh * s1 / _TWO_PI


@nb.njit(cache=True, fastmath=False)
def owens_t_scalar(h: float, a: float) -> float:
    """Owen's T for any real ``h`` and ``a`` (``a = +-inf`` allowed)."""
    h = abs(h)
    sign = 1.0
    if a < 0.0:
        a = -a
        sign = -1.0
    if a <= 1.0:
        return sign * owens_t_core(h, a, False, math.exp(-0.5 * h * h))
    if math.isinf(a):
        return sign * 0.5 * q_tail(h)
    ah = a * h
    qh = q_tail(h)
    qah = q_tail(ah)
    return sign * (0.5 * qh + 0.5 * qah - qh * qah - owens_t_core(ah, 1.0 / a, False, math.exp(-0.5 * ah * ah)))


# --- the edge terms of the collision-probability kernels ---------------------------------------
# Every exp(-x^2/2) an edge needs is computed once and shared between the Owen's T rules (their
# factor exp(-p^2/2)) and the normal tails Q(x) = exp(-x^2/2) R(x) (:func:`riskplan.risk.mills.q_tail_e`,
# a short polynomial, more accurate than erfc in the tail); exp is :func:`riskplan.risk.vexp.vexp`.
# ``fast`` only selects the node-count table.


@nb.njit(cache=True, fastmath=False)
def edge_f(h: float, t: float, fast: bool, eh: float, et: float) -> float:
    """``T(h, t / h)`` for ``h >= 0``, ``t >= 0`` (limit ``1/4`` for ``h -> 0``, ``t > 0``), given
    ``eh, et = exp(-h^2/2), exp(-t^2/2)`` (``et`` is only read when ``t > h``)."""
    if t <= h:
        if t <= 0.0:
            return 0.0
        return owens_t_core(h, t / h, fast, eh)
    qh = q_tail_e(h, eh)
    qt = q_tail_e(t, et)
    return 0.5 * qh + 0.5 * qt - qh * qt - owens_t_core(t, h / t, fast, et)


@nb.njit(cache=True, fastmath=False)
def _edge_same_sign(h: float, t1: float, t2: float, fast: bool, eh: float) -> float:
    """``T(h, t2/h) - T(h, t1/h)`` for ``0 <= t1 <= t2``, ``eh = exp(-h^2/2)``; cancellation-free
    when ``t1 > h``."""
    if t2 <= h:
        return owens_t_core_diff(h, t1 / h, t2 / h, fast, eh)
    e2 = vexp(-0.5 * t2 * t2)
    if t1 > h:
        # both ends use the a > 1 identity; the Q(h)/2 terms cancel analytically
        e1 = vexp(-0.5 * t1 * t1)
        q1 = q_tail_e(t1, e1)
        q2 = q_tail_e(t2, e2)
        c1, c2 = owens_t_core_pair(h, t1, t2, fast, e1, e2)
        return (0.5 - q_tail_e(h, eh)) * (q2 - q1) - c2 + c1
    f1 = owens_t_core(h, t1 / h, fast, eh) if t1 > 0.0 else 0.0
    return edge_f(h, t2, fast, eh, e2) - f1


@nb.njit(cache=True, fastmath=False)
def edge_term(h: float, ta: float, tb: float, fast: bool, d2_cut: float) -> float:
    """Owen's T part of an edge: ``D = T(h, tb/h) - T(h, ta/h)`` for ``h >= 0``, ``ta <= tb``.

    The standard-normal mass of the triangle (origin, a, b), with ``h`` the distance of the edge
    line from the origin and ``ta, tb`` the coordinates of the end points along the edge
    direction, is ``[atan2(tb, h) - atan2(ta, h)] / (2 pi) - D``.

    Since ``D = 1/(2 pi) int_ta^tb h exp(-(h^2 + t^2)/2) / (h^2 + t^2) dt <= exp(-d^2/2) / 2`` with
    ``d`` the distance from the origin to the edge segment, edges with ``d^2 >= 82`` (``D < 1e-18``)
    are returned as 0 without evaluation; ``d2_cut`` generalises the 82 (:data:`D2_CUT`, the
    precise setting) to the kernels' error budget. ``fast`` selects the node-count table of the
    Owen's T rules (:data:`NODES_FAST`, else :data:`NODES_PRECISE`).
    """
    tmin = ta if ta > 0.0 else (-tb if tb < 0.0 else 0.0)
    if h * h + tmin * tmin >= d2_cut:
        return 0.0
    eh = vexp(-0.5 * h * h)
    if ta >= 0.0:
        return _edge_same_sign(h, ta, tb, fast, eh)
    if tb <= 0.0:
        return _edge_same_sign(h, -tb, -ta, fast, eh)
    # exp(-t^2/2) only for ends beyond the foot point (t > h): the others do not use it
    eb = vexp(-0.5 * tb * tb) if tb > h else 0.0
    ea = vexp(-0.5 * ta * ta) if -ta > h else 0.0
    if tb > h and -ta > h:
        qh = q_tail_e(h, eh)
        qa = q_tail_e(-ta, ea)
        qb = q_tail_e(tb, eb)
        ca, cb = owens_t_core_pair(h, -ta, tb, fast, ea, eb)
        return qh + 0.5 * (qa + qb) - qh * (qa + qb) - ca - cb
    return edge_f(h, tb, fast, eh, eb) + edge_f(h, -ta, fast, eh, ea)


@nb.njit(cache=True, fastmath=False)
def _owens_t_loop(h: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
    for i in range(h.size):
        out[i] = owens_t_scalar(h[i], a[i])


def owens_t(h: np.ndarray | float, a: np.ndarray | float) -> np.ndarray:
    """Owen's T function, vectorised (the numba implementation used by the kernels).

    Parameters
    ----------
    h, a : array_like, broadcastable, any real values (``a = +-inf`` allowed)

    Returns
    -------
    ndarray of the broadcast shape, float64. Absolute error <= 2e-16 (measured against
    scipy.special.owens_t on a dense grid); relative error <= 1e-9 where ``T > 1e-12`` and
    <= 1e-8 where ``T > 1e-15`` (values below ~1e-20 may be returned as 0).
    """
    hb, ab = np.broadcast_arrays(np.asarray(h, dtype=np.float64), np.asarray(a, dtype=np.float64))
    hf = np.ascontiguousarray(hb).ravel()
    af = np.ascontiguousarray(ab).ravel()
    out = np.empty(hf.size)
    _owens_t_loop(hf, af, out)
    return out.reshape(hb.shape)
