"""Which pair loop :func:`riskplan.risk.collision_probability` runs by default, chosen once at import.

Two loops compute the same probabilities within the error budget (``tests/risk/test_batched.py``:
within 1e-13 of each other at the default budget, 1e-14 with the precise rules):

* ``METHOD_BATCHED`` (:mod:`riskplan.risk.batched`): each block of pairs classifies its edges in one
  branch-free loop and evaluates every Owen's T quadrature of the block in bins across pairs. It
  relies on wide SIMD: on AVX-512 (machine F, Zen 5) it ran the wide-uncertainty batch at 5.4x
  the numpy closed form against 3.9x for the pair-by-pair loop (BENCHMARKS.md, session 26).
* ``METHOD_EXACT`` (:mod:`riskplan.risk.kernel`, pair by pair): on an AVX2 CPU without AVX-512
  (Zen 3, session 27) it is the faster one on every benchmark distribution, by 1.4x (wide
  uncertainty) to 3.4x (planning batch without pruning).

So the default is the batched loop where the CPU has AVX-512 (``avx512f`` in llvmlite's host
features, the CPU numba compiles for) and the pair-by-pair loop elsewhere. The choice depends on
the machine only, never on timing: on one machine every run gives the same bits. The environment
variable ``RISKPLAN_RISK_LOOP`` (``batched`` or ``pair``) overrides it, e.g. for the same bits on
machines of both kinds.
"""

from __future__ import annotations

import logging
import os

from .kernel import METHOD_BATCHED, METHOD_EXACT

ENV = "RISKPLAN_RISK_LOOP"
_NAMES = {"batched": METHOD_BATCHED, "pair": METHOD_EXACT}


def host_has_avx512() -> bool:
    """Whether the CPU numba compiles for has AVX-512 (``avx512f``)."""
    try:
        import llvmlite.binding as ll

        return bool(ll.get_host_cpu_features().get("avx512f", False))
    except (ImportError, RuntimeError, AttributeError):
        return False


def choose(env: str | None = None, avx512: bool | None = None) -> tuple[int, str]:
    """The default pair loop and why: ``(method, reason)``.

    Parameters
    ----------
    env : the value of ``RISKPLAN_RISK_LOOP`` (default: read from the environment); ``batched`` or
        ``pair``; anything else is ignored with one warning
    avx512 : whether the CPU has AVX-512 (default: :func:`host_has_avx512`)
    """
    value = (os.environ.get(ENV, "") if env is None else env).strip().lower()
    if value in _NAMES:
        return _NAMES[value], f"{value} ({ENV})"
    if value:
        logging.getLogger("riskplan").warning("%s=%r is neither 'batched' nor 'pair'; ignored", ENV, value)
    if host_has_avx512() if avx512 is None else avx512:
        return METHOD_BATCHED, "batched (the CPU has AVX-512)"
    return METHOD_EXACT, "pair (the CPU has no AVX-512)"


DEFAULT_METHOD, REASON = choose()
"""The loop of ``collision_probability`` / ``collision_probability_polygon`` without ``_method``."""
