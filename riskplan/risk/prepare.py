"""Turn broadcastable per-vehicle arguments into the struct-of-arrays tables of the pair kernel."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from statistics import NormalDist

import numba as nb
import numpy as np

from riskplan.sincos import sincos_into

from . import validate as V


@dataclass
class SideTable:
    """One side (ego or obstacle) of the batch, flattened over its own batch shape ``shape``.

    ``xy (n, 2)`` [m], ``cov (n, 3)`` = (s11, s12, s22) [m^2], ``vx, vy (n, K)`` footprint vertices
    rotated into world orientation, relative to the reference point [m], ``rad (n,)`` the largest
    vertex distance from the reference point [m].
    """

    shape: tuple[int, ...]
    xy: np.ndarray
    cov: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    rad: np.ndarray


_WORK = threading.local()


def _buffer(key: str, shape: tuple[int, ...]) -> np.ndarray:
    """A C-contiguous float64 array of ``shape`` from this thread's workspace (contents undefined).

    The tables of a batch are rebuilt at every call and consumed within it. Fresh arrays of that
    size come from ``mmap``, and the first touch of every page faults: on the wide batch of
    ``bench_risk.py`` (60,000 pairs, 13 MB of tables) that was 15 % of the call. So each thread
    keeps one buffer per table, grown when a batch needs more and reused after; the arrays handed
    out stay valid until the same thread's next call (:func:`release_workspace` frees them).
    """
    n = 1
    for d in shape:
        n *= int(d)
    pool = getattr(_WORK, "pool", None)
    if pool is None:
        pool = _WORK.pool = {}
    buf = pool.get(key)
    if buf is None or buf.size < n:
        buf = np.empty(max(n, 1))
        pool[key] = buf
    return buf[:n].reshape(shape)


def release_workspace() -> None:
    """Free this thread's table buffers (they are otherwise kept for the next call)."""
    _WORK.pool = {}


def _into(key: str, a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape`` as a C-contiguous float64 array: ``a`` itself (reshaped) when it
    already is one, else a copy in the workspace."""
    if a.shape == shape and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    out = _buffer(key, shape)
    out[...] = a
    return out


@nb.njit(cache=True, fastmath=False)
def _rotate_into(c: np.ndarray, s: np.ndarray, px: np.ndarray, py: np.ndarray, vx: np.ndarray,
                 vy: np.ndarray) -> None:
    """``(vx, vy)[i, k] = R(heading[i]) (px[k], py[k])`` with ``c, s = cos, sin(heading)``."""
    for i in range(c.shape[0]):
        ci = c[i]
        si = s[i]
        for j in range(px.shape[0]):
            vx[i, j] = ci * px[j] - si * py[j]
            vy[i, j] = si * px[j] + ci * py[j]


def side_table(prefix: str, xy: object, heading: object, cov: object, polygon: object,
               polygon_name: str, validate: bool, polygon_checked: bool = False) -> SideTable:
    """Validate (optionally) and flatten one vehicle's arguments. ``polygon`` is (..., K, 2).

    ``polygon_checked=True`` skips the polygon check (footprints built from validated sizes).
    """
    xy_a = V.as_array(xy, f"{prefix}_xy", (2,))
    hd_a = V.as_array(heading, f"{prefix}_heading")
    cov_a = V.as_array(cov, f"{prefix}_cov", (2, 2))
    poly = np.asarray(polygon, dtype=np.float64)
    if validate:
        V.check_finite(xy_a, f"{prefix}_xy")
        V.check_finite(hd_a, f"{prefix}_heading")
        V.check_covariance(cov_a, f"{prefix}_cov")
        if not polygon_checked:
            poly = V.check_polygon(poly, polygon_name)
    shape = V.broadcast_batch({
        f"{prefix}_xy": xy_a.shape[:-1],
        f"{prefix}_heading": hd_a.shape,
        f"{prefix}_cov": cov_a.shape[:-2],
        polygon_name: poly.shape[:-2],
    })
    n = int(np.prod(shape))
    k = poly.shape[-2]
    px = poly[..., 0]
    py = poly[..., 1]
    if poly.ndim == 2:
        # one footprint for all entries: rotate in a single compiled pass (no temporaries)
        hd_flat = _into(f"{prefix}.heading", hd_a, shape).reshape(n)
        vx = _buffer(f"{prefix}.vx", (n, k))
        vy = _buffer(f"{prefix}.vy", (n, k))
        # cos and sin in numpy-called compiled code (riskplan.sincos: vectorised; kept out of the
        # kernel so that numba's cache of this file does not depend on another package's file)
        c_h = _buffer(f"{prefix}.cos", (n,))
        s_h = _buffer(f"{prefix}.sin", (n,))
        sincos_into(hd_flat, c_h, s_h)
        _rotate_into(c_h, s_h, np.ascontiguousarray(px), np.ascontiguousarray(py), vx, vy)
        rad = _buffer(f"{prefix}.rad", (n,))
        rad[...] = np.sqrt(np.max(px * px + py * py))
    else:
        c = np.cos(hd_a)[..., None]
        s = np.sin(hd_a)[..., None]
        vx = _into(f"{prefix}.vx", c * px - s * py, shape + (k,)).reshape(n, k)
        vy = _into(f"{prefix}.vy", s * px + c * py, shape + (k,)).reshape(n, k)
        rad = _into(f"{prefix}.rad", np.sqrt(np.max(px * px + py * py, axis=-1)), shape).reshape(n)
    cov = _buffer(f"{prefix}.cov", shape + (3,))
    cov[..., 0] = cov_a[..., 0, 0]
    cov[..., 1] = 0.5 * (cov_a[..., 0, 1] + cov_a[..., 1, 0])
    cov[..., 2] = cov_a[..., 1, 1]
    return SideTable(
        shape=shape,
        xy=_into(f"{prefix}.xy", xy_a, shape + (2,)).reshape(n, 2),
        cov=cov.reshape(n, 3),
        vx=vx,
        vy=vy,
        rad=rad,
    )


def pair_layout(ego: SideTable, obs: SideTable) -> tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Broadcast batch shape and per-axis table strides (0 on broadcast axes) of the two sides."""
    try:
        shape = np.broadcast_shapes(ego.shape, obs.shape)
    except ValueError:
        raise ValueError(
            f"obs_*: obstacle batch shape {obs.shape} does not broadcast with the ego batch shape {ego.shape}"
        ) from None
    nd = len(shape)

    def strides(s: tuple[int, ...]) -> np.ndarray:
        s = (1,) * (nd - len(s)) + tuple(s)
        st = np.zeros(nd, dtype=np.int64)
        step = 1
        for ax in range(nd - 1, -1, -1):
            st[ax] = step if s[ax] > 1 else 0
            step *= s[ax]
        return st

    return shape, np.asarray(shape, dtype=np.int64), strides(ego.shape), strides(obs.shape)


def prune_sigmas(prune_tol: float) -> float:
    """Threshold ``x`` in standard deviations with ``Phi(-x) <= prune_tol`` (slightly conservative)."""
    if not 0.0 < prune_tol < 0.5:
        raise ValueError(f"prune_tol: must lie in (0, 0.5), got {prune_tol}")
    return -NormalDist().inv_cdf(prune_tol) * (1.0 + 1e-9)
