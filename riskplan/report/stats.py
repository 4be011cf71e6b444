"""Paired statistics of a benchmark: Wilson score intervals and exact McNemar tests.

Pure python (math only). Oracles: tests/bench/test_stats.py (scipy.stats.binomtest and hand-computed cases).
"""

from __future__ import annotations

import math
from collections import defaultdict
from itertools import combinations

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile."""


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %).

    Parameters
    ----------
    successes : count k (0 <= k <= n)
    n : trials

    Returns
    -------
    (low, high) in [0, 1]; (nan, nan) for n = 0
    """
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in 0..{n}, got {successes}")
    p = successes / n
    z2 = z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def exact_mcnemar(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value: binomial test of ``b`` vs ``c`` discordant pairs at p = 1/2.

    p = min(1, 2 * P[X <= min(b, c)]) with X ~ Binomial(b + c, 1/2); 1 when there are no discordant pairs.
    """
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    # sum of C(n, i) / 2^n for i <= k, in log space for large n
    logs = [math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) - n * math.log(2) for i in range(k + 1)]
    top = max(logs)
    tail = math.exp(top) * sum(math.exp(v - top) for v in logs)
    return min(1.0, 2.0 * tail)


def paired_tests(rows: list[dict], event) -> list[dict]:
    """Exact McNemar test for every pair of labels on a per-scenario binary outcome.

    Parameters
    ----------
    rows : labelled result rows (one per scenario and label)
    event : function row -> bool (e.g. collision)

    Returns
    -------
    one dict per label pair: a, b, n (scenarios both ran), a_rate, b_rate, only_a (event for a, not
    b), only_b, p (two-sided exact McNemar)
    """
    by = defaultdict(dict)
    for r in rows:
        by[r["label"]][r["scenario"]] = bool(event(r))
    labs = list(dict.fromkeys(r["label"] for r in rows))
    out = []
    for a, b in combinations(labs, 2):
        common = sorted(set(by[a]) & set(by[b]))
        only_a = sum(by[a][s] and not by[b][s] for s in common)
        only_b = sum(by[b][s] and not by[a][s] for s in common)
        n = len(common)
        out.append({"a": a, "b": b, "n": n, "only_a": only_a, "only_b": only_b,
                    "a_rate": sum(by[a][s] for s in common) / n if n else math.nan,
                    "b_rate": sum(by[b][s] for s in common) / n if n else math.nan,
                    "p": exact_mcnemar(only_a, only_b)})
    return out
