"""Collision probability of two uncertain vehicles (exact closed form, approximations, Monte Carlo).

Public API
----------
collision_probability          exact, rectangles centred at their positions (fused numba kernel)
collision_probability_polygon  exact, general convex footprints (e.g. referenced at the rear axle)
collision_probability_max      exact, the largest over trailing axes, evaluating only the pairs that can hold it
trajectory_collision_probability / aggregate_steps   max over steps (P_c,zeta) or union 1 - prod(1 - p)
mahalanobis_distance, mahalanobis_probability        the ranking-style approximation (comparison)
gauss_legendre_probability     the published 21-node Gauss-Legendre edge quadrature (comparison)
monte_carlo_probability        sampling both poses + exact separating-axis overlap (validation)
owens_t                        the Owen's T implementation used by the kernel
rectangle_polygon, minkowski_collision_region       footprint helpers

Sign convention: with ``r = p_o - p_e`` (obstacle minus ego reference point) the collision region
is ``C = R(th_e) E (+) (-R(th_o) O)``. The design note's ``R(th_o) O (+) (-R(th_e) E)`` is the same
set mirrored, i.e. the region for ``p_e - p_o``; for footprints not centred on their reference
point (rear axle) only the first pairing is right for ``r = p_o - p_e`` (checked by Monte Carlo in
tests/risk/test_montecarlo.py).

This subpackage imports numba; ``import riskplan`` alone does not. Its numba cache is refreshed
when any of its sources changes (:mod:`riskplan.risk.cache_guard`).
"""

from .aggregate import aggregate_steps, trajectory_collision_probability
from .approx import gauss_legendre_probability, mahalanobis_distance, mahalanobis_probability
from .cache_guard import refresh as _refresh_cache
from .exact import DEFAULT_PRUNE_TOL, collision_probability, collision_probability_max, collision_probability_polygon
from .footprint import rectangle_polygon
from .minkowski import minkowski_collision_region
from .montecarlo import monte_carlo_probability, polygons_overlap
from .owens_t import owens_t
from .prepare import release_workspace

# numba loads and compiles lazily, at a kernel's first call: refreshing here comes before that
_refresh_cache()

__all__ = [
    "DEFAULT_PRUNE_TOL",
    "aggregate_steps",
    "collision_probability",
    "collision_probability_max",
    "collision_probability_polygon",
    "gauss_legendre_probability",
    "mahalanobis_distance",
    "mahalanobis_probability",
    "minkowski_collision_region",
    "monte_carlo_probability",
    "owens_t",
    "polygons_overlap",
    "release_workspace",
    "rectangle_polygon",
    "trajectory_collision_probability",
]
