"""Loading and querying a trained MP-RBFN: ``load_model()`` and ``MPRBFNModel.predict``.

The checkpoint (a ``torch.save`` dictionary, default ``riskplan/data/mprbfn.pt``) is
self-describing: network configuration (with the fold and speed bins of a piecewise network,
:mod:`riskplan.primitives.piecewise`), parameters, normalisation, the training domain
(:class:`riskplan.primitives.domain.Domain`), the data set it was trained on (count, hash,
generation statistics) and the held-out metrics.
"""

from __future__ import annotations

import contextlib
import hashlib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numba as nb
import numpy as np

from riskplan.primitives.domain import Domain

CHECKPOINT_FORMAT = 1
DEFAULT_CHECKPOINT = "mprbfn.pt"


class OutOfDomainWarning(UserWarning):
    """Some queries lie outside the training domain of the network."""


def default_checkpoint_path() -> Path:
    """Path of the checkpoint shipped with the package."""
    return Path(str(resources.files("riskplan") / "data" / DEFAULT_CHECKPOINT))


#: Default torch threads of :meth:`MPRBFNModel.predict`: one. A batch of a few thousand queries is
#: too small to gain from a second thread, and with OpenMP's spinning threads on a busy machine
#: two threads were up to 15x slower than one (2000 queries: 574 ms vs 37 ms, issue 14).
DEFAULT_THREADS = 1


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)`` and restore the previous count after it.

    ``None`` leaves torch's setting alone. Nothing is called when the count is already ``n`` (the
    planner sets one thread for its process), so the guard costs a ``get_num_threads`` call.
    """
    import torch

    if n is None:
        yield
        return
    before = torch.get_num_threads()
    if before == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _check_threads(threads: int | None) -> int | None:
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads: expected a positive integer or None, got {threads!r}")
    return int(threads)


def _validate_q(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 8:
        raise ValueError(f"q must have shape (N, 8) [x0, y0, theta0, v0, delta0, xf, yf, thetaf], "
                         f"got {q.shape}")
    if not np.isfinite(q).all():
        bad = int((~np.isfinite(q)).any(1).sum())
        raise ValueError(f"q has {bad} rows with NaN or inf")
    return q


def to_start_frame(q: np.ndarray) -> np.ndarray:
    """(N, 8) queries -> (N, 5) [v0, delta0, xf, yf, thetaf] with the goal in the start frame."""
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    dx, dy = q[:, 5] - q[:, 0], q[:, 6] - q[:, 1]
    dth = np.angle(np.exp(1j * (q[:, 7] - q[:, 2])))  # wrapped to [-pi, pi]: thetaf + 2 pi is thetaf
    return np.stack([q[:, 3], q[:, 4], c * dx + s * dy, -s * dx + c * dy, dth], 1)


@nb.njit(cache=True)
def _global_states(sm: np.ndarray, q: np.ndarray, c: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """``out (N, T, 5)`` float64 = :func:`from_start_frame` of the state-major float32 network
    output ``sm (N, 5, T)`` (the transposed copy and the rigid transformation in one pass, the
    same operations in the same order); ``c, s (N,)`` = cos, sin of ``q[:, 2]``."""
    for b in range(sm.shape[0]):
        x0 = q[b, 0]
        y0 = q[b, 1]
        th0 = q[b, 2]
        cb = c[b]
        sb = s[b]
        for k in range(sm.shape[2]):
            x = np.float64(sm[b, 0, k])
            y = np.float64(sm[b, 1, k])
            out[b, k, 0] = x0 + cb * x - sb * y
            out[b, k, 1] = y0 + sb * x + cb * y
            out[b, k, 2] = sm[b, 2, k]
            out[b, k, 3] = sm[b, 3, k]
            out[b, k, 4] = np.float64(sm[b, 4, k]) + th0


def from_start_frame(states: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rigid transformation of start-frame states (N, T, 5) back to the frame of ``q`` (in place)."""
    c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
    x, y = states[..., 0].copy(), states[..., 1]
    states[..., 0] = q[:, 0:1] + c * x - s * y
    states[..., 1] = q[:, 1:2] + s * x + c * y
    states[..., 4] += q[:, 2:3]
    return states


OUTPUT_SPEED_TOL = 0.5
"""Slack [m/s] on v_min / v_max of :func:`within_limits` (predictions are approximations)."""
OUTPUT_STEERING_TOL = 0.05
"""Slack [rad] on |delta| <= delta_max of :func:`within_limits`."""


def within_limits(states: np.ndarray, params=None, speed_tol: float = OUTPUT_SPEED_TOL,
                  steering_tol: float = OUTPUT_STEERING_TOL) -> np.ndarray:
    """Which predicted trajectories respect the vehicle limits (a cheap check of the network output).

    A query inside the training domain can still get an output that breaks the limits (the network
    extrapolates badly near the domain's edges: |delta| of several rad, negative speeds); planners
    must drop those.

    Parameters
    ----------
    states : (N, T, 5) [x, y, v, delta, theta] [m, m, m/s, rad, rad]
    params : VehicleParams (default BMW 320i)
    speed_tol, steering_tol : slack on the speed bounds [m/s] and the steering bound [rad]

    Returns
    -------
    (N,) bool: finite, ``v_min - speed_tol <= v <= v_max + speed_tol`` and
    ``|delta| <= delta_max + steering_tol`` at every step
    """
    from riskplan.vehicle.params import BMW_320I

    p = params or BMW_320I
    v, delta = states[..., 2], states[..., 3]
    ok = np.isfinite(states).all(axis=(-1, -2))
    ok &= ((v >= p.v_min - speed_tol) & (v <= p.v_max + speed_tol)).all(-1)
    ok &= (np.abs(delta) <= p.delta_max + steering_tol).all(-1)
    return ok


@dataclass
class Prediction:
    """States and the in-domain mask of a :meth:`MPRBFNModel.predict` call."""

    states: np.ndarray
    in_domain: np.ndarray


class MPRBFNModel:
    """A trained MP-RBFN ready for inference.

    Attributes
    ----------
    net : riskplan.primitives.network.MPRBFN or riskplan.primitives.piecewise.PiecewiseMPRBFN
        (float32, eval mode)
    domain : Domain  the training domain (stored in the checkpoint)
    meta : dict  everything else the checkpoint holds (data set, metrics, training)
    last_in_domain : ndarray of bool or None  mask of the last :meth:`predict` call
    threads : int or None  torch threads of every :meth:`predict` call (default 1): set for the
        call and restored after it (:func:`torch_threads`); None uses whatever torch is set to
    """

    def __init__(self, net, domain: Domain, meta: dict, threads: int | None = DEFAULT_THREADS) -> None:
        from riskplan.primitives.network import FusedMPRBFN
        from riskplan.primitives.piecewise import FusedPiecewiseMPRBFN, PiecewiseMPRBFN

        self.net = net.float().eval()
        self.domain = domain
        self.meta = meta
        self._fused = (FusedPiecewiseMPRBFN(self.net) if isinstance(self.net, PiecewiseMPRBFN)
                       else FusedMPRBFN(self.net))
        self.last_in_domain: np.ndarray | None = None
        self.last_within_limits: np.ndarray | None = None
        self.threads = _check_threads(threads)

    @property
    def n_steps(self) -> int:
        return self.net.cfg.n_steps

    @property
    def dt(self) -> float:
        return self.net.cfg.horizon / self.net.cfg.n_steps

    def in_domain(self, q) -> np.ndarray:
        """(N,) bool: which queries lie in the training domain (checked in the start frame)."""
        q = _validate_q(q)
        qe = to_start_frame(q)
        z = np.zeros(len(q))
        return self.domain.contains(np.stack([z, z, z, *qe.T], 1))

    def predict(self, q, out_of_domain: str = "warn", return_mask: bool = False):
        """Trajectories for a batch of queries.

        Parameters
        ----------
        q : (N, 8) or (8,) [x0, y0, theta0, v0, delta0, xf, yf, thetaf] [m, m, rad, m/s, rad, m, m, rad]
        out_of_domain : what to do with queries outside the training domain: "warn" (default;
            an :class:`OutOfDomainWarning` with their count, predictions still returned),
            "nan" (their rows are NaN and the network is not run for them), "raise" (ValueError) or "ignore" (mask only)
        return_mask : also return the validity mask: in the training domain AND the output within
            the vehicle limits (:func:`within_limits`); planners drop the rest

        Returns
        -------
        (N, 31, 5) float64 [x, y, v, delta, theta] at t = 0, 0.1, ..., 3 s in the frame of ``q``
        (and the (N,) bool validity mask if ``return_mask``); the in-domain mask of the last call is
        kept in :attr:`last_in_domain`, its limit check (return_mask only) in :attr:`last_within_limits`.

        Notes
        -----
        Runs on :attr:`threads` torch threads (default 1, chosen at :func:`load_model`), whatever
        the process's torch setting, which is restored afterwards. The matrix products run on
        oneDNN (:mod:`riskplan.primitives.gemm`; ``RISKPLAN_GEMM=addmm`` selects MKL). 2000
        queries take 7.4-7.7 ms on one core of the AMD EPYC with AVX-512 (13.1-13.8 ms with MKL's
        products and the row-wise baseline of before; BENCHMARKS.md, session 24).
        """
        import torch

        if out_of_domain not in ("warn", "nan", "raise", "ignore"):
            raise ValueError(f"out_of_domain must be warn, nan, raise or ignore, got {out_of_domain!r}")
        q = _validate_q(q)
        qe = to_start_frame(q)
        z = np.zeros(len(q))
        mask = self.domain.contains(np.stack([z, z, z, *qe.T], 1))
        self.last_in_domain = mask
        n_out = int((~mask).sum())
        if n_out:
            msg = f"{n_out} of {len(q)} MP-RBFN queries are outside the training domain"
            if out_of_domain == "raise":
                raise ValueError(msg)
            if out_of_domain == "warn":
                warnings.warn(msg, OutOfDomainWarning, stacklevel=2)
        # with "nan" the rows outside the domain are not computed at all (the planner's case)
        rows = np.flatnonzero(mask) if n_out and out_of_domain == "nan" else None
        qr, qer = (q, qe) if rows is None else (q[rows], qe[rows])
        out = np.empty((len(q), self.n_steps + 1, 5))
        if len(qr):
            with torch_threads(self.threads), torch.inference_mode():
                sm = self._fused.state_major(torch.from_numpy(qer.astype(np.float32))).numpy()
            dst = out if rows is None else np.empty((len(qr), sm.shape[2], sm.shape[1]))
            if np.any(qr[:, :3]):
                # float32 -> float64, transposed and moved to the frame of q, in one compiled pass
                _global_states(sm, qr, np.cos(qr[:, 2]), np.sin(qr[:, 2]), dst)
            else:
                dst[...] = sm.transpose(0, 2, 1)  # float32 -> float64 in the same pass
            if rows is not None:
                out[rows] = dst
        if rows is not None:
            out[~mask] = np.nan
        if return_mask:
            self.last_within_limits = within_limits(out, self.domain.vehicle)
            return out, mask & self.last_within_limits
        return out

    def predict_start_frame_f32(self, qe):
        """Lean path for benchmarks: (N, 5) float32 torch tensor -> (N, 31, 5) float32 tensor
        (on :attr:`threads` torch threads, as :meth:`predict`)."""
        import torch

        with torch_threads(self.threads), torch.inference_mode():
            return self._fused(qe)


def save_checkpoint(path: str | Path, net, domain: Domain, meta: dict) -> str:
    """Write a self-describing checkpoint; returns its sha256."""
    import torch

    state = {k: v.detach().cpu().float().clone() for k, v in net.state_dict().items()}
    pw = getattr(net, "pw", None)
    if pw is not None:
        meta = dict(meta, piecewise=pw.to_dict())
    blob = dict(format=CHECKPOINT_FORMAT, kind="MP-RBFN", network_config=net.cfg.to_dict(),
                state_dict=state, domain=domain.to_dict(),
                state_names=("x", "y", "v", "delta", "theta"),
                query_names=("x0", "y0", "theta0", "v0", "delta0", "xf", "yf", "thetaf"),
                dt=net.cfg.horizon / net.cfg.n_steps, horizon=net.cfg.horizon, **meta)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_model(path: str | Path | None = None, threads: int | None = DEFAULT_THREADS) -> MPRBFNModel:
    """Load an MP-RBFN checkpoint (default: the one shipped in ``riskplan/data``).

    Parameters
    ----------
    path : checkpoint file; None: the shipped one
    threads : torch threads of each :meth:`MPRBFNModel.predict` call (default 1). The count is set
        for the call and the previous one restored after it, so the model never runs on torch's
        default (all cores) by accident and leaves the rest of the process alone; ``None`` uses
        the process's setting as it is.

    Returns
    -------
    MPRBFNModel

    Raises
    ------
    ValueError  for a bad ``threads`` or a file that is not an MP-RBFN checkpoint
    """
    threads = _check_threads(threads)
    import torch

    from riskplan.primitives.network import MPRBFN, NetworkConfig
    from riskplan.primitives.piecewise import PiecewiseConfig, PiecewiseMPRBFN

    path = Path(path) if path is not None else default_checkpoint_path()
    if not path.exists():
        raise FileNotFoundError(f"MP-RBFN checkpoint {path} not found")
    blob = torch.load(path, map_location="cpu", weights_only=False)
    if blob.get("kind") != "MP-RBFN" or blob.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not an MP-RBFN checkpoint of format {CHECKPOINT_FORMAT}")
    cfg = NetworkConfig.from_dict(blob["network_config"])
    pw = blob.get("piecewise")   # absent: one MP-RBFN over the whole domain
    net = MPRBFN(cfg) if pw is None else PiecewiseMPRBFN(cfg, PiecewiseConfig.from_dict(pw))
    net.load_state_dict(blob["state_dict"])
    meta = {k: v for k, v in blob.items() if k not in ("state_dict",)}
    return MPRBFNModel(net, Domain.from_dict(blob["domain"]), meta, threads=threads)


def trajectory_errors(pred: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
    """Point-wise errors (M, T) between predicted and reference states (M, T, 5).

    Returns
    -------
    dict: position [m], heading [rad, wrapped], velocity [m/s], steering [rad] (absolute)
    """
    d = pred - ref
    return dict(position=np.hypot(d[..., 0], d[..., 1]),
                heading=np.abs(np.angle(np.exp(1j * d[..., 4]))),
                velocity=np.abs(d[..., 2]), steering=np.abs(d[..., 3]))


def error_summary(pred: np.ndarray, ref: np.ndarray) -> dict[str, dict[str, float]]:
    """Mean, p95 and max of each error over all (trajectory, step) points, plus the p95 of the
    per-trajectory maximum position error."""
    out = {}
    for k, e in trajectory_errors(pred, ref).items():
        out[k] = dict(mean=float(e.mean()), p95=float(np.percentile(e, 95)), max=float(e.max()))
    pe = trajectory_errors(pred, ref)["position"].max(1)
    out["position"]["traj_max_p95"] = float(np.percentile(pe, 95))
    out["n"] = int(len(pred))
    return out


def binned_summary(pred: np.ndarray, ref: np.ndarray, v0: np.ndarray,
                   edges=(0.0, 5.0, 10.0, 15.0, 20.0, 28.0001)) -> list[dict]:
    """:func:`error_summary` per v0 bin [m/s]."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (v0 >= lo) & (v0 < hi)
        if m.any():
            rows.append(dict(v0_lo=lo, v0_hi=min(hi, 28.0), **error_summary(pred[m], ref[m])))
    return rows
