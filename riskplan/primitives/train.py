"""Training of MP-RBFN: ridge-regression initialisation of the output layer, then AdamW.

The output layer is linear in the kernel features, so for fixed ``Z``, ``c`` and ``eps`` the
least-squares ``W`` (and bias) solve ``(Phi^T Phi + lambda I) W = Phi^T R`` exactly; ``Phi^T Phi``
is accumulated over batches. That start is then fine-tuned end to end with AdamW on the
weighted MSE of the paper (weights :data:`riskplan.primitives.network.LOSS_WEIGHTS`).

The split is by shard: test shards (never used for training or model selection) and validation
shards are whole shards chosen by index, and mirror images are added to the training part only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from riskplan.primitives.network import LOSS_WEIGHTS, MPRBFN, N_STATE, NetworkConfig


@dataclass(frozen=True)
class TrainConfig:
    """Training settings.

    Attributes
    ----------
    test_every, val_every : int
        Shard ``i`` is a test shard if ``i % test_every == 0`` and a validation shard if
        ``i % val_every == 1`` (held out from training; the test shards also from model
        selection).
    mirror : bool
        Add the mirror images (negate y, theta, delta) of the training solutions.
    eps_scale : tuple of float
        Candidates for the initial shape factors ``eps_k = eps_scale / std(z_k)`` [-]; each is
        ridge-fitted on a subset and the one with the lowest validation loss is kept.
    ridge_lambda : float
        Ridge regularisation, relative to the mean diagonal of ``Phi^T Phi`` [-].
    low_rank : str
        How a factorised output layer is solved (:func:`ridge_fit`): ``"reduced"`` (reduced-rank
        regression in the loss metric) or ``"pca"`` (the ridge solution projected on the
        residual's principal subspace).
    epochs : int
        Upper bound on AdamW epochs (the reference: 2000; a time budget usually ends earlier).
    minutes : float
        Time budget of the AdamW phase [min]; the cosine schedule is fitted to it.
    batch_size : int
        AdamW batch (reference: 12,000).
    lr : float
        Peak AdamW learning rate (reference: 1e-3).
    weight_decay : float
        AdamW weight decay.
    refit : bool
        After AdamW, solve the output layer again by ridge for the final Z, c and eps, and keep
        it if it lowers the validation loss (AdamW leaves W short of the optimum for its kernels).
    seed : int
        Seed of the initialisation and of the batch order.
    threads : int
        torch threads.
    """

    test_every: int = 50
    val_every: int = 50
    mirror: bool = True
    eps_scale: tuple[float, ...] = (1.0, 1.5, 2.0)
    ridge_lambda: float = 1e-7
    low_rank: str = "reduced"
    epochs: int = 2000
    minutes: float = 30.0
    batch_size: int = 8192
    lr: float = 3e-4
    weight_decay: float = 0.0
    refit: bool = True
    seed: int = 0
    threads: int = 2


def split_masks(shard: np.ndarray, cfg: TrainConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boolean masks (train, val, test) over samples from their shard indices."""
    test = shard % cfg.test_every == 0
    val = (shard % cfg.val_every == 1) & ~test
    return ~(test | val), val, test


def loss_weights(n1: int) -> torch.Tensor:
    """Per-output weights (n1 * 5,) of the weighted MSE, normalised by the number of steps."""
    w = torch.tensor(LOSS_WEIGHTS, dtype=torch.float32)
    return w.repeat(n1) / n1


def _batches(n: int, size: int):
    for i in range(0, n, size):
        yield slice(i, min(i + size, n))


def init_kernels(net: MPRBFN, qe: torch.Tensor, eps_scale: float, gen: torch.Generator) -> None:
    """Random latent directions, centres at the latent values of random samples, and shape
    factors scaled to the spread of each latent unit."""
    k = net.cfg.n_kernels
    with torch.no_grad():
        Z = torch.randn(k, qe.shape[1], generator=gen)
        Z /= Z.norm(dim=1, keepdim=True)
        net.Z.copy_(Z)
        idx = torch.randint(0, len(qe), (min(len(qe), 20000),), generator=gen)
        z = ((qe[idx] - net.in_mean) / net.in_std) @ net.Z.T
        pick = torch.randint(0, len(idx), (k,), generator=gen)
        net.c.copy_(z[pick, torch.arange(k)])
        net.eps.copy_(eps_scale / z.std(0).clamp(min=1e-6))


def ridge_fit(net: MPRBFN, qe: torch.Tensor, R: torch.Tensor, lam: float, batch: int = 16384,
              log: Callable[[str], None] | None = None, low_rank: str = "reduced") -> None:
    """Solve the output layer by ridge regression for the current Z, c, eps.

    The full ``(W, b)`` is the exact ridge solution. For a factorised layer (``rank`` r > 0,
    ``W = U V``) and ``b`` the full bias:

    - ``low_rank="reduced"``: reduced-rank regression in the metric of the training loss. With
      ``g = w * out_scale^2`` the loss weight of each normalised output, ``V`` spans the r leading
      eigenvectors of ``G^(1/2) W^T Phi_c^T Phi_c W G^(1/2)`` (the covariance of the weighted fitted
      values, ``Phi_c`` the centred features), ``U V = W G^(1/2) E E^T G^(-1/2)``, and ``b`` keeps
      the mean. Without regularisation this is the exact minimiser of the weighted loss over all
      rank-r layers (Eckart-Young on the fitted values).
    - ``low_rank="pca"``: ``V`` is the r leading principal directions of the normalised residual
      itself (unweighted) and ``U = W V^T``: the ridge solution projected on the residual's
      principal subspace (the layout of the first checkpoints).

    Parameters
    ----------
    qe : (M, 5) start-frame queries; R : (M, n_out) residual targets in physical units
    lam : regularisation relative to the mean diagonal of Phi^T Phi
    """
    if low_rank not in ("reduced", "pca"):
        raise ValueError(f"low_rank must be 'reduced' or 'pca', got {low_rank!r}")
    k, rank = net.cfg.n_kernels, net.cfg.rank
    scale = net.out_scale.clone()
    live = scale > 0
    G = torch.zeros(k + 1, k + 1, dtype=torch.float64)
    B = torch.zeros(k + 1, R.shape[1], dtype=torch.float64)
    C = torch.zeros(R.shape[1], R.shape[1], dtype=torch.float64)
    S = torch.zeros(R.shape[1], dtype=torch.float64)
    t0 = time.perf_counter()
    with torch.no_grad():
        for sl in _batches(len(qe), batch):
            phi = net.features(qe[sl])
            phi = torch.cat([phi, torch.ones(len(phi), 1)], 1)
            Rn = torch.where(live, R[sl] / torch.where(live, scale, 1.0), 0.0)
            G += (phi.T @ phi).double()
            B += (phi.T @ Rn).double()
            if rank and low_rank == "pca":
                Rd = Rn.double()
                C += Rd.T @ Rd
                S += Rd.sum(0)
        reg = lam * G.diagonal().mean()
        sol = torch.linalg.solve(G + reg * torch.eye(k + 1, dtype=torch.float64), B)
        if rank and low_rank == "reduced":
            n = G[k, k]                                         # the ones column: sample count
            fbar = G[k, :k] / n                                 # mean feature (k,)
            Gc = G[:k, :k] - n * torch.outer(fbar, fbar)        # centred Phi^T Phi
            w = loss_weights(net.cfg.n_steps + 1).double()
            sg = (w * scale.double() ** 2).sqrt()               # sqrt of each output's loss weight
            Wg = sol[:k] * sg                                   # (k, n_out) in the loss metric
            _, vec = torch.linalg.eigh(Wg.T @ Gc @ Wg)          # ascending eigenvalues
            E = vec[:, -rank:].flip(1)                          # (n_out, r)
            U = Wg @ E
            V = E.T * torch.where(sg > 0, 1.0 / torch.where(sg > 0, sg, 1.0), 0.0)
            net.U.copy_(U.float())
            net.V.copy_(V.float())
            net.b.copy_((sol[k] + fbar @ (sol[:k] - U @ V)).float())
            if log:
                log(f"ridge: {len(qe)} samples, K={k}, rank={rank} (reduced-rank), lambda={lam:g}, "
                    f"{time.perf_counter() - t0:.1f} s")
            return
        if rank:
            mean = S / len(qe)
            cov = C / len(qe) - torch.outer(mean, mean)
            _, vec = torch.linalg.eigh(cov)                     # ascending eigenvalues
            V = vec[:, -rank:].flip(1).T                        # (r, n_out), orthonormal rows
            net.U.copy_((sol[:k] @ V.T).float())
            net.V.copy_(V.float())
        else:
            net.W.copy_(sol[:k].float())
        net.b.copy_(sol[k].float())
    if log:
        log(f"ridge: {len(qe)} samples, K={k}, rank={rank or 'full'}, lambda={lam:g}, "
            f"{time.perf_counter() - t0:.1f} s")


def weighted_mse(net: MPRBFN, qe: torch.Tensor, R: torch.Tensor, w: torch.Tensor,
                 batch: int = 32768) -> float:
    """Weighted MSE (the training loss) of the residual over a whole set."""
    tot = 0.0
    with torch.no_grad():
        for sl in _batches(len(qe), batch):
            pred = net.head(net.features(qe[sl])) * net.out_scale
            tot += float((((pred - R[sl]) ** 2) * w).sum())
    return tot / max(len(qe), 1)


def fit_adamw(net: MPRBFN, qe: torch.Tensor, R: torch.Tensor, qv: torch.Tensor, Rv: torch.Tensor,
              cfg: TrainConfig, log: Callable[[str], None] | None = None,
              progress: bool = True) -> dict:
    """Fine-tune all parameters with AdamW under a time budget (cosine schedule, warm-up).

    Returns
    -------
    dict with epochs, steps, seconds and the loss history (train, val per epoch); the network
    is left at the parameters with the best validation loss.
    """
    w = loss_weights(net.cfg.n_steps + 1)
    params = list(net.parameters())
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    n = len(qe)
    steps_per_epoch = max(1, math.ceil(n / cfg.batch_size))
    budget = cfg.minutes * 60.0
    t0 = time.perf_counter()
    total_steps = None
    step = 0
    hist = []
    best = (weighted_mse(net, qv, Rv, w), {k: v.detach().clone() for k, v in net.state_dict().items()})
    hist.append(dict(epoch=0, train=None, val=best[0], t=0.0))
    if log:
        log(f"adamw: start val loss {best[0]:.6g}")
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=None, unit="step", mininterval=1.0 if sys.stderr.isatty() else 30.0)
    epoch = 0
    warm = 200
    while epoch < cfg.epochs:
        perm = torch.randperm(n, generator=gen)
        run, cnt = 0.0, 0
        for i in range(steps_per_epoch):
            if total_steps is None and step == 50:
                per = (time.perf_counter() - t0) / 50
                total_steps = max(100, int(budget / per))
            T = total_steps or 10**9
            lr = cfg.lr * min(1.0, (step + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(step / T, 1.0)))
            for g in opt.param_groups:
                g["lr"] = lr
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            pred = net.head(net.features(qe[idx])) * net.out_scale
            loss = (((pred - R[idx]) ** 2) * w).sum(1).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                net.eps.clamp_(min=1e-4)
            run += float(loss.detach())
            cnt += 1
            step += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(epoch=epoch, loss=f"{run / cnt:.5g}", lr=f"{lr:.2e}", refresh=False)
            if total_steps is not None and step >= total_steps:
                break
        epoch += 1
        v = weighted_mse(net, qv, Rv, w)
        hist.append(dict(epoch=epoch, train=run / max(cnt, 1), val=v, t=time.perf_counter() - t0))
        if v < best[0]:
            best = (v, {k: t.detach().clone() for k, t in net.state_dict().items()})
        if log:
            log(f"adamw: epoch {epoch} step {step}/{total_steps} train {run / max(cnt, 1):.6g} "
                f"val {v:.6g} lr {lr:.2e} {time.perf_counter() - t0:.0f} s")
        if total_steps is not None and step >= total_steps:
            break
    if bar is not None:
        bar.close()
    net.load_state_dict(best[1])
    return dict(epochs=epoch, steps=step, seconds=time.perf_counter() - t0, best_val=best[0], history=hist)


def prepare_tensors(q: np.ndarray, states: np.ndarray, net: MPRBFN) -> tuple[torch.Tensor, torch.Tensor]:
    """Start-frame queries (M, 5) and residual targets (M, n_out) float32 (baseline in float64)."""
    qe64 = torch.tensor(np.ascontiguousarray(q[:, 3:]), dtype=torch.float64)
    R = torch.empty(len(q), states.shape[1] * N_STATE, dtype=torch.float32)
    net64 = MPRBFN(net.cfg).double()
    with torch.no_grad():
        for sl in _batches(len(q), 65536):
            b = net64.baseline(qe64[sl])
            y = torch.tensor(states[sl], dtype=torch.float64)
            R[sl] = (y - b).reshape(len(b), -1).float()
    return qe64.float(), R


def train_model(q: np.ndarray, states: np.ndarray, shard: np.ndarray, cfg: TrainConfig = TrainConfig(),
                net_cfg: NetworkConfig = NetworkConfig(), log: Callable[[str], None] | None = print,
                progress: bool = True, init: MPRBFN | None = None) -> tuple[MPRBFN, dict]:
    """Train MP-RBFN on kept OCP solutions.

    Parameters
    ----------
    q : (M, 8) ego-frame queries; states : (M, N + 1, 5) OCP states; shard : (M,) shard index
    init : a network to continue from (its normalisation, Z, c and eps are kept; its output
        layer is re-solved by ridge regression on this data, and the refit kept if it lowers
        the validation loss, before AdamW continues)

    Returns
    -------
    (network, info) with info holding the split sizes, ridge and AdamW losses and timings
    """
    from riskplan.primitives.dataset import with_mirror

    torch.set_num_threads(cfg.threads)
    gen = torch.Generator().manual_seed(cfg.seed)
    tr, va, te = split_masks(shard, cfg)
    q_tr, s_tr = q[tr], states[tr]
    if cfg.mirror:
        q_tr, s_tr = with_mirror(q_tr, s_tr)
    net = MPRBFN(net_cfg) if init is None else init
    t0 = time.perf_counter()
    qe, R = prepare_tensors(q_tr, s_tr, net)
    qv, Rv = prepare_tensors(q[va], states[va], net)
    if init is None:
        with torch.no_grad():
            net.in_mean.copy_(qe.mean(0))
            net.in_std.copy_(qe.std(0).clamp(min=1e-6))
            sd = R.std(0)
            net.out_scale.copy_(torch.where(sd > 1e-5, sd, torch.zeros_like(sd)))
    if log:
        log(f"data: train {len(qe)} (mirror={cfg.mirror}), val {len(qv)}, test {int(te.sum())}; "
            f"{int((net.out_scale == 0).sum())} outputs fixed by the baseline; "
            f"{time.perf_counter() - t0:.1f} s")
    w = loss_weights(net.cfg.n_steps + 1)
    info = dict(n_train=int(len(qe)), n_val=int(len(qv)), n_test=int(te.sum()), train_config=asdict(cfg),
                warm_start=init is not None)
    info["loss_baseline_val"] = float(((Rv**2) * w).sum(1).mean()) if len(Rv) else None
    t1 = time.perf_counter()
    if init is None:
        sub = torch.randperm(len(qe), generator=gen)[:100_000]
        trials = {}
        for es in cfg.eps_scale:
            init_kernels(net, qe, es, torch.Generator().manual_seed(cfg.seed))
            ridge_fit(net, qe[sub], R[sub], cfg.ridge_lambda, low_rank=cfg.low_rank)
            trials[es] = weighted_mse(net, qv, Rv, w)
        best_es = min(trials, key=trials.get)
        info["eps_scale_trials"] = {str(k): v for k, v in trials.items()}
        info["eps_scale"] = best_es
        if log:
            log(f"eps_scale trials (ridge on {len(sub)} samples, val loss): {trials}; using {best_es}")
        init_kernels(net, qe, best_es, torch.Generator().manual_seed(cfg.seed))
    info["loss_init_val"] = weighted_mse(net, qv, Rv, w)
    if init is None:
        ridge_fit(net, qe, R, cfg.ridge_lambda, log=log, low_rank=cfg.low_rank)
        info["loss_ridge_val"] = weighted_mse(net, qv, Rv, w)
    else:   # a warm start keeps its own output layer unless the refit is better
        info["loss_ridge_val"] = min(info["loss_init_val"], _refit_if_better(
            net, qe, R, qv, Rv, cfg, info["loss_init_val"], log))
    info["ridge_s"] = time.perf_counter() - t1
    if log:
        log(f"val loss: baseline only {info['loss_baseline_val']:.6g}, ridge {info['loss_ridge_val']:.6g}")
    if cfg.minutes > 0 and cfg.epochs > 0:
        info["adamw"] = fit_adamw(net, qe, R, qv, Rv, cfg, log=log, progress=progress)
        info["loss_final_val"] = info["adamw"]["best_val"]
        if cfg.refit:
            info["loss_refit_val"] = _refit_if_better(net, qe, R, qv, Rv, cfg, info["loss_final_val"], log)
            info["loss_final_val"] = min(info["loss_final_val"], info["loss_refit_val"])
    return net, info


def _refit_if_better(net: MPRBFN, qe, R, qv, Rv, cfg: TrainConfig, val: float,
                     log: Callable[[str], None] | None) -> float:
    """Ridge refit of the output layer (after AdamW, or of a warm start); the previous layer is
    restored unless the refit lowers the validation loss ``val``. Returns the refit's validation
    loss."""
    keep = {k: getattr(net, k).detach().clone() for k in ("W", "U", "V", "b") if getattr(net, k, None) is not None}
    ridge_fit(net, qe, R, cfg.ridge_lambda, low_rank=cfg.low_rank)
    v = weighted_mse(net, qv, Rv, loss_weights(net.cfg.n_steps + 1))
    better = v < val
    if not better:
        with torch.no_grad():
            for k, t in keep.items():
                getattr(net, k).copy_(t)
    if log:
        log(f"ridge refit: val loss {val:.6g} -> {v:.6g} ({'kept' if better else 'discarded'})")
    return v


def fold_solutions(q: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror the solutions whose goal has ``yf < 0`` onto ``yf >= 0`` (copies; see
    :mod:`riskplan.primitives.piecewise`): (M, 8), (M, N + 1, 5)."""
    from riskplan.primitives.domain import mirror

    q, states = q.copy(), states.copy()
    flip = q[:, 6] < 0.0
    if flip.any():
        mq, ms, _ = mirror(q[flip], states[flip])
        q[flip], states[flip] = mq, ms
    return q, states


def train_piecewise(q: np.ndarray, states: np.ndarray, shard: np.ndarray, cfg: TrainConfig,
                    net_cfg: NetworkConfig, pw, log: Callable[[str], None] | None = print,
                    progress: bool = True, init=None) -> tuple:
    """Train a :class:`riskplan.primitives.piecewise.PiecewiseMPRBFN`: fold the solutions (if
    ``pw.fold``), split them by speed bin and train each expert with :func:`train_model` on its
    bin (same shard split; the AdamW budget ``cfg.minutes`` is shared in proportion to the bins'
    training sizes). With the fold on, mirror images are not added (they fold onto the originals).

    Returns
    -------
    (network, info) with the summed split sizes, the validation losses averaged over the
    experts (weighted by their validation sizes) and each expert's own info under ``experts``
    """
    from dataclasses import replace

    from riskplan.primitives.piecewise import PiecewiseMPRBFN, expert_index

    tr, va, te = split_masks(shard, cfg)
    keep = tr | va                       # the test shards are never touched here
    qk, sk, shk = q[keep], states[keep], shard[keep]
    if pw.fold:
        qk, sk = fold_solutions(qk, sk)
    net = PiecewiseMPRBFN(net_cfg, pw) if init is None else init
    bins = expert_index(torch.from_numpy(qk[:, 3:]), net.v0_edges).numpy()   # the network's own routing
    is_tr = tr[keep]
    n_tr = np.bincount(bins[is_tr], minlength=pw.n_experts)
    infos = []
    for i in range(pw.n_experts):
        m = bins == i
        if n_tr[i] == 0 or not (m & ~is_tr).any():
            raise ValueError(f"speed bin {i} of v0_edges {pw.v0_edges} has no training or no "
                             "validation solutions")
        sub = replace(cfg, mirror=cfg.mirror and not pw.fold,
                      minutes=cfg.minutes * float(n_tr[i]) / float(n_tr.sum()), seed=cfg.seed + i)
        lg = (lambda msg, i=i: log(f"expert {i}: {msg}")) if log else None
        ex, info = train_model(qk[m], sk[m], shk[m], sub, net_cfg, log=lg, progress=progress,
                               init=net.experts[i] if init is not None else None)
        net.experts[i] = ex
        infos.append(info)
    n_val = np.array([inf["n_val"] for inf in infos], dtype=float)

    def avg(key):
        vals = [inf.get(key) for inf in infos]
        return None if any(v is None for v in vals) else float(np.dot(vals, n_val) / n_val.sum())

    info = dict(n_train=int(sum(inf["n_train"] for inf in infos)), n_val=int(n_val.sum()),
                n_test=int(te.sum()), train_config=asdict(cfg), warm_start=init is not None,
                piecewise=pw.to_dict(), loss_baseline_val=avg("loss_baseline_val"),
                loss_ridge_val=avg("loss_ridge_val"), loss_final_val=avg("loss_final_val"),
                experts=infos)
    return net, info


def evaluate(net: MPRBFN, q: np.ndarray, states: np.ndarray) -> dict:
    """Held-out accuracy of the network and of the analytic primitives on (q, states).

    Returns
    -------
    dict: per method ("network", "hermite", "quintic", "quartic", "quintic_true_vf") the
    :func:`riskplan.primitives.model.error_summary`, and "network_by_v0" / "quintic_by_v0"
    binned by v0
    """
    from riskplan.primitives.model import binned_summary, error_summary
    from riskplan.primitives.polynomial import hermite_baseline, quartic_primitive, quintic_primitive

    with torch.no_grad():
        pred = torch.cat([net(torch.tensor(q[sl, 3:], dtype=torch.float32))
                          for sl in _batches(len(q), 32768)]).double().numpy()
    quin = quintic_primitive(q)
    res = dict(network=error_summary(pred, states), hermite=error_summary(hermite_baseline(q), states),
               quintic=error_summary(quin, states), quartic=error_summary(quartic_primitive(q), states),
               quintic_true_vf=error_summary(quintic_primitive(q, vf=states[:, -1, 2]), states))
    res["network_by_v0"] = binned_summary(pred, states, q[:, 3])
    res["quintic_by_v0"] = binned_summary(quin, states, q[:, 3])
    return res


def train_and_save(data, out, cfg: TrainConfig, net_cfg: NetworkConfig, data_path: str,
                   log: Callable[[str], None] | None = print, progress: bool = True,
                   init=None, init_meta: dict | None = None, piecewise=None) -> dict:
    """Train on a loaded :class:`riskplan.primitives.dataset.Dataset`, evaluate on its test
    shards and write the checkpoint (plus ``<out>.json`` with the metrics).

    ``piecewise``: a :class:`riskplan.primitives.piecewise.PiecewiseConfig` (fold and speed bins)
    or None for one MP-RBFN over the whole domain; ``init``: a network of the same kind to
    continue from.
    """
    import json
    from pathlib import Path

    from riskplan.primitives.domain import Domain
    from riskplan.primitives.model import save_checkpoint

    t0 = time.perf_counter()
    if init is not None:
        net_cfg = init.cfg
        init = init.float().train()
        for p in init.parameters():
            p.requires_grad_(True)
    if piecewise is None:
        net, info = train_model(data.q, data.states, data.shard, cfg, net_cfg, log=log, progress=progress,
                                init=init)
    else:
        net, info = train_piecewise(data.q, data.states, data.shard, cfg, net_cfg, piecewise, log=log,
                                    progress=progress, init=init)
    if init_meta is not None:
        # earlier phases of a warm-started training (their data and training records)
        prev = init_meta.get("phases", []) + [dict(dataset={k: v for k, v in init_meta["dataset"].items()
                                                            if k in ("kept", "sha256", "effective_count",
                                                                     "shards")},
                                                   training={k: v for k, v in init_meta["training"].items()
                                                             if k != "adamw_history"})]
    else:
        prev = []
    _, _, te = split_masks(data.shard, cfg)
    metrics = evaluate(net, data.q[te], data.states[te])
    if log:
        n = metrics["network"]["position"]
        log(f"test ({int(te.sum())} held-out solutions): position mean {n['mean']:.4f} m, "
            f"p95 {n['p95']:.4f} m, max {n['max']:.3f} m")
    for part in [info, *info.get("experts", [])]:
        hist = part.get("adamw", {}).pop("history", None)
        part["adamw_history"] = hist[:: max(1, len(hist) // 200)] if hist else None
    kept = int(data.stats["kept"])
    real_train = kept - info["n_val"] - info["n_test"]
    mirrored = int(info["n_train"] - real_train)        # 0 without mirror images or with the fold
    dataset = dict(path=data_path, sha256=data.sha256, kept=kept, solves=int(data.stats["solves"]),
                   shards=int(data.stats["shards"]), stats=data.stats, ocp=data.meta["ocp"],
                   base_seed=data.meta["base_seed"], shard_size=data.meta["shard_size"],
                   train_real=int(real_train), mirrored_train_copies=mirrored,
                   effective_count=real_train + 0.5 * mirrored)
    meta = dict(dataset=dataset, metrics=metrics, training=info, phases=prev,
                created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                train_seconds=time.perf_counter() - t0)
    digest = save_checkpoint(out, net, Domain.from_dict(data.meta["domain"]), meta)
    summary = dict(checkpoint=str(out), sha256=digest, metrics=metrics, training=info,
                   dataset={k: v for k, v in dataset.items() if k != "ocp"})
    Path(str(out) + ".json").write_text(json.dumps(summary, indent=1, default=float))
    if log:
        log(f"wrote {out} ({Path(out).stat().st_size / 1e6:.2f} MB) and {out}.json")
    return summary
