"""Learned motion primitives (MP-RBFN): OCP data set, network, training and inference.

Imports are lazy: ``from riskplan.primitives import load_model`` loads torch but not casadi,
``solve_min_jerk`` loads casadi but not torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "load_model": "riskplan.primitives.model",
    "MPRBFNModel": "riskplan.primitives.model",
    "OutOfDomainWarning": "riskplan.primitives.model",
    "solve_min_jerk": "riskplan.primitives.ocp",
    "OCPConfig": "riskplan.primitives.ocp",
    "OCPSolution": "riskplan.primitives.ocp",
    "Domain": "riskplan.primitives.domain",
    "DEFAULT_DOMAIN": "riskplan.primitives.domain",
    "hermite_baseline": "riskplan.primitives.polynomial",
    "quintic_primitive": "riskplan.primitives.polynomial",
    "quartic_primitive": "riskplan.primitives.polynomial",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'riskplan.primitives' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
