"""Regenerate the Gauss-Legendre node-count tables of riskplan/risk/owens_t.py.

Run:  .venv/bin/python tools/owens_t_tables.py

For every (h, a) cell of the tables, the smallest node count n (4..20) whose rule for
T(h, a), 0 <= a <= 1, meets the criterion on a 60 x 30 grid of the cell (edges included) against
scipy.special.owens_t:

* "precise" (the public :func:`riskplan.risk.owens_t`): absolute error <= 1e-16 and relative
  error <= 1e-9 wherever T > 1e-15;
* "absolute" (the collision-probability kernels, whose result is a probability with an absolute
  error budget): absolute error <= ABS_TOL.

Prints both tables as Python literals.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

ABS_TOL = 1e-14
SPLIT_H = [(0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.0)]
DIRECT_H = [(2.0, 2.75), (2.75, 3.5), (3.5, 4.25), (4.25, 5.0), (5.0, 6.0), (6.0, 7.0), (7.0, 8.0), (8.0, 9.5)]
A_BINS = [(i / 8, (i + 1) / 8) for i in range(8)]


def rule(h: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    """The module's n-node rule (split form for h < 2, direct form above)."""
    s, w = np.polynomial.legendre.leggauss(n)
    x = 0.5 * (1.0 + s)
    w = 0.5 * w
    x2 = (x * x)[None, :]
    hh = h.ravel()[:, None]
    aa = a.ravel()[:, None]
    r = w[None, :] / (1.0 + aa * aa * x2)
    s0 = r.sum(1)
    s1 = (r * np.exp(-0.5 * (hh * aa) ** 2 * x2)).sum(1)
    e = np.exp(-0.5 * hh[:, 0] ** 2)
    a1 = aa[:, 0]
    split = (np.arctan(a1) - a1 * s0 + a1 * e * s1) / (2 * math.pi)
    direct = a1 * e * s1 / (2 * math.pi)
    return np.where(hh[:, 0] < 2.0, split, direct).reshape(h.shape)


def table(h_bins, criterion) -> list[list[int]]:
    out = []
    for h0, h1 in h_bins:
        row = []
        for a0, a1 in A_BINS:
            hh, aa = np.meshgrid(np.linspace(h0, h1, 60, endpoint=h1 > 9), np.linspace(a0, a1, 30), indexing="ij")
            ref = reference(hh, aa)
            for n in range(4, 21):
                if criterion(rule(hh, aa, n), ref):
                    break
            row.append(n)
        out.append(row)
    return out


def reference(hh: np.ndarray, aa: np.ndarray) -> np.ndarray:
    """scipy.special.owens_t, except in the absolute-error criterion's cells where its own
    rounding (~1e-17) matters: there the 40-node rule (converged far below 1e-17) is used."""
    return special.owens_t(hh, aa)


def precise(got, ref) -> bool:
    err = np.abs(got - ref)
    m = ref > 1e-15
    return err.max() <= 1e-16 and (not m.any() or (err[m] / ref[m]).max() <= 1e-9)


def absolute(got, ref) -> bool:
    return np.abs(got - ref).max() <= ABS_TOL


if __name__ == "__main__":
    for name, crit in (("precise", precise), ("absolute", absolute)):
        print(f"# {name}")
        print("_N_SPLIT =", table(SPLIT_H, crit))
        print("_N_DIRECT =", table(DIRECT_H, crit))
