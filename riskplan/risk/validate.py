"""Cheap input checks; every failure is a ``ValueError`` that names the offending argument."""

from __future__ import annotations

import numpy as np

__all__ = [
    "as_array",
    "check_finite",
    "check_covariance",
    "check_size",
    "check_polygon",
    "broadcast_batch",
]

#: Relative tolerances: asymmetry |s12 - s21| <= SYM_TOL * sqrt(s11 s22), det >= -PSD_TOL * s11 s22.
SYM_TOL = 1e-9
PSD_TOL = 1e-10


def as_array(x: object, name: str, trailing: tuple[int, ...] = ()) -> np.ndarray:
    """``x`` as a float64 array whose last axes are ``trailing`` (shape check only)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not convertible to a float array ({exc})") from None
    nt = len(trailing)
    if a.ndim < nt or tuple(a.shape[a.ndim - nt:]) != trailing:
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, trailing))}), got {a.shape}")
    return a


def check_finite(a: np.ndarray, name: str) -> None:
    """Raise if ``a`` holds NaN or inf."""
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: contains NaN or inf")


def check_covariance(cov: np.ndarray, name: str) -> None:
    """Raise unless every (2, 2) block of ``cov`` is finite, symmetric and positive semi-definite.

    Tolerances (relative, for round-off): ``|s12 - s21| <= 1e-9 sqrt(s11 s22)`` and
    ``s11 s22 - s12 s21 >= -1e-10 s11 s22``; the diagonal must be ``>= 0``.
    """
    check_finite(cov, name)
    s11 = cov[..., 0, 0]
    s22 = cov[..., 1, 1]
    s12 = cov[..., 0, 1]
    s21 = cov[..., 1, 0]
    if (s11 < 0.0).any() or (s22 < 0.0).any():
        raise ValueError(f"{name}: negative variance on the diagonal (not positive semi-definite)")
    scale = s11 * s22
    if (np.abs(s12 - s21) > SYM_TOL * np.sqrt(scale)).any():
        raise ValueError(f"{name}: covariance is not symmetric")
    if (scale - s12 * s21 < -PSD_TOL * scale).any():
        raise ValueError(f"{name}: covariance is indefinite (not positive semi-definite)")


def check_size(size: np.ndarray, name: str) -> None:
    """Raise unless the (..., 2) lengths and widths are finite and non-negative."""
    check_finite(size, name)
    if (size < 0.0).any():
        raise ValueError(f"{name}: negative length or width")


def check_polygon(vertices: np.ndarray, name: str) -> np.ndarray:
    """Check a convex polygon (..., K, 2) and return it counter-clockwise.

    Raises if ``K < 3``, any vertex is not finite, or the polygon is not convex (repeated
    vertices and collinear vertices are allowed). Clockwise polygons are reversed.
    """
    check_finite(vertices, name)
    if vertices.shape[-2] < 3:
        raise ValueError(f"{name}: a polygon needs at least 3 vertices, got {vertices.shape[-2]}")
    e = np.roll(vertices, -1, axis=-2) - vertices
    cross = e[..., 0] * np.roll(e[..., 1], -1, axis=-1) - e[..., 1] * np.roll(e[..., 0], -1, axis=-1)
    scale = np.max(np.abs(vertices), axis=(-2, -1), keepdims=False) ** 2 + 1e-300
    tol = 1e-12 * scale[..., None]
    ccw = (cross >= -tol).all(axis=-1)
    cw = (cross <= tol).all(axis=-1)
    if not (ccw | cw).all():
        raise ValueError(f"{name}: polygon is not convex (or its vertices are not in boundary order)")
    area2 = np.sum(vertices[..., 0] * np.roll(vertices[..., 1], -1, axis=-1)
                   - vertices[..., 1] * np.roll(vertices[..., 0], -1, axis=-1), axis=-1)
    # a convex polygon with K >= 3 winds at most once; make the negative-area ones CCW
    if (area2 < 0.0).any():
        vertices = np.where((area2 < 0.0)[..., None, None], vertices[..., ::-1, :], vertices)
    return vertices


def broadcast_batch(shapes: dict[str, tuple[int, ...]]) -> tuple[int, ...]:
    """Broadcast the batch shapes of several arguments; raise naming the first one that fails."""
    out: tuple[int, ...] = ()
    seen: list[str] = []
    for name, shp in shapes.items():
        try:
            out = np.broadcast_shapes(out, shp)
        except ValueError:
            raise ValueError(
                f"{name}: batch shape {shp} does not broadcast with {', '.join(seen)} (batch {out})"
            ) from None
        seen.append(name)
    return out
