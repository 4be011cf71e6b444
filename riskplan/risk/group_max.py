"""The largest pair probability of each group of pairs, evaluating only the pairs that can hold it.

The planner needs the trajectory collision probability ``P_c,zeta = max_{k, m} P(k, m)`` over the
steps ``k`` and obstacles ``m`` of each candidate (and the maximum over obstacles of each goal
pose), not every pair. For every pair a rigorous upper bound is cheap: with ``r = p_o - p_e ~
N(mu, S)``, ``u = mu / |mu|`` and ``h_C(u)`` the support function of the collision region ``C =
E (+) (-O)`` along ``u`` (``max_i e_i . u + max_j (-o_j . u)`` over the rotated footprint
vertices), ``r in C`` implies ``u . r <= h_C(u)``, and ``u . r ~ N(|mu|, u^T S u)``, so

    P(r in C) <= Q(z),   z = (|mu| - h_C(u)) / sqrt(u^T S u),   Q = 1 - Phi

(``Q(z) = 1`` is used where ``|mu| <= h_C(u)``). This is the kernel's pruning bound with the
support function in place of the sum of the circumradii, which is tighter wherever the vehicles
are side by side rather than nose to tail. Per group, the pairs whose bound is below the error
budget are dropped (as the pair kernel's pruning does), the rest are evaluated in order of
decreasing bound, and the loop stops at the first pair whose bound does not exceed the largest
probability found so far: every pair left then has ``P <= Q(z) <= max``. The result is the
maximum of :func:`riskplan.risk.kernel.pair_kernel`'s output over the group, within the same
error budget (``prune_tol`` per pair; exactly equal wherever that maximum exceeds the budget and
the bound separates the pairs, which is the common case: ``tests/risk/test_group_max.py``).

On the planner's batches (constant-velocity and WaleNet predictions, hundreds of candidates x 30
steps x the scenario's obstacles) 20-25 % of the pairs that pass the pair kernel's pruning need an
evaluation (BENCHMARKS.md, session 22).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kernel import METHOD_EXACT, advance, pair_value, radius_prunes, relative_gaussian

_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_NEG_BIG = -1e300  # z of a pair whose bound is 1 (|mu| <= h_C(u))


@nb.njit(cache=True, fastmath=False, inline="always")
def _bound_z(mux: float, muy: float, s11: float, s12: float, s22: float, evx: np.ndarray, evy: np.ndarray,
             ra: int, ovx: np.ndarray, ovy: np.ndarray, rb: int) -> float:
    """``z`` of the bound ``P <= Q(z)`` of one pair (module docstring); ``evx, evy`` / ``ovx, ovy``
    the tables of rotated vertices, ``ra`` / ``rb`` the pair's ego / obstacle row. The rows are
    read in place: a row view per table and pair cost two atomic reference-count operations each.
    """
    m2 = mux * mux + muy * muy
    if m2 == 0.0:
        return _NEG_BIG
    d = math.sqrt(m2)
    ux = mux / d
    uy = muy / d
    he = -math.inf
    for i in range(evx.shape[1]):
        t = evx[ra, i] * ux + evy[ra, i] * uy
        if t > he:
            he = t
    ho = -math.inf
    for j in range(ovx.shape[1]):
        t = -(ovx[rb, j] * ux + ovy[rb, j] * uy)
        if t > ho:
            ho = t
    gap = d - he - ho
    if gap <= 0.0:
        return _NEG_BIG
    su2 = ux * ux * s11 + 2.0 * ux * uy * s12 + uy * uy * s22
    return gap / math.sqrt(su2)


@nb.njit(cache=True, fastmath=False)
def group_max_kernel(n_group: int, shape: np.ndarray, e_strides: np.ndarray, o_strides: np.ndarray,
                     exy: np.ndarray, ecov: np.ndarray, evx: np.ndarray, evy: np.ndarray, erad: np.ndarray,
                     oxy: np.ndarray, ocov: np.ndarray, ovx: np.ndarray, ovy: np.ndarray, orad: np.ndarray,
                     x_prune: float, fast: bool,
                     d2_cut: float, row_w: np.ndarray, weighted: bool, out: np.ndarray,
                     evaluated: np.ndarray) -> None:
    """``out[g]`` = the largest exact pair probability of group ``g`` (one thread), or with
    ``weighted`` the largest weighted one, ``max w[r] P`` over the pairs of the group, ``r`` the
    pair's row in the group (its index over the group's axes without the innermost one: the step
    of a candidate's (steps, obstacles) group).

    The flat C-order batch over ``shape`` (strides as in :func:`riskplan.risk.kernel.pair_kernel`)
    is cut into ``out.shape[0]`` consecutive groups of ``n_group`` pairs (the trailing axes).
    ``erad, orad``: the largest vertex distances of the rows (the pair kernel's cheaper radius
    bound is tried first). ``x_prune``: pairs with ``z >= x_prune`` (``Q(z)`` below the error
    budget) are not evaluated;
    ``fast``, ``d2_cut``: the Owen's T rules of the budget. ``row_w``: (n_group / innermost
    extent,) weights in [0, 1], read only with ``weighted`` (the pairs are then taken in order of
    decreasing weighted bound ``w Q(z)``, and the same stop rule holds for it). ``evaluated[0]``
    receives the number of pairs whose probability was computed.
    """
    nd = shape.shape[0]
    idx = np.zeros(max(nd, 1), dtype=np.int64)
    ke = evx.shape[1]
    ko = ovx.shape[1]
    cx = np.empty(ke + ko)
    cy = np.empty(ke + ko)
    zs = np.empty(n_group)
    ws = np.empty(n_group)
    ies = np.empty(n_group, dtype=np.int64)
    ios = np.empty(n_group, dtype=np.int64)
    ie = 0
    io = 0
    n_eval = 0
    x2 = x_prune * x_prune
    # the innermost axis is walked by its strides, the multi-index of the outer axes advanced once
    # per row of it (n_group is a multiple of the innermost extent: groups are trailing axes)
    last = shape[nd - 1]
    es_last = e_strides[nd - 1]
    os_last = o_strides[nd - 1]
    outer = shape[: nd - 1]
    e_outer = e_strides[: nd - 1]
    o_outer = o_strides[: nd - 1]
    for g in range(out.shape[0]):
        n = 0
        for row in range(n_group // last):
            a = ie
            b = io
            for _t in range(last):
                mux, muy, s11, s12, s22, _eps = relative_gaussian(a, b, exy, ecov, oxy, ocov)
                # the pair kernel's radius bound first (no support function, no division)
                if not radius_prunes(mux, muy, s11, s12, s22, erad[a] + orad[b], x2):
                    z = _bound_z(mux, muy, s11, s12, s22, evx, evy, a, ovx, ovy, b)
                    if z < x_prune:
                        zs[n] = z
                        if weighted:
                            ws[n] = row_w[row]
                        ies[n] = a
                        ios[n] = b
                        n += 1
                a += es_last
                b += os_last
            if nd > 1:
                ie, io = advance(idx, outer, e_outer, o_outer, ie, io)
        best = 0.0
        if n > 0:
            if weighted:
                for t in range(n):              # zs now holds the weighted bounds w Q(z)
                    zs[t] = ws[t] * 0.5 * math.erfc(zs[t] * _INV_SQRT2)
                order = np.argsort(-zs[:n])     # decreasing (weighted) bound
            else:
                order = np.argsort(zs[:n])      # increasing z: decreasing bound
            for t in range(n):
                j = order[t]
                bound = zs[j] if weighted else 0.5 * math.erfc(zs[j] * _INV_SQRT2)
                if bound <= best:
                    break                       # this pair and every later one: w P <= w Q(z) <= best
                a = ies[j]
                b = ios[j]
                mux, muy, s11, s12, s22, eps = relative_gaussian(a, b, exy, ecov, oxy, ocov)
                p = pair_value(a, b, METHOD_EXACT, mux, muy, s11, s12, s22, eps, evx, evy, ovx, ovy, cx, cy,
                               fast, d2_cut)
                if weighted:
                    p *= ws[j]
                n_eval += 1
                if p > best:
                    best = p
        out[g] = best
    evaluated[0] = n_eval
