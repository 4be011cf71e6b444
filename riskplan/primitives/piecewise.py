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
On the full data set eight bins beat four under ridge only, but lose to four after AdamW
(``benchmarks/results/primitives.md``), so the default is four bins of 7 m/s.

Training data accounting: with ``fold`` on, a solution and its mirror image land on the same
folded point, so mirror copies add nothing and are not used; every training sample is a real OCP
solution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from riskplan.primitives.network import MPRBFN, N_STATE, FusedMPRBFN, NetworkConfig

#: Columns the mirror negates, the same in both layouts: start-frame queries [v0, delta0, xf, yf,
#: thetaf] (delta0, yf, thetaf) and states [x, y, v, delta, theta] (y, delta, theta).
_MIRRORED = (1, 3, 4)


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


def _mirror_sign(dtype: torch.dtype) -> torch.Tensor:
    """(5,) +-1: the sign of each query / state column under the mirror."""
    s = torch.ones(N_STATE, dtype=dtype)
    s[list(_MIRRORED)] = -1.0
    return s


def fold_queries(qe: torch.Tensor, fold: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 5) start-frame queries -> (folded queries (B, 5), flip mask (B,) bool)."""
    flip = qe[:, 3] < 0.0 if fold else torch.zeros(len(qe), dtype=torch.bool, device=qe.device)
    if not bool(flip.any()):
        return qe, flip
    return torch.where(flip[:, None], qe * _mirror_sign(qe.dtype), qe), flip


def expert_index(qf: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """(B,) expert of each (folded) query from its ``v0``."""
    return torch.bucketize(qf[:, 0].contiguous(), edges.to(qf.dtype), right=True)


def _routed(qf: torch.Tensor, edges: torch.Tensor, n_experts: int, run, buf: torch.Tensor) -> torch.Tensor:
    """Run each expert on its queries and return the results in query order.

    The queries are sorted by expert once; ``run(i, q, o)`` writes expert ``i``'s result for the
    contiguous slice ``q`` of sorted queries into the matching slice ``o`` of ``buf`` (B, ...), and
    one scatter puts the rows back in query order. With one expert nothing is sorted.
    """
    if n_experts == 1:
        run(0, qf, buf)
        return buf
    idx = expert_index(qf, edges)
    order = torch.argsort(idx, stable=True)
    counts = torch.bincount(idx, minlength=n_experts).tolist()
    qs = qf[order]
    start = 0
    for i, n in enumerate(counts):
        if n:
            run(i, qs[start:start + n], buf[start:start + n])
        start += n
    out = torch.empty_like(buf)
    out[order] = buf
    return out


def _unfold(out: torch.Tensor, flip: torch.Tensor, state_axis: int) -> torch.Tensor:
    """Mirror the predictions of folded queries back, in place (states along ``state_axis``)."""
    if bool(flip.any()):
        sign = torch.where(flip[:, None], _mirror_sign(out.dtype), 1.0)
        shape = [len(out)] + [1] * (out.dim() - 1)
        shape[state_axis] = N_STATE
        out.mul_(sign.view(shape))
    return out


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
        buf = qe.new_empty(len(qe), self.cfg.n_steps + 1, N_STATE)

        def run(i, q, o):
            o.copy_(self.experts[i](q))

        return _unfold(_routed(qf, self.v0_edges, len(self.experts), run, buf), flip, state_axis=2)


class FusedPiecewiseMPRBFN:
    """Inference-only form of :class:`PiecewiseMPRBFN` (a :class:`FusedMPRBFN` per expert).

    The experts write their network parts straight into one buffer (no concatenation), and the
    Hermite baseline, which all experts share (same configuration), is added once for the whole
    batch, so a query costs about the same whatever the number of experts.
    """

    def __init__(self, net: PiecewiseMPRBFN) -> None:
        self.cfg = net.cfg
        self.pw = net.pw
        self.experts = [FusedMPRBFN(ex) for ex in net.experts]
        ref = self.experts[0]
        if not all(torch.equal(ex.bv, ref.bv) and torch.equal(ex.bl, ref.bl) for ex in self.experts):
            raise ValueError("the experts of a piecewise MP-RBFN must share one baseline basis")
        self.edges = net.v0_edges.float().clone()
        self.n1 = net.cfg.n_steps + 1

    def state_major(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, 5, N + 1) float32, states [x, y, v, delta, theta] major."""
        qf, flip = fold_queries(qe, self.pw.fold)
        buf = torch.empty(len(qe), N_STATE * self.n1, dtype=torch.float32)

        def run(i, q, o):
            self.experts[i].residual_into(q, o)

        out = _routed(qf, self.edges, len(self.experts), run, buf).view(-1, N_STATE, self.n1)
        self.experts[0].add_baseline(qf, out)
        return _unfold(out, flip, state_axis=1)

    def __call__(self, qe: torch.Tensor) -> torch.Tensor:
        """(B, 5) float32 -> (B, N + 1, 5) float32."""
        return self.state_major(qe).transpose(1, 2)
