"""Polygon mass of many pairs at once: the Owen's T quadratures deferred and evaluated across pairs.

:func:`riskplan.risk.polymass.polygon_mass` evaluates each edge's Owen's T terms where it meets
them: 4 to 16 Gauss-Legendre nodes, a node count per evaluation, a short loop that does not fill
a vector register. Here the same edge terms (:func:`riskplan.risk.owens_t.edge_term`: the same
cut, identities, rules and node counts) are evaluated a block of :data:`BLOCK` pairs at a time
(:func:`defer_block`), in three loops:

1. every edge of a pair is classified in one loop without branches (selects), which the compiler
   vectorises: its scalar part (normal tails) and, per end of the edge, at most one Owen's T
   quadrature, a *job*: the integral ``int_lo^hi exp(-lam x^2) / (1 + x^2) dx`` by the
   ``n``-point rule, with its coefficients (the split form's arctangent is the arithmetic
   :func:`riskplan.risk.vatan.vatan01`, so that it vectorises too);
2. the jobs are queued into bins of equal node count and form (split for ``p < 2``, direct
   otherwise, as :func:`riskplan.risk.owens_t.owens_t_core`), without a data-dependent branch;
3. a bin is evaluated node by node across all its jobs (:func:`_eval_bin`): the inner loop runs
   over jobs, so the compiler vectorises it (``exp`` is the arithmetic
   :func:`riskplan.risk.vexp.vexp`), and each job's value goes to its pair's slot.

The results agree with the pair-by-pair kernel to rounding, so the error budget is unchanged
(tests/risk/test_batched.py). The bins are emptied at the end of every block (and when one is
full). Each job's value goes to a slot of its pair, and a pair's slots are added in the order the
pair queued them (:func:`finish_block`), so a pair's value depends on its own jobs only: not on
which other pairs share its bins, nor on where a thread's chunk begins (the threaded loop gives
the same bits as one thread, and leaving far obstacles out of a batch changes no value). The
loops are compiled without fast-math (no contraction), so a job gives the same value in any
vector lane, and with numpy's error model: numba's default checks every division for a zero
divisor, and that branch alone keeps a loop scalar (the divisors here are non-zero where the
result is used).

Three things kept these loops slow and are avoided on purpose: a table read in the
classification loop (two tables chosen by a flag: LLVM then cannot bound the loop's accesses and
does not vectorise it; the bin tables are read in the queueing loop), a numba helper inlined with
``inline="always"`` that takes arrays in a loop that also calls out (the queueing loop: its
reference counts were not removed), and a compiled call per pair that takes arrays. Both
increment and decrement reference counts with atomic instructions: with a dozen arrays per pair
they cost more than the classification. Hence one call per block, its loops written out.

The bin state is four arrays (:func:`new_state`, ``cap`` jobs per bin, :data:`CAP` in the
kernels): ``jobs (N_BINS + 1, 6, cap)`` with fields ``lo, len, lam, A, B, C`` (the job's value is
``C + B s0 + A s1`` with ``s0 = sum w / (1 + x^2)``, ``s1 = sum w exp(-lam x^2) / (1 + x^2)``
over the rule's nodes on ``[lo, lo + len]``), ``pair (N_BINS + 1, cap)`` the output index, ``count
(N_BINS + 1,)`` and two scratch rows ``(2, cap)``; the last bin takes the writes of ends without
a job.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .mills import q_tail_pos
from .owens_t import _GL_W, _GL_X1, _H_SPLIT, H_CUT, _n_nodes
from .polymass import polygon_mass
from .vatan import vatan01
from .vexp import vexp

__all__ = ["BLOCK", "N_BINS", "NE", "new_state", "new_edge_scratch", "defer_block", "finish_block"]

#: Pairs per block: the bins are emptied at every multiple of BLOCK of the flat pair index.
#: BLOCK and CAP are compile-time constants of the cached kernels in :mod:`.kernel` (a change here
#: recompiles them: :mod:`.cache_guard`). On the planning batch of bench_risk.py 128 pairs per
#: block were 10 % slower than the pair-by-pair kernel, 512 and 1024 faster: with few pairs per
#: block the bins stay nearly empty.
BLOCK = 512
#: Bins: split form with n nodes at index n, direct form at MAX_NODES + 1 + n.
MAX_NODES = 16
N_BINS = 2 * (MAX_NODES + 1)
#: The bin of ends without a job: written to, never counted or evaluated (no branch per end).
NO_BIN = N_BINS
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
    """Empty bins: ``(jobs (N_BINS + 1, 6, cap), pair (N_BINS + 1, cap), count (N_BINS + 1,),
    scratch (2, cap))``. The last bin (:data:`NO_BIN`) takes the writes of ends without a job and
    stays empty."""
    return (np.empty((N_BINS + 1, 6, cap)), np.empty((N_BINS + 1, cap), dtype=np.int64),
            np.zeros(N_BINS + 1, dtype=np.int64), np.empty((2, cap)))


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _eval_bin(b: int, jobs: np.ndarray, pair: np.ndarray, count: np.ndarray, scratch: np.ndarray,
              vals: np.ndarray) -> None:
    """Evaluate bin ``b`` (all its jobs, node by node), each job's value into its slot ``vals[pair]``.
    The arrays are indexed in place, not through row views (a view costs two atomic reference
    count operations)."""
    m = count[b]
    if m == 0:
        return
    split = b <= MAX_NODES
    n = b if split else b - MAX_NODES - 1
    for j in range(m):
        scratch[0, j] = 0.0
        scratch[1, j] = 0.0
    if split:
        for i in range(n):
            s = _GL_X1[n, i]
            w = _GL_W[n, i]
            for j in range(m):
                x = jobs[b, 0, j] + jobs[b, 1, j] * s
                xx = x * x
                r = w / (1.0 + xx)
                scratch[0, j] += r
                scratch[1, j] += r * vexp(-jobs[b, 2, j] * xx)
        for j in range(m):
            vals[pair[b, j]] = jobs[b, 5, j] + jobs[b, 4, j] * scratch[0, j] + jobs[b, 3, j] * scratch[1, j]
    else:
        for i in range(n):
            s = _GL_X1[n, i]
            w = _GL_W[n, i]
            for j in range(m):
                x = jobs[b, 0, j] + jobs[b, 1, j] * s
                xx = x * x
                scratch[1, j] += w / (1.0 + xx) * vexp(-jobs[b, 2, j] * xx)
        for j in range(m):
            vals[pair[b, j]] = jobs[b, 3, j] * scratch[1, j]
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


#: Edges per polygon of the vectorised classification (a polygon with more, e.g. two footprints
#: of more than 16 vertices each, is evaluated pair by pair by :func:`polygon_mass`). It is the
#: row length of the flat edge scratch: the rows' constant offsets let the compiler prove that the
#: loop's stores do not overlap its loads, and vectorise it.
NE = 32
#: Rows of the edge scratch (:func:`new_edge_scratch`): edge geometry, the edge's scalar part, the
#: table cells of its two ends' jobs (-1: none), then per end the job's fields ``lo, len, lam,
#: A, B, C`` (those of the bins) and the coefficient ``c`` of ``C = c atan(len / (1 + lo hi))``.
_LL, _HS, _SC, _B1, _B2 = 0, 1, 2, 3, 4
_R1 = 5
_R2 = 12
N_EDGE_ROWS = 19


@nb.njit(cache=True)
def new_edge_scratch() -> np.ndarray:
    """Scratch of :func:`defer_block`: ``(N_EDGE_ROWS * NE,)``, row ``r`` at ``r * NE``."""
    return np.empty(N_EDGE_ROWS * NE)


@nb.njit(cache=True, fastmath=False, inline="always")
def _end(h: float, eh: float, qh: float, u: float, k: float):
    """One end of an edge: ``k T(h, u / h)`` (``u >= 0``) as ``(scalar part, cell, hi, p, ep,
    coef)``, its job ``coef T(p, hi)``: ``T(h, u/h)`` itself for ``u <= h``, else by the ``a > 1``
    identity ``Q(h)/2 + Q(u)/2 - Q(h) Q(u) - T(u, h/u)``. The cell is that of the bin tables
    (:data:`BINS_FAST`), -1 when there is no job (``p >= H_CUT``, empty interval). Branch-free
    (selects), so that the loop over edges vectorises (the tables are read in the scalar loop:
    a table read in this loop keeps it scalar)."""
    inside = u <= h
    eu = vexp(-0.5 * u * u)
    qu = q_tail_pos(u, eu)
    p = h if inside else u
    hi = (u / h) if inside else (h / u)
    ep = eh if inside else eu
    cf = k if inside else -k
    sc = 0.0 if inside else k * (0.5 * qh + 0.5 * qu - qh * qu)
    pc = p if p < H_CUT else 0.0                  # a valid cell in every lane
    hc = hi if hi < 1.0 else 1.0
    col = int(8.0 * hc)
    cell = 8 * int(4.0 * pc) + (col if col < 7 else 7)
    ok = (p < H_CUT) & (hi > 0.0)
    return sc, (cell if ok else -1), hi, p, ep, cf


@nb.njit(cache=True, fastmath=False, inline="always")
def _put(fe: np.ndarray, row: int, e: int, lo: float, hi: float, p: float, ep: float, cf: float) -> None:
    """The job fields ``lo, len, lam, A, B, C`` of one end into the edge scratch (``B, C`` only
    read by split-form bins)."""
    ln = hi - lo
    c = cf * _INV_TWO_PI
    fe[row * NE + e] = lo
    fe[(row + 1) * NE + e] = ln
    fe[(row + 2) * NE + e] = 0.5 * p * p
    fe[(row + 3) * NE + e] = c * ln * ep
    # the split form: 2 pi [T(p, hi) - T(p, lo)] = atan(hi) - atan(lo) - len s0 + len e s1 (the
    # integrand of s0 entire), atan(hi) - atan(lo) = atan(len / (1 + lo hi)) for lo, hi >= 0
    fe[(row + 4) * NE + e] = -c * ln
    fe[(row + 5) * NE + e] = ln / (1.0 + lo * hi)     # C = c atan(.), by _split_constants
    fe[(row + 6) * NE + e] = c


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def defer_block(t0: int, t1: int, n_slots: int, zx: np.ndarray, zy: np.ndarray, nv: np.ndarray, fast: bool,
                d2_cut: float, fe: np.ndarray, cx: np.ndarray, cy: np.ndarray, njob: np.ndarray, vals: np.ndarray,
                jobs: np.ndarray, pair: np.ndarray, count: np.ndarray, scratch: np.ndarray, out: np.ndarray) -> None:
    """Polygon masses of the pairs ``t0 <= t < t1`` (one block) into ``out[t]`` (then clipped to
    [0, 1] by the caller): the whitened collision region of pair ``t`` is ``(zx, zy)[loc * (NE + 1) +
    v]``, ``v < nv[loc]``, ``loc = t % BLOCK``; ``nv[loc] < 0`` marks a pair already done.
    Equal to :func:`riskplan.risk.polymass.polygon_mass` per pair (its edge terms,
    :func:`riskplan.risk.owens_t.edge_term`: same cut, rules and node counts), with every Owen's
    T quadrature queued in the bins and evaluated by :func:`finish_block`.

    The edge terms are written per end of the edge: ``D = T(h, u2/h) -+ T(h, u1/h)``, each end
    one job, except that two ends on the same side of the foot point and both within ``h`` of it
    make one job over ``[u1/h, u2/h]`` (as ``owens_t_core_diff``). Every edge is classified in one
    branch-free loop that the compiler vectorises; queueing the jobs is a
    short loop without data-dependent branches. A polygon without edges and one with the origin
    exactly on an edge line (the explicit triangle fan) are evaluated at once by
    :func:`polygon_mass` (``cx, cy``: scratch of ``NE + 1``).

    One call per block with the loops written out, not a call per pair or per edge: a compiled call
    that takes arrays increments and decrements their reference counts (atomic operations), and
    per pair that cost more than the classification.
    """
    cap = jobs.shape[2]
    for t in range(t0, t1):
        loc = t % BLOCK
        n = nv[loc]
        njob[loc] = 0
        if n < 0:
            continue
        zo = loc * (NE + 1)
        # every edge: geometry, scalar part, the jobs of its two ends. One loop without
        # branches (selects), which the compiler vectorises.
        zx[zo + n] = zx[zo]
        zy[zo + n] = zy[zo]
        for e in range(n):
            # geometry: length, signed distance h_s of the edge line, ends ta <= tb along the edge
            ax = zx[zo + e]
            ay = zy[zo + e]
            bx = zx[zo + e + 1]
            by = zy[zo + e + 1]
            dx = bx - ax
            dy = by - ay
            ll = math.sqrt(dx * dx + dy * dy)
            il = 1.0 / ll
            ux = dx * il
            uy = dy * il
            hs = (ax * by - ay * bx) * il
            ta = ax * ux + ay * uy
            tb = bx * ux + by * uy
            fe[_LL * NE + e] = ll
            fe[_HS * NE + e] = hs
            h = abs(hs)
            tmin = ta if ta > 0.0 else (-tb if tb < 0.0 else 0.0)
            live = (ll != 0.0) & (hs != 0.0) & (h * h + tmin * tmin < d2_cut)
            c = (-1.0 if hs > 0.0 else 1.0) if live else 0.0
            pos = ta >= 0.0
            same = pos | (tb <= 0.0)
            # D = T(h, u2/h) - T(h, u1/h) on an edge with both ends on one side of the foot point (u1
            # the near end), D = T(h, u1/h) + T(h, u2/h) on an edge across it
            u1 = ta if pos else (-tb if same else -ta)
            u2 = tb if pos else (-ta if same else tb)
            k1 = -c if same else c
            eh = vexp(-0.5 * h * h)
            qh = q_tail_pos(h, eh)
            sc1, b1, hi1, p1, ep1, cf1 = _end(h, eh, qh, u1, k1)
            sc2, b2, hi2, p2, ep2, cf2 = _end(h, eh, qh, u2, c)
            # both ends within h on one side: one job T(h, u2/h) - T(h, u1/h) over [u1/h, u2/h]
            merge = same & (u2 <= h)
            lo2 = hi1 if merge else 0.0
            fe[_SC * NE + e] = (sc1 + sc2) if live else 0.0
            fe[_B1 * NE + e] = float(b1) if live & ~merge else -1.0
            fe[_B2 * NE + e] = float(b2) if live & (hi2 > lo2) else -1.0
            _put(fe, _R1, e, 0.0, hi1, p1, ep1, cf1)
            _put(fe, _R2, e, lo2, hi2, p2, ep2, cf2)
        # the split form's constant C = c atan(len / (1 + lo hi)) of both ends, in place of the
        # arctangent's argument (in the loop above the arctangent kept it from vectorising)
        for e in range(n):
            o1 = (_R1 + 5) * NE + e
            o2 = (_R2 + 5) * NE + e
            fe[o1] = fe[o1 + NE] * vatan01(fe[o1])
            fe[o2] = fe[o2 + NE] * vatan01(fe[o2])
        min_hs = math.inf
        m = 0
        for e in range(n):
            if fe[_LL * NE + e] != 0.0:
                m += 1
                if fe[_HS * NE + e] < min_hs:
                    min_hs = fe[_HS * NE + e]
        if m == 0 or min_hs == 0.0:
            for v in range(n):
                cx[v] = zx[zo + v]
                cy[v] = zy[zo + v]
            out[t] = polygon_mass(cx, cy, n, fast, d2_cut)
            continue
        base = loc * n_slots
        nj = 0
        acc = 1.0 if min_hs > 0.0 else 0.0       # the winding number; P = w - sum sgn(h_s) D
        for e in range(n):
            acc += fe[_SC * NE + e]
            for w in range(2):
                # an end without a job writes to NO_BIN and counts nothing: no branch on the data
                # (whether an end has a job is close to random)
                cf = fe[(_B1 + w) * NE + e]
                valid = cf >= 0.0
                cell = int(cf) if valid else 0
                bt = BINS_FAST[cell] if fast else BINS_PRECISE[cell]
                b = bt if valid else NO_BIN
                j = count[b]
                if j == cap:
                    _eval_bin(b, jobs, pair, count, scratch, vals)
                    j = 0
                o = (_R1 + w * (_R2 - _R1)) * NE + e
                jobs[b, 0, j] = fe[o]
                jobs[b, 1, j] = fe[o + NE]
                jobs[b, 2, j] = fe[o + 2 * NE]
                jobs[b, 3, j] = fe[o + 3 * NE]
                jobs[b, 4, j] = fe[o + 4 * NE]
                jobs[b, 5, j] = fe[o + 5 * NE]
                pair[b, j] = base + nj
                inc = 1 if valid else 0
                count[b] = j + inc
                nj += inc
        out[t] = acc
        njob[loc] = nj
    finish_block(t0, t1, n_slots, njob, vals, jobs, pair, count, scratch, out)
