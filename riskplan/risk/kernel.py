"""The fused pair loop: Minkowski sum, whitening, pruning and polygon mass for every pair.

The batch is described struct-of-arrays style: an ego table (``n_e`` entries) and an obstacle
table (``n_o`` entries) hold positions, covariances (s11, s12, s22) and footprint vertices already
rotated into world orientation; ``shape`` is the broadcast batch shape and ``e_strides`` /
``o_strides`` give, per batch axis, the step in the ego / obstacle table (0 on broadcast axes).
The kernel walks the batch in C order and writes one value per pair, on one thread
(:func:`pair_kernel`) or on numba threads over contiguous chunks (:func:`pair_kernel_threads`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .batched import BLOCK, CAP, NE, defer_block, new_edge_scratch, new_state
from .minkowski import merge_rows
from .polymass import polygon_mass
from .quadrature import gl_polygon_mass

METHOD_EXACT = 0
METHOD_GL21 = 1
#: The exact closed form with the Owen's T quadratures of many pairs evaluated together
#: (:mod:`.batched`); the same values as METHOD_EXACT to rounding, the default.
METHOD_BATCHED = 2

#: Relative diagonal jitter added to S (plus an absolute floor in m^2), so that singular S work.
JITTER_REL = 1e-14
JITTER_ABS = 1e-20


@nb.njit(cache=True, fastmath=False, inline="always")
def relative_gaussian(ie: int, io: int, exy: np.ndarray, ecov: np.ndarray, oxy: np.ndarray,
                      ocov: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """``(mu_x, mu_y, s11, s12, s22, eps)`` of ego row ``ie`` and obstacle row ``io``: the mean of
    ``r = p_o - p_e`` and its covariance ``S`` with the diagonal jitter ``eps`` already added."""
    mux = oxy[io, 0] - exy[ie, 0]
    muy = oxy[io, 1] - exy[ie, 1]
    s11 = ecov[ie, 0] + ocov[io, 0]
    s12 = ecov[ie, 1] + ocov[io, 1]
    s22 = ecov[ie, 2] + ocov[io, 2]
    eps = JITTER_REL * (s11 + s22) + JITTER_ABS
    return mux, muy, s11 + eps, s12, s22 + eps, eps


@nb.njit(cache=True, fastmath=False, inline="always")
def radius_prunes(mux: float, muy: float, s11: float, s12: float, s22: float, rr: float, x2: float) -> bool:
    """Whether the radius bound ``P <= Phi(-(|mu| - rr) / sigma_mu)`` puts the pair below the budget
    (``x2`` the squared threshold in standard deviations, ``rr`` the sum of the circumradii)."""
    m2 = mux * mux + muy * muy
    if m2 <= rr * rr:
        return False
    d = math.sqrt(m2) - rr
    return d * d * m2 >= x2 * (mux * mux * s11 + 2.0 * mux * muy * s12 + muy * muy * s22)


@nb.njit(cache=True, fastmath=False, inline="always")
def advance(idx: np.ndarray, shape: np.ndarray, e_strides: np.ndarray, o_strides: np.ndarray, ie: int,
            io: int) -> tuple[int, int]:
    """Step the C-order multi-index ``idx`` (in place) and return the next pair's table rows."""
    ax = shape.shape[0] - 1
    while ax >= 0:
        idx[ax] += 1
        ie += e_strides[ax]
        io += o_strides[ax]
        if idx[ax] < shape[ax]:
            break
        ie -= e_strides[ax] * shape[ax]
        io -= o_strides[ax] * shape[ax]
        idx[ax] = 0
        ax -= 1
    return ie, io


@nb.njit(cache=True, fastmath=False, inline="always")
def whitened_region(ie: int, io: int, mux: float, muy: float, s11: float, s12: float, s22: float, eps: float,
                    evx: np.ndarray, evy: np.ndarray, ovx: np.ndarray, ovy: np.ndarray, cx: np.ndarray,
                    cy: np.ndarray) -> int:
    """Minkowski sum of ego row ``ie`` and obstacle row ``io`` whitened by the Cholesky factor of
    the (jittered) relative covariance, written into ``cx, cy`` (``K_e + K_o`` entries); returns
    the vertex count."""
    l11 = math.sqrt(s11)
    l21 = s12 / l11
    dd = s22 - l21 * l21
    if dd < eps:
        dd = eps
    l22 = math.sqrt(dd)
    i11 = 1.0 / l11
    i22 = 1.0 / l22
    n = merge_rows(evx, evy, ie, ovx, ovy, io, cx, cy)
    for v in range(n):
        z0 = (cx[v] - mux) * i11
        cy[v] = (cy[v] - muy - l21 * z0) * i22
        cx[v] = z0
    return n


@nb.njit(cache=True, fastmath=False, inline="always")
def pair_value(ie: int, io: int, method: int, mux: float, muy: float, s11: float, s12: float, s22: float,
               eps: float, evx: np.ndarray, evy: np.ndarray, ovx: np.ndarray, ovy: np.ndarray, cx: np.ndarray,
               cy: np.ndarray, fast: bool, d2_cut: float) -> float:
    """Probability of one pair (:func:`whitened_region`, then its polygon mass; METHOD_EXACT or
    METHOD_GL21). ``cx, cy`` are scratch arrays of ``K_e + K_o`` entries."""
    n = whitened_region(ie, io, mux, muy, s11, s12, s22, eps, evx, evy, ovx, ovy, cx, cy)
    if method == METHOD_GL21:
        return gl_polygon_mass(cx, cy, n)
    return polygon_mass(cx, cy, n, fast, d2_cut)


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _pair_range(k0: int, k1: int, method: int, shape: np.ndarray, e_strides: np.ndarray,
                o_strides: np.ndarray, exy: np.ndarray, ecov: np.ndarray, evx: np.ndarray, evy: np.ndarray,
                erad: np.ndarray, oxy: np.ndarray, ocov: np.ndarray, ovx: np.ndarray, ovy: np.ndarray,
                orad: np.ndarray, prune: bool, x2: float, fast: bool, d2_cut: float,
                out: np.ndarray) -> None:
    """Pairs ``k0 <= k < k1`` of the flat C-order batch (see :func:`pair_kernel`)."""
    if k1 <= k0:
        return
    nd = shape.shape[0]
    idx = np.zeros(max(nd, 1), dtype=np.int64)
    ke = evx.shape[1]
    ko = ovx.shape[1]
    cx = np.empty(ke + ko + 1)
    cy = np.empty(ke + ko + 1)
    batched = method == METHOD_BATCHED
    jobs, pair, count, scratch = new_state(CAP if batched else 1)
    n_slots = 2 * (ke + ko)                       # at most two jobs per edge
    vals = np.empty(BLOCK * n_slots if batched else 1)
    njob = np.zeros(BLOCK if batched else 1, dtype=np.int64)
    fe = new_edge_scratch()
    # the block's whitened regions (NE + 1 entries per pair) and vertex counts (-1: pair done)
    zbx = np.empty(BLOCK * (NE + 1) if batched else 1)
    zby = np.empty(BLOCK * (NE + 1) if batched else 1)
    nvb = np.empty(BLOCK if batched else 1, dtype=np.int64)
    # multi-index and table rows of the first pair
    ie = 0
    io = 0
    rem = k0
    for ax in range(nd - 1, -1, -1):
        idx[ax] = rem % shape[ax]
        rem //= shape[ax]
        ie += idx[ax] * e_strides[ax]
        io += idx[ax] * o_strides[ax]
    # the innermost axis is walked by its strides, the multi-index of the outer axes advanced once
    # per row of it
    last = shape[nd - 1] if nd > 0 else 1
    es_last = e_strides[nd - 1] if nd > 0 else 0
    os_last = o_strides[nd - 1] if nd > 0 else 0
    outer = shape[: max(nd - 1, 0)]
    e_outer = e_strides[: max(nd - 1, 0)]
    o_outer = o_strides[: max(nd - 1, 0)]
    k = k0
    while k < k1:
        j0 = idx[nd - 1] if nd > 0 else 0
        cnt = min(last - j0, k1 - k)
        a = ie
        b = io
        if batched:
            # the row in segments that end on block boundaries; a segment's loop makes no call
            # (so that numba's reference counting of the inlined helpers' arrays is optimised
            # away), the block's polygon masses are taken after it (defer_block)
            t = k
            while t < k + cnt:
                t_end = min(k + cnt, (t // BLOCK + 1) * BLOCK)
                n_big = 0
                for u in range(t, t_end):
                    mux, muy, s11, s12, s22, eps = relative_gaussian(a, b, exy, ecov, oxy, ocov)
                    loc = u % BLOCK
                    if prune and radius_prunes(mux, muy, s11, s12, s22, erad[a] + orad[b], x2):
                        out[u] = 0.0
                        nvb[loc] = -1
                    else:
                        nv = whitened_region(a, b, mux, muy, s11, s12, s22, eps, evx, evy, ovx, ovy, cx, cy)
                        zo = loc * (NE + 1)
                        if nv > NE:
                            nvb[loc] = -2            # too many vertices for the block: below
                            zbx[zo] = a
                            zby[zo] = b
                            n_big += 1
                        else:
                            for v in range(nv):
                                zbx[zo + v] = cx[v]
                                zby[zo + v] = cy[v]
                            nvb[loc] = nv
                    a += es_last
                    b += os_last
                if n_big:
                    for u in range(t, t_end):
                        loc = u % BLOCK
                        if nvb[loc] == -2:
                            ra = int(zbx[loc * (NE + 1)])
                            rb = int(zby[loc * (NE + 1)])
                            mux, muy, s11, s12, s22, eps = relative_gaussian(ra, rb, exy, ecov, oxy, ocov)
                            out[u] = pair_value(ra, rb, METHOD_EXACT, mux, muy, s11, s12, s22, eps, evx, evy, ovx,
                                                ovy, cx, cy, fast, d2_cut)
                            nvb[loc] = -1
                if t_end % BLOCK == 0:
                    defer_block(max(k0, t_end - BLOCK), t_end, n_slots, zbx, zby, nvb, fast, d2_cut, fe, cx, cy,
                                njob, vals, jobs, pair, count, scratch, out)
                t = t_end
        else:
            for t in range(k, k + cnt):
                mux, muy, s11, s12, s22, eps = relative_gaussian(a, b, exy, ecov, oxy, ocov)
                if prune and radius_prunes(mux, muy, s11, s12, s22, erad[a] + orad[b], x2):
                    out[t] = 0.0
                else:
                    out[t] = pair_value(a, b, method, mux, muy, s11, s12, s22, eps, evx, evy, ovx, ovy, cx, cy,
                                        fast, d2_cut)
                a += es_last
                b += os_last
        k += cnt
        # back to the start of the row, then the next row
        ie -= j0 * es_last
        io -= j0 * os_last
        if nd > 0:
            idx[nd - 1] = 0
        if nd > 1:
            ie, io = advance(idx, outer, e_outer, o_outer, ie, io)
    if batched:
        tb = max(k0, k1 // BLOCK * BLOCK)         # the last, partial block
        if tb < k1:
            defer_block(tb, k1, n_slots, zbx, zby, nvb, fast, d2_cut, fe, cx, cy, njob, vals, jobs, pair, count,
                        scratch, out)
        for t in range(k0, k1):
            p = out[t]
            if p <= 0.0:
                out[t] = 0.0           # also turns -0.0 into 0.0
            elif p > 1.0:
                out[t] = 1.0


@nb.njit(cache=True, fastmath=False)
def pair_kernel(method: int, shape: np.ndarray, e_strides: np.ndarray, o_strides: np.ndarray,
                exy: np.ndarray, ecov: np.ndarray, evx: np.ndarray, evy: np.ndarray, erad: np.ndarray,
                oxy: np.ndarray, ocov: np.ndarray, ovx: np.ndarray, ovy: np.ndarray, orad: np.ndarray,
                prune: bool, x2: float, fast: bool, d2_cut: float, out: np.ndarray) -> None:
    """Fill ``out`` (flat, C order over ``shape``) with the pair probabilities (one thread).

    Arrays: ``exy (n_e, 2)``, ``ecov (n_e, 3)``, ``evx, evy (n_e, K_e)``, ``erad (n_e,)`` and the
    same for the obstacle. ``x2`` is the squared pruning threshold in standard deviations; ``fast``
    and ``d2_cut`` the Owen's T node-table flag and edge cut of the error budget (:mod:`.exact`).
    """
    _pair_range(0, out.shape[0], method, shape, e_strides, o_strides, exy, ecov, evx, evy, erad,
                oxy, ocov, ovx, ovy, orad, prune, x2, fast, d2_cut, out)


@nb.njit(cache=True, fastmath=False, parallel=True)
def pair_kernel_threads(n_chunks: int, method: int, shape: np.ndarray, e_strides: np.ndarray,
                        o_strides: np.ndarray, exy: np.ndarray, ecov: np.ndarray, evx: np.ndarray,
                        evy: np.ndarray, erad: np.ndarray, oxy: np.ndarray, ocov: np.ndarray,
                        ovx: np.ndarray, ovy: np.ndarray, orad: np.ndarray, prune: bool, x2: float,
                        fast: bool, d2_cut: float, out: np.ndarray) -> None:
    """:func:`pair_kernel` on numba threads: the flat batch in ``n_chunks`` contiguous chunks."""
    total = out.shape[0]
    for c in nb.prange(n_chunks):
        # chunk bounds on multiples of BLOCK, the batched method's blocks
        k0 = total * c // n_chunks // BLOCK * BLOCK
        k1 = total if c == n_chunks - 1 else total * (c + 1) // n_chunks // BLOCK * BLOCK
        _pair_range(k0, k1, method, shape, e_strides, o_strides, exy, ecov, evx, evy, erad,
                    oxy, ocov, ovx, ovy, orad, prune, x2, fast, d2_cut, out)
