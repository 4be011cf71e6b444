"""MP-RBFN network, training, checkpoint and model API."""

import warnings

import numpy as np
import pytest
import torch

from riskplan.primitives.dataset import generate, load_dataset
from riskplan.primitives.model import OutOfDomainWarning, load_model, save_checkpoint
from riskplan.primitives.network import MPRBFN, FusedMPRBFN, NetworkConfig
from riskplan.primitives.polynomial import hermite_baseline
from riskplan.primitives.train import (
    TrainConfig,
    _refit_if_better,
    loss_weights,
    prepare_tensors,
    ridge_fit,
    train_and_save,
    weighted_mse,
)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("nds")
    generate(out, count=320, workers=1, shard_size=40, base_seed=7, progress=False, xcheck_fraction=0.0)
    return out, load_dataset(out)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    path, d = data
    ckpt = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    cfg = TrainConfig(test_every=8, val_every=8, minutes=0.03, epochs=3, batch_size=256, threads=1)
    res = train_and_save(d, ckpt, cfg, NetworkConfig(n_kernels=64), str(path), log=None, progress=False)
    return ckpt, res, d


def test_shapes_and_parameter_count():
    qe = torch.zeros(7, 5)
    net = MPRBFN(NetworkConfig(n_kernels=1024, rank=0))     # the paper's architecture
    assert net(qe).shape == (7, 31, 5)
    n = sum(p.numel() for p in net.parameters())
    assert n == 1024 * 5 + 1024 + 1024 + 1024 * 155 + 155
    net = MPRBFN()                                            # K = 2048, rank-64 output layer
    assert net(qe).shape == (7, 31, 5)
    n = sum(p.numel() for p in net.parameters())
    assert n == 2048 * 5 + 2048 + 2048 + 2048 * 64 + 64 * 155 + 155
    assert net.flops_per_query() <= 1.1 * MPRBFN(NetworkConfig(n_kernels=1024, rank=0)).flops_per_query()
    with pytest.raises(ValueError):
        NetworkConfig(rank=156)
    assert NetworkConfig.from_dict({"n_kernels": 8}).rank == 0    # checkpoints before the rank option


def test_torch_baseline_matches_numpy():
    from riskplan.primitives.domain import DEFAULT_DOMAIN

    q = DEFAULT_DOMAIN.sample(300, np.random.default_rng(0))
    net = MPRBFN().double()
    net.bv.data = net.bv.double()
    bt = net.baseline(torch.tensor(q[:, 3:])).numpy()
    np.testing.assert_allclose(bt, hermite_baseline(q), atol=1e-4)


@pytest.mark.parametrize("rank", [0, 16])
def test_fused_matches_module(rank):
    torch.manual_seed(0)
    net = MPRBFN(NetworkConfig(n_kernels=128, rank=rank))
    with torch.no_grad():
        for p in ((net.U, net.V) if rank else (net.W,)):
            p.normal_()
        net.c.normal_()
        net.eps.uniform_(0.5, 3)
        net.in_mean.normal_()
        net.in_std.uniform_(0.5, 2)
        net.out_scale.uniform_(0, 1)
    qe = torch.randn(50, 5)
    with torch.inference_mode():
        np.testing.assert_allclose(FusedMPRBFN(net)(qe).numpy(), net(qe).numpy(), atol=1e-3, rtol=1e-4)


def _kernels_at(net: MPRBFN, qe: torch.Tensor, Z: torch.Tensor, out_scale) -> MPRBFN:
    """Set the input normalisation from ``qe``, the latent directions ``Z``, eps = 0.5 and the
    output scale (a number or a per-output tensor): a network ready for :func:`ridge_fit`."""
    with torch.no_grad():
        net.in_mean.copy_(qe.mean(0))
        net.in_std.copy_(qe.std(0))
        net.out_scale.copy_(torch.as_tensor(out_scale, dtype=torch.float32).expand_as(net.out_scale))
        net.Z.copy_(Z)
        net.eps.fill_(0.5)
    return net


def test_ridge_matches_lstsq_and_reduces_loss(data):
    _, d = data
    net = MPRBFN(NetworkConfig(n_kernels=32, rank=0))
    qe, R = prepare_tensors(d.q, d.states, net)
    _kernels_at(net, qe, torch.randn(32, 5, generator=torch.Generator().manual_seed(1)), 1.0)
    before = float((R**2).mean())
    ridge_fit(net, qe, R, lam=1e-12)
    with torch.no_grad():
        phi = torch.cat([net.features(qe), torch.ones(len(qe), 1)], 1).double()
        ref = torch.linalg.lstsq(phi, R.double()).solution
        pred = phi @ torch.cat([net.W, net.b[None]]).double()
        after = float(((pred - R.double()) ** 2).mean())
        best = float(((phi @ ref - R.double()) ** 2).mean())
    assert after < 0.8 * before
    assert after == pytest.approx(best, rel=1e-3)


def test_low_rank_ridge_is_the_projected_full_solution(data):
    """Oracle: numpy lstsq for the full layer, then projection on the residual's leading
    principal directions (numpy SVD of the centred residual)."""
    _, d = data
    rank = 6
    nets = [MPRBFN(NetworkConfig(n_kernels=24, rank=r)) for r in (0, rank)]
    qe, R = prepare_tensors(d.q, d.states, nets[0])
    gen = torch.Generator().manual_seed(3)
    Z = torch.randn(24, 5, generator=gen)
    for net in nets:
        ridge_fit(_kernels_at(net, qe, Z, 1.0), qe, R, lam=1e-12, low_rank="pca")
    full, low = nets
    Rn = R.double().numpy()
    _, _, vt = np.linalg.svd(Rn - Rn.mean(0), full_matrices=False)
    P = vt[:rank].T @ vt[:rank]
    with torch.no_grad():
        phi = full.features(qe).double().numpy()
        ref = phi @ full.W.double().numpy() @ P + full.b.double().numpy()
        got = low.head(low.features(qe)).double().numpy()
    np.testing.assert_allclose(got, ref, atol=2e-3 * np.abs(ref).max())
    assert np.abs(got - ref).mean() < 1e-4 * np.abs(ref).mean() + 1e-6


def test_training_reduces_loss_and_hits_endpoints(trained):
    ckpt, res, d = trained
    info = res["training"]
    assert info["loss_ridge_val"] < info["loss_init_val"]
    assert info["loss_final_val"] == min(info["adamw"]["best_val"], info["loss_refit_val"])
    m = load_model(ckpt)
    q = d.q[:50]
    st = m.predict(q, out_of_domain="ignore")
    np.testing.assert_allclose(st[:, 0], np.c_[np.zeros((50, 2)), q[:, 3:5], np.zeros(50)], atol=1e-4)
    np.testing.assert_allclose(st[:, -1, [0, 1, 4]], q[:, 5:8], atol=2e-3)
    net_err = res["metrics"]["network"]["position"]["mean"]
    assert net_err < res["metrics"]["hermite"]["position"]["mean"]


def test_checkpoint_round_trip(trained, tmp_path):
    ckpt, res, d = trained
    m = load_model(ckpt)
    assert m.meta["dataset"]["kept"] == len(d)
    assert m.meta["dataset"]["sha256"] == d.sha256
    assert "network" in m.meta["metrics"]
    out2 = tmp_path / "again.pt"
    save_checkpoint(out2, m.net, m.domain, {k: v for k, v in m.meta.items()
                                            if k in ("dataset", "metrics", "training")})
    m2 = load_model(out2)
    q = d.q[:20]
    np.testing.assert_array_equal(m.predict(q), m2.predict(q))
    assert m2.domain == m.domain


def test_predict_dtype_frame_and_errors(trained):
    ckpt, _, d = trained
    m = load_model(ckpt)
    q = d.q[:10]
    st = m.predict(q)
    assert st.dtype == np.float64 and st.shape == (10, 31, 5)
    assert m.predict(q[0]).shape == (1, 31, 5)
    # rigid transformation of the start pose moves the prediction with it
    th, x0, y0 = 0.4, 3.0, -1.0
    c, s = np.cos(th), np.sin(th)
    q2 = q.copy()
    q2[:, 0], q2[:, 1], q2[:, 2] = x0, y0, th
    q2[:, 5] = x0 + c * q[:, 5] - s * q[:, 6]
    q2[:, 6] = y0 + s * q[:, 5] + c * q[:, 6]
    q2[:, 7] = q[:, 7] + th
    st2 = m.predict(q2)
    np.testing.assert_allclose(st2[..., 0], x0 + c * st[..., 0] - s * st[..., 1], atol=1e-4)
    np.testing.assert_allclose(st2[..., 4], st[..., 4] + th, atol=1e-5)
    with pytest.raises(ValueError):
        m.predict(np.full((2, 8), np.nan))
    with pytest.raises(ValueError):
        m.predict(np.zeros((3, 7)))
    with pytest.raises(ValueError):
        m.predict(q, out_of_domain="bogus")


def test_out_of_domain_is_reported(trained):
    ckpt, _, d = trained
    m = load_model(ckpt)
    q = np.array([[0, 0, 0, 10.0, 0, 30.0, 0, 0], [0, 0, 0, 40.0, 0, 30.0, 0, 0]])
    with pytest.warns(OutOfDomainWarning, match="1 of 2"):
        st, mask = m.predict(q, return_mask=True)
    assert mask.tolist() == [True, False]
    assert m.last_in_domain.tolist() == [True, False]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = m.predict(q, out_of_domain="nan")
    assert np.isnan(st[1]).all() and np.isfinite(st[0]).all()
    with pytest.raises(ValueError):
        m.predict(q, out_of_domain="raise")


def test_shipped_model_loads_if_present():
    from riskplan.primitives.model import default_checkpoint_path

    if not default_checkpoint_path().exists():
        pytest.skip("no shipped checkpoint")
    m = load_model()
    q = np.array([[0, 0, 0, 10.0, 0.0, 30.0, 1.0, 0.05]])
    st = m.predict(q)
    assert st.shape == (1, 31, 5)
    # the floor: >= 1,000,000 converged OCP solutions (mirror copies count half)
    assert m.meta["dataset"]["effective_count"] >= 1_000_000
    assert m.meta["metrics"]["network"]["n"] > 10_000


def test_import_is_lazy():
    import subprocess
    import sys

    code = ("import sys, riskplan, riskplan.cli; from riskplan.primitives import load_model; "
            "print('casadi' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.parametrize("argv, message", [
    (["--rank", "500"], "rank"),
    (["--rank", "-1"], "--rank"),
    (["--kernels", "0"], "--kernels"),
    (["--v0-edges", "14,7"], "increasing"),
    (["--v0-edges", "7,fast"], "--v0-edges"),
])
def test_train_bad_options_are_one_line_and_exit_2(tmp_path, capsys, argv, message):
    from riskplan.cli import main

    code = main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "m.pt"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]


def test_train_missing_data_is_one_line_and_exit_2(tmp_path, capsys):
    from riskplan.cli import main

    assert main(["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.pt")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def _weighted_loss(pred: np.ndarray, R: np.ndarray, g: np.ndarray) -> float:
    return float((((pred - R) ** 2) * g).sum(1).mean())


def test_reduced_rank_ridge_is_the_weighted_rank_r_optimum(data):
    """Oracle: alternating least squares (numpy) on the weighted rank-r problem, started from the
    principal-subspace projection, converges to the same loss; the projection itself is worse."""
    _, d = data
    rank, k = 6, 24
    gen = torch.Generator().manual_seed(3)
    Z = torch.randn(k, 5, generator=gen)
    nets = {}
    for how in ("reduced", "pca"):
        net = MPRBFN(NetworkConfig(n_kernels=k, rank=rank))
        qe, R = prepare_tensors(d.q, d.states, net)
        sd = R.std(0)
        ridge_fit(_kernels_at(net, qe, Z, torch.where(sd > 1e-5, sd, torch.zeros_like(sd))), qe, R,
                  lam=1e-12, low_rank=how)
        nets[how] = net
    g = loss_weights(net.cfg.n_steps + 1).double().numpy()
    Rp = R.double().numpy()
    scale = net.out_scale.double().numpy()
    with torch.no_grad():
        phi = net.features(qe).double().numpy()
        got = {h: (n.head(n.features(qe)) * n.out_scale).double().numpy() for h, n in nets.items()}
    # ALS in physical units on the centred problem: pred = mean + (phi - phibar) U V
    pc, rc = phi - phi.mean(0), Rp - Rp.mean(0)
    live = scale > 0
    gl, rl = g[live], rc[:, live]
    V = np.linalg.svd(rl, full_matrices=False)[2][:rank]               # start: unweighted PCA
    pinv = np.linalg.pinv(pc)
    for _ in range(300):
        # U: min sum_i ||(r_i - p_i U V) sqrt(g)||^2  ->  U = pinv(P) R G V^T (V G V^T)^-1
        U = pinv @ (rl * gl) @ V.T @ np.linalg.inv((V * gl) @ V.T)
        # V: per output, ordinary least squares on the latent Phi U (weights do not matter)
        V = np.linalg.lstsq(pc @ U, rl, rcond=None)[0]
    als = _weighted_loss(pc @ U @ V, rl, gl)
    red = _weighted_loss(got["reduced"][:, live], Rp[:, live], gl)
    pca = _weighted_loss(got["pca"][:, live], Rp[:, live], gl)
    print(f"weighted loss: reduced-rank {red:.6g}, ALS {als:.6g}, principal projection {pca:.6g}")
    assert red == pytest.approx(als, rel=1e-4)
    assert red < pca
    assert (~live).any()                    # the start state: fixed by the baseline
    np.testing.assert_array_equal(got["reduced"][:, ~live], 0.0)


def test_refit_after_adamw_is_kept_only_if_it_lowers_the_validation_loss(data):
    _, d = data
    net = MPRBFN(NetworkConfig(n_kernels=32, rank=4))
    qe, R = prepare_tensors(d.q, d.states, net)
    _kernels_at(net, qe, torch.randn(32, 5, generator=torch.Generator().manual_seed(2)),
                R.std(0).clamp(min=1e-3))
    with torch.no_grad():
        net.U.normal_(0.0, 0.1, generator=torch.Generator().manual_seed(3))   # far from the optimum
        net.V.normal_(0.0, 0.1, generator=torch.Generator().manual_seed(4))
    w = loss_weights(net.cfg.n_steps + 1)
    cfg = TrainConfig(ridge_lambda=1e-9)
    before = weighted_mse(net, qe, R, w)
    v = _refit_if_better(net, qe, R, qe, R, cfg, before, log=None)
    assert v < before
    assert weighted_mse(net, qe, R, w) == pytest.approx(v)                  # kept
    old = {k: t.detach().clone() for k, t in net.state_dict().items()}
    with torch.no_grad():
        net.U.mul_(1.01)                                                    # a slightly different layer
    perturbed = {k: t.detach().clone() for k, t in net.state_dict().items()}
    v2 = _refit_if_better(net, qe, R, qe, R, cfg, 0.0, log=None)           # nothing beats loss 0
    assert v2 == pytest.approx(v, rel=1e-4)
    for k, t in net.state_dict().items():
        assert torch.equal(t, perturbed[k]), k                              # restored exactly
    assert not torch.equal(perturbed["U"], old["U"])


def test_warm_start_never_starts_worse_than_its_checkpoint(trained, tmp_path):
    ckpt, _, d = trained
    m = load_model(ckpt)
    cfg = TrainConfig(test_every=8, val_every=8, minutes=0.02, epochs=2, batch_size=256, threads=1)
    res = train_and_save(d, tmp_path / "cont.pt", cfg, m.net.cfg, "data", log=None, progress=False,
                         init=m.net, init_meta=m.meta)
    info = res["training"]
    assert info["warm_start"]
    assert info["loss_ridge_val"] <= info["loss_init_val"]
    assert info["loss_final_val"] <= info["loss_ridge_val"]
    assert load_model(tmp_path / "cont.pt").meta["training"]["warm_start"]
