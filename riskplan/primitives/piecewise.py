"""Piecewise MP-RBFN: a mirror fold and speed bins, one MP-RBFN expert per bin.

The minimum-jerk OCP is exactly symmetric under the mirror ``(y, theta, delta) -> -(y, theta,
delta)`` (:func:`riskplan.primitives.domain.mirror`). With ``fold`` on, a start-frame query with
``yf < 0`` is mirrored onto ``yf >= 0``, the network predicts there and the prediction is mirrored
back, so the kernels only have to cover half the domain. The (folded) queries are then routed by
``v0`` to one of several experts, each an ordinary :class:`riskplan.primitives.network.MPRBFN`
trained on its own speed bin only. Every query passes through exactly one expert, so a query costs
what one expert costs; capacity grows with the number of experts.

Measured on the 401-shard data set (ridge fit only, K = 2048, rank 64, BENCHMARKS.md): folding
alone lowers the validation loss from 0.116 to 0.083; folding with four speed bins to 0.060.

Training data accounting: with ``fold`` on, a solution and its mirror image land on the same
folded point, so mirror copies add nothing and are not used; every training sample is a real OCP
solution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from riskplan.primitives.network import MPRBFN, N_STATE, FusedMPRBFN, NetworkConfig

#: Start-frame query columns [v0, delta0, xf, yf, thetaf] and state columns [x, y, v, delta, theta]
#: that the mirror negates.
_Q_MIRROR = (1, 3, 4)
_S_MIRROR = (1, 3, 4)


@dataclass(frozen=True)
class PiecewiseConfig:
    """Fold and speed bins of a piecewise MP-RBFN.

    Attributes
    ----------
    fold : bool
        Mirror queries with ``yf < 0`` onto ``yf >= 0`` (and the prediction back).
    v0_edges : tuple of float
        Inner edges [m/s] of the speed bins, increasing; expert ``i`` takes
        ``v0_edges[i-1] <= v0 < v0_edges[i]`` (open-ended first and last bins). Default: four
        bins of 7 m/s over the data set's [0, 28] m/s.
    """

    fold: bool = True
    v0_edges: tuple[float, ...] = (7.0, 14.0, 21.0)

    def __post_init__(self) -> None:
        e = tuple(float(x) for x in self.v0_edges)
        if any(b <= a for a, b in zip(e[:-1], e[1:], strict=True)):
            raise ValueError(f"v0_edges must be strictly increasing, got {self.v0_edges}")
        object.__setattr__(self, "v0_edges", e)

    @property
    def n_experts(self) -> int:
        return len(self.v0_edges) + 1

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PiecewiseConfig:
        return cls(fold=bool(d["fold"]), v0_edges=tuple(d["v0_edges"]))


def fold_queries(qe: torch.Tensor, fold: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 5) start-frame queries -> (folded queries (B, 5), flip mask (B,) bool)."""
    flip = qe[:, 3] < 0.0 if fold else torch.zeros(len(qe), dtype=torch.bool, device=qe.device)
    if not bool(flip.any()):
        return qe, flip
    sign = torch.ones(N_STATE, dtype=qe.dtype, device=qe.device)
    sign[list(_Q_MIRROR)] = -1.0
    return torch.where(flip[:, None], qe * sign, qe), flip


def expert_index(qf: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """(B,) expert of each (folded) query from its ``v0``."""
    return torch.bucketize(qf[:, 0].contiguous(), edges.to(qf.dtype), right=True)


class PiecewiseMPRBFN(nn.Module):
    """Fold, route by ``v0``, one :class:`MPRBFN` per speed bin (training / evaluation form).

    Parameters
    ----------
    cfg : NetworkConfig  of every expert
    pw : PiecewiseConfig
    """

    def __init__(self, cfg: NetworkConfig = NetworkConfig(), pw: PiecewiseConfig = PiecewiseConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.pw = pw
        self.experts = nn.ModuleList(MPRBFN(cfg) for _ in range(pw.n_experts))
        self.register_buffer("v0_edges", torch.tensor(pw.v0_edges, dtype=torch.float32))

    def flops_per_query(self) -> int:
        """Floating-point operations of one query (it passes through one expert)."""
        return self.experts[0].flops_per_query()

    def forward(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) [v0, delta0, xf, yf, thetaf] -> (B, N + 1, 5) [x, y, v, delta, theta]."""
        qf, flip = fold_queries(qe, self.pw.fold)
        idx = expert_index(qf, self.v0_edges)
        out = qe.new_empty(len(qe), self.cfg.n_steps + 1, N_STATE)
        for i, ex in enumerate(self.experts):
            rows = torch.nonzero(idx == i).squeeze(1)
            if rows.numel():
                out[rows] = ex(qf[rows])
        if bool(flip.any()):
            out[flip] = out[flip] * _state_sign(out.dtype)
        return out


def _state_sign(dtype: torch.dtype) -> torch.Tensor:
    s = torch.ones(N_STATE, dtype=dtype)
    s[list(_S_MIRROR)] = -1.0
    return s


class FusedPiecewiseMPRBFN:
    """Inference-only form of :class:`PiecewiseMPRBFN` (a :class:`FusedMPRBFN` per expert)."""

    def __init__(self, net: PiecewiseMPRBFN) -> None:
        self.cfg = net.cfg
        self.pw = net.pw
        self.experts = [FusedMPRBFN(ex) for ex in net.experts]
        self.edges = net.v0_edges.float().clone()
        self.n1 = net.cfg.n_steps + 1

    def state_major(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, 5, N + 1) float32, states [x, y, v, delta, theta] major."""
        qf, flip = fold_queries(qe, self.pw.fold)
        if len(self.experts) == 1:
            out = self.experts[0].state_major(qf)
        else:
            # one sort by expert, contiguous slices per expert, one scatter back
            idx = expert_index(qf, self.edges)
            order = torch.argsort(idx, stable=True)
            counts = torch.bincount(idx, minlength=len(self.experts)).tolist()
            qs = qf[order]
            parts, start = [], 0
            for ex, n in zip(self.experts, counts, strict=True):
                if n:
                    parts.append(ex.state_major(qs[start:start + n]))
                start += n
            out = torch.empty(len(qe), N_STATE, self.n1, dtype=torch.float32)
            out[order] = torch.cat(parts) if len(parts) > 1 else parts[0]
        if bool(flip.any()):
            sign = torch.where(flip[:, None], _state_sign(out.dtype), 1.0)
            out.mul_(sign[:, :, None])
        return out

    def __call__(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, N + 1, 5) float32."""
        return self.state_major(qe).transpose(1, 2)
