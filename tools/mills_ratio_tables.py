"""Regenerate the Mills-ratio coefficient table of riskplan/risk/mills.py.

Run:  .venv/bin/python tools/mills_ratio_tables.py            (table for the module's W, D)
      .venv/bin/python tools/mills_ratio_tables.py --search   (max error per (w, d) first)

The upper normal tail is written as ``Q(x) = e * R(x)`` with ``e = exp(-x^2/2)`` and
``R(x) = Q(x) exp(x^2/2) = M(x) / sqrt(2 pi)``, ``M`` the Mills ratio. ``R`` is entire and smooth
on ``[0, X_MAX]``; it is approximated piecewise: interval ``i`` is ``[i w, (i + 1) w]``
(``w = 2^-k``, so ``i = int(x / w)`` and ``u = x - (i + 1/2) w`` are exact in float64), on which
``R`` is a degree-``d`` polynomial in ``u``. Each piece is the Chebyshev interpolant of ``R`` at
the ``d + 1`` Chebyshev points of the first kind, computed with mpmath at 40 digits, converted to
monomial coefficients in ``u`` at that precision and only then rounded to float64.

The float64 Horner evaluation is checked on a dense grid (uniform random x, all interval
boundaries, 0 and X_MAX) against mpmath, in two ways:

* ``e`` correctly rounded (from mpmath): the error that the table and the evaluation add;
* ``e = math.exp(-0.5 * x * x)``: end to end as callers use it. Rounding ``x * x`` alone moves
  ``e`` by up to ``x^2/2 * 2^-53`` relatively (3.6e-15 near x = 9.6), so this is dominated by
  ``e``, not by the table; ``0.5 * math.erfc(x / sqrt(2))`` is shown for comparison (its argument
  rounding costs about ``x^2 * 2^-53``).
"""

from __future__ import annotations

import argparse
import math
import sys

import mpmath as mp
import numpy as np

X_MAX = 9.6
W = 1.0 / 32.0  # interval width (a power of two)
D = 6  # polynomial degree
DPS = 40
N_GRID = 200_000
SEED = 20240611


def r_mp(x) -> mp.mpf:
    """R(x) = Q(x) exp(x^2/2) at the working precision."""
    x = mp.mpf(x)
    return mp.erfc(x / mp.sqrt(2)) * mp.exp(x * x / 2) / 2


def _cheb_monomials(d: int) -> list[list[int]]:
    """Monomial coefficients (low order first) of the Chebyshev polynomials T_0 .. T_d."""
    t = [[1], [0, 1]]
    for k in range(2, d + 1):
        nxt = [0] * (k + 1)
        for j, c in enumerate(t[k - 1]):
            nxt[j + 1] += 2 * c
        for j, c in enumerate(t[k - 2]):
            nxt[j] -= c
        t.append(nxt)
    return t[: d + 1]


def fit_piece(a: float, w: float, d: int) -> list[mp.mpf]:
    """Monomial coefficients in u = x - (a + w/2) of the Chebyshev interpolant of R on [a, a + w]."""
    n = d + 1
    mid = mp.mpf(a) + mp.mpf(w) / 2
    half = mp.mpf(w) / 2
    theta = [mp.pi * (j + mp.mpf(1) / 2) / n for j in range(n)]
    f = [r_mp(mid + half * mp.cos(th)) for th in theta]
    cheb = [2 * mp.fsum(f[j] * mp.cos(k * theta[j]) for j in range(n)) / n for k in range(n)]
    cheb[0] /= 2
    mono = [mp.mpf(0)] * n  # in t = u / half
    for k, tk in enumerate(_cheb_monomials(d)):
        for j, c in enumerate(tk):
            mono[j] += cheb[k] * c
    return [mono[j] / half**j for j in range(n)]


def table(w: float, d: int) -> np.ndarray:
    """Rows: intervals [i w, (i + 1) w] covering [0, X_MAX]. Columns: c_0 split into a float64
    head and tail (c_0 - head, rounded), then c_1 .. c_d: d + 2 float64 values."""
    rows = []
    for i in range(math.ceil(X_MAX / w)):
        c = fit_piece(i * w, w, d)
        head = float(c[0])
        rows.append([head, float(c[0] - mp.mpf(head))] + [float(v) for v in c[1:]])
    return np.array(rows)


def evaluate(x: np.ndarray, e: np.ndarray, tab: np.ndarray, w: float) -> np.ndarray:
    """The module's float64 evaluation (elementwise IEEE ops, no fused multiply-add):
    e * (c0_head + (c0_tail + u (c_1 + u (c_2 + ...)))), so c_0 costs a single rounding."""
    idx = (x * (1.0 / w)).astype(np.int64)
    idx = np.minimum(idx, tab.shape[0] - 1)
    u = x - (idx + 0.5) * w
    c = tab[idx]
    r = c[:, -1].copy()
    for j in range(tab.shape[1] - 2, 0, -1):
        r = r * u + c[:, j]
    return e * (r + c[:, 0])


def grid(w_min: float) -> np.ndarray:
    """Uniform random points on [0, X_MAX] and, extra, on [0, 1] (where Q ~ 0.5 and the absolute
    error is at the rounding level), every interval boundary and its float64 neighbours, 0, X_MAX."""
    rng = np.random.default_rng(SEED)
    bounds = np.arange(0.0, X_MAX + 1e-12, w_min)
    near = np.concatenate([bounds, np.nextafter(bounds, -1.0), np.nextafter(bounds, 10.0)])
    x = np.concatenate([rng.uniform(0.0, X_MAX, N_GRID), rng.uniform(0.0, 1.0, N_GRID // 5), near,
                        [0.0, X_MAX, 5e-324, 1e-300, 1e-8]])
    return np.unique(x[(x >= 0.0) & (x <= X_MAX)])


def reference(x: np.ndarray) -> tuple[list[mp.mpf], np.ndarray]:
    """Q(x) at the working precision, and exp(-x^2/2) correctly rounded to float64."""
    q, e_cr = [], []
    for xi in x:
        xm = mp.mpf(float(xi))
        q.append(mp.erfc(xm / mp.sqrt(2)) / 2)
        e_cr.append(float(mp.exp(-xm * xm / 2)))
    return q, np.array(e_cr)


def errors(got: np.ndarray, q: list[mp.mpf]) -> tuple[float, float]:
    """Max relative and max absolute error of float64 values against the reference."""
    d = [abs(mp.mpf(float(g)) - qi) for g, qi in zip(got, q, strict=True)]
    return float(max(di / qi for di, qi in zip(d, q, strict=True))), float(max(d))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--search", action="store_true", help="first print the errors for several (w, d)")
    ap.add_argument("--w", type=float, default=W)
    ap.add_argument("--d", type=int, default=D)
    args = ap.parse_args()
    mp.mp.dps = DPS
    cands = [(1 / 8, 8), (1 / 16, 7), (1 / 32, 6), (1 / 64, 5), (1 / 128, 5), (1 / 256, 4)]
    w_min = min([args.w] + [c[0] for c in cands]) if args.search else args.w
    x = grid(w_min)
    log = sys.stderr
    print(f"# grid: {x.size} points on [0, {X_MAX}]; computing the mpmath reference ...", file=log)
    q, e_cr = reference(x)
    e_naive = np.array([math.exp(-0.5 * xi * xi) for xi in x])
    head = "#  w      d  intervals  rel err (e exact)  abs err (e exact)  rel err (e = exp)  abs err (e = exp)"
    rows = cands if args.search else []
    print(head, file=log)
    for w, d in rows + [(args.w, args.d)]:
        tab = table(w, d)
        r1, a1 = errors(evaluate(x, e_cr, tab, w), q)
        r2, a2 = errors(evaluate(x, e_naive, tab, w), q)
        print(f"#  1/{round(1 / w):<4d}{d:2d}  {tab.shape[0]:6d}     {r1:.3e}          {a1:.3e}"
              f"          {r2:.3e}          {a2:.3e}", file=log)
    r3, a3 = errors(0.5 * np.array([math.erfc(xi * 0.7071067811865476) for xi in x]), q)
    print(f"# for comparison, 0.5 * math.erfc(x / sqrt(2)): rel err {r3:.3e}, abs err {a3:.3e}", file=log)
    print(f"# last row: w = 1/{round(1 / args.w)}, d = {args.d}; its table:", file=log)
    print(literal(tab))


def literal(tab: np.ndarray) -> str:
    """The table as a numpy array literal (shortest round-trip reprs, four per line)."""
    lines = ["_R_COEF = np.array(["]
    for row in tab:
        vals = [repr(float(v)) for v in row]
        chunks = [", ".join(vals[k : k + 4]) for k in range(0, len(vals), 4)]
        lines.append("    [" + (",\n     ".join(chunks)) + "],")
    lines.append("])")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
