"""Planner factory: explicit names to constructors (no class-path strings)."""

from __future__ import annotations

from collections.abc import Callable


def _follow():
    from riskplan.planning.reference_follower import ReferenceFollower

    return ReferenceFollower()


PLANNERS: dict[str, Callable[[], object]] = {"follow": _follow}
"""Planner names accepted by ``--planner``; other modules register theirs here."""


def register(name: str, factory: Callable[[], object]) -> None:
    PLANNERS[name] = factory


def planner_names() -> list[str]:
    _load_optional()
    return list(PLANNERS)


def _load_optional() -> None:
    """Register the planners that live in optional modules, when those modules exist."""
    import importlib

    for module in ("riskplan.planning.hybrid", "riskplan.planning.mpc_only", "riskplan.planning.frenetix_planner"):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise


def build_planner(name: str):
    """A fresh planner by name; ValueError for an unknown name."""
    _load_optional()
    try:
        factory = PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; choose from {', '.join(PLANNERS)}") from None
    return factory()
