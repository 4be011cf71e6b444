"""MP-RBFN in PyTorch (paper eq. of Sec. "Network Architecture").

``zeta = baseline(q) + S * (W^T phi(q) + b)``, ``phi_k = exp(-(eps_k (z_k - c_k))^2)``,
``z = Z q_n``: a latent linear projection of the normalised query ``q_n``, K Gaussian kernels
with learned centres ``c`` and shape factors ``eps`` (one per latent unit, as the MP-RBFN
reference), a linear output layer ``W`` (plus a bias, which the ridge initialisation gets for
free) and a per-output scale ``S`` (the residual's standard deviation). The output layer may be
factorised, ``W = U V`` with ``U`` (K, r) and ``V`` (r, 155): the normalised residual trajectories
have a low effective rank (rank 48 leaves 1.4e-5 of their variance unexplained), so K = 2048 kernels
with a rank-64 output cost about the same per query as K = 1024 with a full ``W`` while halving
the loss (measured, BENCHMARKS.md); ``rank = 0`` is the paper's full output layer. The network learns the
residual to an analytic baseline, the cubic Hermite curve through the boundary poses travelled
with the minimum-jerk distance profile (:func:`riskplan.primitives.polynomial.hermite_baseline`;
the reference uses linear ramps, which are about twice as far from the OCP solutions).

The network's input is the query in the start frame, ``[v0, delta0, xf, yf, thetaf]``: the
start pose ``(x0, y0, theta0)`` is removed by a rigid transformation before the network and put
back after it (:mod:`riskplan.primitives.model`), which is exact for the OCP and spares Z three
columns that would multiply zeros.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from riskplan.primitives.activations import FLOOR, activations_into
from riskplan.primitives.baseline_kernel import add_baseline_into
from riskplan.primitives.gemm import linear
from riskplan.primitives.polynomial import min_jerk_profile_basis

N_IN = 5
EXP_FLOOR = FLOOR
"""Kernel arguments are clamped at -80 (exp(-80) ~ 2e-35) so that float32 never computes
denormal numbers, which are ten times slower on x86."""
N_STATE = 5
INFERENCE_BLOCK = 256
"""Queries per block in :meth:`FusedMPRBFN.residual_into`: 256 x 2048 float32 activations are
2 MB, the L2 cache of one core here."""
LOSS_WEIGHTS = (0.5, 0.5, 1.0, 1.0, 100.0)
"""Weights of the per-state MSE in [x, y, v, delta, theta] order: the reference's
``MSE(x, y) + MSE(v) + MSE(delta) + 100 MSE(theta)`` (MSE(x, y) averages x and y)."""


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of MP-RBFN.

    Attributes
    ----------
    n_kernels : int
        K, number of Gaussian kernels / latent units (paper and reference: 1024; 2048 here, with
        a factorised output layer of the same inference cost, see ``rank``).
    rank : int
        Rank r of the factorised output layer ``W = U V`` (0: the paper's full ``W`` (K, 155)).
    horizon : float
        T [s] (paper: 3 s).
    n_steps : int
        N intervals (paper: dt = 0.1 s, 31 states).
    wheelbase : float
        l_wb [m] of the baseline's steering angle (BMW 320i).
    delta_max : float
        Steering limit [rad] of the baseline (BMW 320i, drivability checker).
    v_max : float
        Speed limit [m/s] of the baseline (paper table).
    """

    n_kernels: int = 2048
    rank: int = 64
    horizon: float = 3.0
    n_steps: int = 30
    wheelbase: float = 2.5788
    delta_max: float = 0.910
    v_max: float = 28.0

    def __post_init__(self) -> None:
        n_out = (self.n_steps + 1) * N_STATE
        if self.n_kernels <= 0 or not 0 <= self.rank <= n_out:
            raise ValueError(f"n_kernels must be positive and 0 <= rank <= {n_out}, "
                             f"got n_kernels={self.n_kernels}, rank={self.rank}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> NetworkConfig:
        """Inverse of :meth:`to_dict`; checkpoints written before ``rank`` existed have a full W."""
        d = dict(d)
        d.setdefault("rank", 0)
        return cls(**d)


def baseline_components(qe: torch.Tensor, bv: torch.Tensor, bl: torch.Tensor, wheelbase: float,
                        delta_max: float, v_max: float) -> tuple[torch.Tensor, ...]:
    """Torch twin of :func:`riskplan.primitives.polynomial.hermite_baseline`, per state.

    Written without ``where``, ``cummax`` and ``stack`` (slow on small CPU tensors): the
    degenerate cases (zero chord, zero tangent) come out right from the formulas themselves.

    Parameters
    ----------
    qe : (B, 5) [v0, delta0, xf, yf, thetaf] in the start frame
    bv, bl : (2, N + 1) minimum-jerk profile basis

    Returns
    -------
    x, y, v, delta, theta : each (B, N + 1)
    """
    v0, d0, xf, yf, thf = (qe[:, i: i + 1] for i in range(5))
    chord = torch.sqrt(xf * xf + yf * yf)
    phi = torch.atan2(yf, xf)                      # atan2(0, 0) = 0
    length = chord * (1.0 + (phi * phi + (thf - phi) ** 2) / 12.0)
    s = torch.addcmul(v0 * bv[0], length, bl[0])
    v = torch.addcmul(v0 * bv[1], length, bl[1]).clamp_(0.0, v_max)
    n1 = bv.shape[1]
    t = torch.linspace(0.0, 1.0, n1, dtype=qe.dtype, device=qe.device)[None, :]
    zero = (length <= 1e-9).to(qe.dtype)
    u = (s / length.clamp(min=1e-9)).clamp_(0.0, 1.0) * (1.0 - zero) + t * zero
    # Hermite curve P(u) = h10 d T0 + h01 Pf + h11 d Tf with T0 = (1, 0), Tf = (cos thf, sin thf)
    ax, ay = chord * torch.cos(thf), chord * torch.sin(thf)
    u2 = u * u
    h01 = u2 * (3.0 - 2.0 * u)
    h11 = u2 * (u - 1.0)
    h10 = u - u2 + h11                              # u^3 - 2u^2 + u
    x = h10 * chord + h01 * xf + h11 * ax
    y = h01 * yf + h11 * ay
    g01 = 6.0 * (u - u2)
    g11 = 3.0 * u2 - 2.0 * u
    g10 = g11 - 2.0 * u + 1.0                       # 3u^2 - 4u + 1
    dx = g10 * chord + g01 * xf + g11 * ax
    dy = g01 * yf + g11 * ay
    e01 = 6.0 - 12.0 * u
    e11 = 6.0 * u - 2.0
    e10 = e11 - 2.0
    ddx = e10 * chord + e01 * xf + e11 * ax
    ddy = e01 * yf + e11 * ay
    theta = torch.atan2(dy, dx)
    lin = thf * u
    theta = theta + (2.0 * math.pi) * torch.round((lin - theta) / (2.0 * math.pi))
    theta[:, :1] = 0.0
    theta[:, -1:] = thf
    sp2 = (dx * dx + dy * dy).clamp_(min=1e-12)
    kappa = (dx * ddy - dy * ddx) / (sp2 * torch.sqrt(sp2))
    delta = torch.atan(wheelbase * kappa)
    delta = torch.addcmul(delta, d0 - delta[:, :1], 1.0 - t).clamp_(-delta_max, delta_max)
    return x, y, v, delta, theta


def baseline_torch(qe: torch.Tensor, bv: torch.Tensor, bl: torch.Tensor, horizon: float,
                   wheelbase: float, delta_max: float, v_max: float) -> torch.Tensor:
    """(B, 5) start-frame queries -> (B, N + 1, 5) baseline (see :func:`baseline_components`)."""
    return torch.stack(baseline_components(qe, bv, bl, wheelbase, delta_max, v_max), -1)


class MPRBFN(nn.Module):
    """MP-RBFN: latent projection, Gaussian kernels, linear output, Hermite baseline.

    Parameters
    ----------
    cfg : NetworkConfig

    Buffers ``in_mean``, ``in_std`` (5,) normalise the start-frame query; ``out_scale``
    (155,) scales the output layer to metres, m/s and radians.
    """

    def __init__(self, cfg: NetworkConfig = NetworkConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        k, n_out = cfg.n_kernels, (cfg.n_steps + 1) * N_STATE
        self.Z = nn.Parameter(torch.randn(k, N_IN) / np.sqrt(N_IN))
        self.c = nn.Parameter(torch.zeros(k))
        self.eps = nn.Parameter(torch.ones(k))
        if cfg.rank:
            self.U = nn.Parameter(torch.zeros(k, cfg.rank))
            self.V = nn.Parameter(torch.zeros(cfg.rank, n_out))
        else:
            self.W = nn.Parameter(torch.zeros(k, n_out))
        self.b = nn.Parameter(torch.zeros(n_out))
        self.register_buffer("in_mean", torch.zeros(N_IN))
        self.register_buffer("in_std", torch.ones(N_IN))
        self.register_buffer("out_scale", torch.ones(n_out))
        bv, bl = min_jerk_profile_basis(cfg.horizon, cfg.n_steps)
        self.register_buffer("bv", torch.tensor(bv, dtype=torch.float32))
        self.register_buffer("bl", torch.tensor(bl, dtype=torch.float32))

    @property
    def n_out(self) -> int:
        return self.b.shape[0]

    def head(self, phi: torch.Tensor) -> torch.Tensor:
        """Output layer on kernel activations: (B, K) -> (B, n_out) normalised residual."""
        if self.cfg.rank:
            return torch.addmm(self.b, phi @ self.U, self.V)
        return torch.addmm(self.b, phi, self.W)

    def flops_per_query(self) -> int:
        """Floating-point operations of the two matrix products for one query."""
        k, r = self.cfg.n_kernels, self.cfg.rank
        return 2 * (k * N_IN + (k * r + r * self.n_out if r else k * self.n_out))

    def baseline(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) start-frame queries -> (B, N + 1, 5) Hermite baseline."""
        return baseline_torch(qe, self.bv.to(qe.dtype), self.bl.to(qe.dtype), self.cfg.horizon,
                              self.cfg.wheelbase, self.cfg.delta_max, self.cfg.v_max)

    def features(self, qe: torch.Tensor) -> torch.Tensor:
        """Kernel activations phi (B, K) of start-frame queries qe (B, 5)."""
        z = ((qe - self.in_mean) / self.in_std) @ self.Z.T
        r = self.eps * (z - self.c)
        # exp(-80) ~ 2e-35: clamping keeps float32 results out of the (very slow) denormal range
        return torch.exp(torch.clamp(-r * r, min=-EXP_FLOOR))

    def residual(self, qe: torch.Tensor) -> torch.Tensor:
        """Network part (B, N + 1, 5) in physical units."""
        out = self.head(self.features(qe)) * self.out_scale
        return out.view(-1, self.cfg.n_steps + 1, N_STATE)

    def forward(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) [v0, delta0, xf, yf, thetaf] -> (B, N + 1, 5) [x, y, v, delta, theta]."""
        return self.baseline(qe) + self.residual(qe)


class FusedMPRBFN:
    """Inference-only form of :class:`MPRBFN`: normalisation, Z, c and eps fused into one affine
    map ``r = qe A + a`` (so ``phi = exp(-r^2)``), the output scale folded into ``W`` (or ``V``)
    and ``b`` whose columns are reordered state-major (5 blocks of N + 1) so that the baseline is
    added block by block; the output layer is kept transposed (``U_t``, ``W_t``); float32, no
    autograd.
    """

    def __init__(self, net: MPRBFN) -> None:
        n1 = net.cfg.n_steps + 1
        with torch.no_grad():
            Zs = net.Z / net.in_std[None, :]                                   # (K, 5)
            self.A = (Zs.T * net.eps[None, :]).contiguous().float()           # (5, K)
            self.a = (net.eps * (-(net.in_mean @ Zs.T) - net.c)).contiguous().float()  # (K,)
            W = (net.V if net.cfg.rank else net.W) * net.out_scale[None, :]
            k = W.shape[0]
            W = W.view(k, n1, N_STATE).permute(0, 2, 1).reshape(k, -1)
            # the output layer stored transposed, (out, in): the layout of
            # :func:`riskplan.primitives.gemm.linear`
            self.U_t = net.U.T.contiguous().float() if net.cfg.rank else None     # (r, K)
            self.W_t = W.T.contiguous().float()                                    # (155, r or K)
            self.b = (net.b * net.out_scale).view(n1, N_STATE).T.reshape(-1).contiguous().float()
            self.bv, self.bl = net.bv.float(), net.bl.float()
        self._A_np = np.ascontiguousarray(self.A.numpy())  # the same memory, for the compiled pass
        self._a_np = np.ascontiguousarray(self.a.numpy())
        self._bv_np = np.ascontiguousarray(self.bv.numpy())
        self._bl_np = np.ascontiguousarray(self.bl.numpy())
        self._t_np = torch.linspace(0.0, 1.0, n1, dtype=torch.float32).numpy()
        self.cfg = net.cfg
        self.n1 = n1

    def residual_into(self, qe: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """Network part of (B, 5) float32 queries written into ``out`` (B, 5 (N + 1)) float32,
        state-major, in physical units (no baseline); returns ``out``.

        Blocks of :data:`INFERENCE_BLOCK` queries at a time, so that the (block, K) kernel
        activations stay in the core's L2 cache between the compiled activation pass
        (:func:`riskplan.primitives.activations.activations_into`: affine map and ``exp`` in one
        pass, 2.6x the four torch passes it replaced) and the output products (for 2000 queries
        the whole (B, K) array is 16 MB). The products run on
        :func:`riskplan.primitives.gemm.linear` (oneDNN where torch has it: on the AMD machines here
        2.5-5 times MKL's float32 rate).
        """
        qn = np.ascontiguousarray(qe.detach().numpy(), dtype=np.float32)
        phi_all = np.empty((min(len(qn), INFERENCE_BLOCK), self.A.shape[1]), dtype=np.float32)
        for a in range(0, len(qn), INFERENCE_BLOCK):
            q = qn[a:a + INFERENCE_BLOCK]
            phi = phi_all[:len(q)]
            activations_into(q, self._A_np, self._a_np, phi)  # phi = exp(-min(r^2, 80)), r = q A + a
            r = torch.from_numpy(phi)
            if self.U_t is not None:
                r = linear(r, self.U_t)
            out[a:a + INFERENCE_BLOCK] = linear(r, self.W_t, self.b)
        return out

    def add_baseline(self, qe: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """Add the Hermite baseline of ``qe`` (B, 5) to ``out`` (B, 5, N + 1) in place.

        One compiled pass (:func:`riskplan.primitives.baseline_kernel.add_baseline_into`, 3.5
        against 7.5 ms for 2000 queries); the torch form :func:`baseline_components` where ``out``
        is not a contiguous float32 CPU tensor."""
        if out.dtype == torch.float32 and out.is_contiguous() and out.device.type == "cpu":
            add_baseline_into(np.ascontiguousarray(qe.detach().numpy(), dtype=np.float32), self._bv_np, self._bl_np,
                              self._t_np, self.cfg.wheelbase, self.cfg.delta_max, self.cfg.v_max, out.numpy())
            return out
        comps = baseline_components(qe, self.bv, self.bl, self.cfg.wheelbase, self.cfg.delta_max,
                                    self.cfg.v_max)
        for i, c in enumerate(comps):
            out[:, i].add_(c)
        return out

    def state_major(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, 5, N + 1) float32, states [x, y, v, delta, theta] major."""
        out = torch.empty(len(qe), N_STATE * self.n1, dtype=torch.float32)
        self.residual_into(qe, out)
        return self.add_baseline(qe, out.view(-1, N_STATE, self.n1))

    def __call__(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, N + 1, 5) float32 (a transposed view of :meth:`state_major`)."""
        return self.state_major(qe).transpose(1, 2)
