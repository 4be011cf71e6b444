"""Polygon mass of many pairs at once: the Owen's T quadratures deferred and evaluated across pairs.

:func:`riskplan.risk.polymass.polygon_mass` evaluates each edge's Owen's T terms where it meets
them: 4 to 16 Gauss-Legendre nodes, a node count per evaluation, a short loop that does not fill
a vector register. Here the same decomposition of every edge term
(:func:`riskplan.risk.owens_t.edge_term`, branch for branch) is split in two:

1. the scalar part (normal tails, the winding number) is added to the pair's output at once, and
   every Owen's T quadrature the edge needs becomes a *job*: the integral
   ``int_lo^hi exp(-lam x^2) / (1 + x^2) dx`` by the ``n``-point rule, with its coefficients.
   The job goes into a bin of jobs with the same node count and form (split for ``p < 2``,
   direct otherwise, as :func:`riskplan.risk.owens_t.owens_t_core`);
2. a bin is evaluated node by node across all its jobs (:func:`_eval_bin`): the inner loop runs
   over jobs, so the compiler vectorises it (``exp`` is the arithmetic
   :func:`riskplan.risk.vexp.vexp`), and each job's value is added to its pair's output.

Node counts, edge cuts and tails are those of the scalar kernel, so the error budget is unchanged;
the results agree with it to rounding (tests/risk/test_batched.py). The bins are emptied at the
end of every block of :data:`BLOCK` pairs (and when one is full). Each job's value goes to a slot
of its pair, and a pair's slots are added in the order the pair queued them
(:func:`finish_block`), so a pair's value depends on its own jobs only: not on which other pairs
share its bins, nor on where a thread's chunk begins (the threaded loop gives the same bits as one
thread, and leaving far obstacles out of a batch changes no value). The jobs' loops are compiled without fast-math (no
contraction), so a job gives the same value in any vector lane, and with numpy's error model:
numba's default checks every division for a zero divisor, and that branch alone keeps the loop
scalar (the divisors here are ``1 + x^2 >= 1``).

The bin state is four arrays (:func:`new_state`, ``cap`` jobs per bin, :data:`CAP` in the
kernels): ``jobs (N_BINS, 6, cap)`` with fields ``lo, len, lam, A, B, C`` (the job's value is
``C + B s0 + A s1`` with ``s0 = sum w / (1 + x^2)``, ``s1 = sum w exp(-lam x^2) / (1 + x^2)``
over the rule's nodes on ``[lo, lo + len]``), ``pair (N_BINS, cap)`` the output index, ``count
(N_BINS,)`` and two scratch rows ``(2, cap)``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .mills import q_tail_e
from .owens_t import _GL_W, _GL_X1, _H_SPLIT, H_CUT, _n_nodes
from .polymass import polygon_mass
from .vexp import vexp

__all__ = ["BLOCK", "N_BINS", "new_state", "defer_polygon_mass", "finish_block"]

#: Pairs per block: the bins are emptied at every multiple of BLOCK of the flat pair index.
#: BLOCK and CAP are compile-time constants of the cached kernels in :mod:`.kernel` (a change here
#: recompiles them: :mod:`.cache_guard`). On the planning batch of bench_risk.py 128 pairs per
#: block were 10 % slower than the pair-by-pair kernel, 512 and 1024 faster: with few pairs per
#: block the bins stay nearly empty.
BLOCK = 512
#: Bins: split form with n nodes at index n, direct form at MAX_NODES + 1 + n.
MAX_NODES = 16
N_BINS = 2 * (MAX_NODES + 1)
#: Jobs per bin before it is evaluated early.
CAP = 256
_INV_TWO_PI = 1.0 / (2.0 * math.pi)
#: The node-count tables' cells have edges on multiples of 1/4 in ``p`` and 1/8 in ``a``.
_ROWS = int(round(4.0 * H_CUT))
assert _ROWS == 4.0 * H_CUT


def _bin_table(fast: bool) -> np.ndarray:
    """Bin of every job ``T(p, a)``, flat over ``(int(4 p), min(int(8 a), 7))``: the node count of
    :func:`riskplan.risk.owens_t._n_nodes` at the cell's centre (the cells refine its table's),
    offset by ``MAX_NODES + 1`` for the direct form (``p >= 2``)."""
    t = np.empty(_ROWS * 8, dtype=np.int64)
    for r in range(_ROWS):
        for c in range(8):
            p = (r + 0.5) / 4.0
            n = int(_n_nodes(p, (c + 0.5) / 8.0, fast))
            t[8 * r + c] = n if p < _H_SPLIT else MAX_NODES + 1 + n
    return t


BINS_FAST = _bin_table(True)
BINS_PRECISE = _bin_table(False)


@nb.njit(cache=True)
def new_state(cap: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Empty bins: ``(jobs (N_BINS, 6, cap), pair (N_BINS, cap), count (N_BINS,), scratch (2, cap))``."""
    return (np.empty((N_BINS, 6, cap)), np.empty((N_BINS, cap), dtype=np.int64),
            np.zeros(N_BINS, dtype=np.int64), np.empty((2, cap)))


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _eval_bin(b: int, jobs: np.ndarray, pair: np.ndarray, count: np.ndarray, scratch: np.ndarray,
              vals: np.ndarray) -> None:
    """Evaluate bin ``b`` (all its jobs, node by node), each job's value into its slot ``vals[pair]``."""
    m = count[b]
    if m == 0:
        return
    split = b <= MAX_NODES
    n = b if split else b - MAX_NODES - 1
    lo = jobs[b, 0]
    ln = jobs[b, 1]
    lam = jobs[b, 2]
    s0 = scratch[0]
    s1 = scratch[1]
    for j in range(m):
        s0[j] = 0.0
        s1[j] = 0.0
    if split:
        for i in range(n):
            s = _GL_X1[n, i]
            w = _GL_W[n, i]
            for j in range(m):
                x = lo[j] + ln[j] * s
                xx = x * x
                r = w / (1.0 + xx)
                s0[j] += r
                s1[j] += r * vexp(-lam[j] * xx)
        for j in range(m):
            vals[pair[b, j]] = jobs[b, 5, j] + jobs[b, 4, j] * s0[j] + jobs[b, 3, j] * s1[j]
    else:
        for i in range(n):
            s = _GL_X1[n, i]
            w = _GL_W[n, i]
            for j in range(m):
                x = lo[j] + ln[j] * s
                xx = x * x
                s1[j] += w / (1.0 + xx) * vexp(-lam[j] * xx)
        for j in range(m):
            vals[pair[b, j]] = jobs[b, 3, j] * s1[j]
    count[b] = 0


@nb.njit(cache=True, fastmath=False)
def flush_all(jobs: np.ndarray, pair: np.ndarray, count: np.ndarray, scratch: np.ndarray,
              vals: np.ndarray) -> None:
    """Evaluate every bin and empty it."""
    for b in range(N_BINS):
        if count[b]:
            _eval_bin(b, jobs, pair, count, scratch, vals)


@nb.njit(cache=True, fastmath=False)
def finish_block(t0: int, t1: int, n_slots: int, njob: np.ndarray, vals: np.ndarray, jobs: np.ndarray,
                 pair: np.ndarray, count: np.ndarray, scratch: np.ndarray, out: np.ndarray) -> None:
    """Evaluate every queued job and add the values of pairs ``t0 <= t < t1`` (one block) to
    ``out[t]``, each pair's in the order it queued them (``njob[t % BLOCK]`` slots from
    ``(t % BLOCK) * n_slots``): a pair's value depends on its own jobs only, not on which other
    pairs share its bins."""
    flush_all(jobs, pair, count, scratch, vals)
    for t in range(t0, t1):
        loc = t % BLOCK
        m = njob[loc]
        if m:
            v = out[t]
            base = loc * n_slots
            for q in range(m):
                v += vals[base + q]
            out[t] = v
            njob[loc] = 0


_NO_JOB = (math.inf, 0.0, 0.0, 0.0, 0.0)


@nb.njit(cache=True, fastmath=False, inline="always")
def _job(p: float, lo: float, hi: float, ep: float, coef: float) -> tuple[float, float, float, float, float]:
    """The job ``coef * [T(p, hi) - T(p, lo)]`` (``0 <= lo <= hi <= 1``, ``ep = exp(-p^2/2)``) as
    ``(p, lo, hi, ep, coef)``; :data:`_NO_JOB` (``p = inf``) when it is 0 (``p >= H_CUT``)."""
    if p >= H_CUT or hi <= lo:
        return _NO_JOB
    return (p, lo, hi, ep, coef)


@nb.njit(cache=True, fastmath=False, inline="always")
def _defer_f(h: float, t: float, eh: float, et: float, c: float):
    """``c * T(h, t / h)`` (:func:`riskplan.risk.owens_t.edge_f`) as ``(scalar part, job)``."""
    if t <= h:
        if t > 0.0:
            return 0.0, _job(h, 0.0, t / h, eh, c)
        return 0.0, _NO_JOB
    qh = q_tail_e(h, eh)
    qt = q_tail_e(t, et)
    return c * (0.5 * qh + 0.5 * qt - qh * qt), _job(t, 0.0, h / t, et, -c)


@nb.njit(cache=True, fastmath=False, inline="always")
def _defer_same_sign(h: float, t1: float, t2: float, eh: float, c: float):
    """``c * [T(h, t2/h) - T(h, t1/h)]`` for ``0 <= t1 <= t2``
    (:func:`riskplan.risk.owens_t._edge_same_sign`) as ``(scalar part, job, job)``."""
    if t2 <= h:
        return 0.0, _job(h, t1 / h, t2 / h, eh, c), _NO_JOB
    e2 = vexp(-0.5 * t2 * t2)
    if t1 > h:
        e1 = vexp(-0.5 * t1 * t1)
        q1 = q_tail_e(t1, e1)
        q2 = q_tail_e(t2, e2)
        return (c * ((0.5 - q_tail_e(h, eh)) * (q2 - q1)), _job(t2, 0.0, h / t2, e2, -c),
                _job(t1, 0.0, h / t1, e1, c))
    j1 = _job(h, 0.0, t1 / h, eh, -c) if t1 > 0.0 else _NO_JOB
    sc, j2 = _defer_f(h, t2, eh, e2, c)
    return sc, j1, j2


@nb.njit(cache=True, fastmath=False, inline="always")
def _defer_edge(h: float, ta: float, tb: float, c: float, d2_cut: float):
    """``c * D`` for the edge term ``D`` of :func:`riskplan.risk.owens_t.edge_term` (same cut and
    branches) as ``(scalar part, job, job)``."""
    tmin = ta if ta > 0.0 else (-tb if tb < 0.0 else 0.0)
    if h * h + tmin * tmin >= d2_cut:
        return 0.0, _NO_JOB, _NO_JOB
    eh = vexp(-0.5 * h * h)
    if ta >= 0.0:
        return _defer_same_sign(h, ta, tb, eh, c)
    if tb <= 0.0:
        return _defer_same_sign(h, -tb, -ta, eh, c)
    eb = vexp(-0.5 * tb * tb) if tb > h else 0.0
    ea = vexp(-0.5 * ta * ta) if -ta > h else 0.0
    if tb > h and -ta > h:
        qh = q_tail_e(h, eh)
        qa = q_tail_e(-ta, ea)
        qb = q_tail_e(tb, eb)
        return (c * (qh + 0.5 * (qa + qb) - qh * (qa + qb)), _job(-ta, 0.0, h / (-ta), ea, -c),
                _job(tb, 0.0, h / tb, eb, -c))
    s1, j1 = _defer_f(h, tb, eh, eb, c)
    s2, j2 = _defer_f(h, -ta, eh, ea, c)
    return s1 + s2, j1, j2


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def defer_polygon_mass(zx: np.ndarray, zy: np.ndarray, n: int, fast: bool, d2_cut: float, k: int, base: int,
                       ll_e: np.ndarray, hs_e: np.ndarray, ta_e: np.ndarray, tb_e: np.ndarray, jobs: np.ndarray,
                       pair: np.ndarray, count: np.ndarray, scratch: np.ndarray, vals: np.ndarray,
                       out: np.ndarray) -> int:
    """:func:`riskplan.risk.polymass.polygon_mass` of ``(zx[:n], zy[:n])`` into ``out[k]``, its
    Owen's T quadratures queued with the slots ``vals[base:base + m]``; returns ``m``. ``out[k]``
    holds the final value only after :func:`finish_block` (and the result clipped to [0, 1]).
    ``zx, zy`` need room for ``n + 1`` entries; ``ll_e, hs_e, ta_e, tb_e``: scratch of ``n``
    entries.

    A polygon without edges (0) and one with the origin exactly on an edge line (the explicit
    triangle fan) are evaluated at once by :func:`polygon_mass`.
    """
    # every edge at once (a loop the compiler vectorises: no branch, the first vertex repeated
    # after the last); zero-length edges are skipped below
    zx[n] = zx[0]
    zy[n] = zy[0]
    for i in range(n):
        ax = zx[i]
        ay = zy[i]
        bx = zx[i + 1]
        by = zy[i + 1]
        dx = bx - ax
        dy = by - ay
        ll = math.sqrt(dx * dx + dy * dy)
        il = 1.0 / ll
        ux = dx * il
        uy = dy * il
        ll_e[i] = ll
        hs_e[i] = (ax * by - ay * bx) * il
        ta_e[i] = ax * ux + ay * uy
        tb_e[i] = bx * ux + by * uy
    min_hs = math.inf
    m = 0
    for i in range(n):
        if ll_e[i] != 0.0:
            m += 1
            if hs_e[i] < min_hs:
                min_hs = hs_e[i]
    if m == 0 or min_hs == 0.0:
        out[k] = polygon_mass(zx, zy, n, fast, d2_cut)
        return 0
    nj = 0
    acc = 1.0 if min_hs > 0.0 else 0.0       # the winding number; P = w - sum sgn(h_s) D
    cap = jobs.shape[2]
    for i in range(2 * n):
        e = i >> 1
        if i & 1 == 0:
            # the edge's scalar part now, its (at most two) jobs at this and the next step
            hs = hs_e[e]
            if ll_e[e] == 0.0 or hs == 0.0:
                ja = jb = _NO_JOB
            else:
                sc, ja, jb = _defer_edge(abs(hs), ta_e[e], tb_e[e], -1.0 if hs > 0.0 else 1.0, d2_cut)
                acc += sc
            p, lo, hi, ep, cf = ja
        else:
            p, lo, hi, ep, cf = jb
        if p == math.inf:
            continue
        cell = 8 * int(4.0 * p) + min(int(8.0 * hi), 7)     # p < H_CUT, hi <= 1
        b = BINS_FAST[cell] if fast else BINS_PRECISE[cell]
        split = b <= MAX_NODES
        j = count[b]
        if j == cap:
            _eval_bin(b, jobs, pair, count, scratch, vals)
            j = 0
        ln = hi - lo
        c = cf * _INV_TWO_PI
        jobs[b, 0, j] = lo
        jobs[b, 1, j] = ln
        jobs[b, 2, j] = 0.5 * p * p
        jobs[b, 3, j] = c * ln * ep
        if split:
            # 2 pi [T(p, hi) - T(p, lo)] = atan(hi) - atan(lo) - len s0 + len e s1 (the integrand
            # of s0 entire), atan(hi) - atan(lo) = atan(len / (1 + lo hi)) for lo, hi >= 0
            jobs[b, 4, j] = -c * ln
            jobs[b, 5, j] = c * math.atan(ln / (1.0 + lo * hi))
        pair[b, j] = base + nj
        nj += 1
        count[b] = j + 1
    out[k] = acc
    return nj
