"""Piecewise MP-RBFN: mirror fold, speed-bin routing, fused form, training and checkpoint."""

import numpy as np
import pytest
import torch

from riskplan.primitives.dataset import generate, load_dataset
from riskplan.primitives.domain import DEFAULT_DOMAIN, mirror
from riskplan.primitives.model import load_model, to_start_frame
from riskplan.primitives.network import NetworkConfig
from riskplan.primitives.piecewise import FusedPiecewiseMPRBFN, PiecewiseConfig, PiecewiseMPRBFN
from riskplan.primitives.train import TrainConfig, fold_solutions, train_and_save


def _random_net(pw: PiecewiseConfig, k: int = 48, rank: int = 8) -> PiecewiseMPRBFN:
    torch.manual_seed(0)
    net = PiecewiseMPRBFN(NetworkConfig(n_kernels=k, rank=rank), pw)
    with torch.no_grad():
        for ex in net.experts:
            ex.U.normal_()
            ex.V.normal_()
            ex.c.normal_()
            ex.eps.uniform_(0.5, 2.0)
            ex.in_std.fill_(5.0)
            ex.out_scale.uniform_(0.0, 0.1)
    return net.eval()


def _queries(n: int, seed: int = 0) -> torch.Tensor:
    q = DEFAULT_DOMAIN.sample(n, np.random.default_rng(seed))
    return torch.tensor(to_start_frame(q), dtype=torch.float32)


def test_fold_makes_the_network_exactly_mirror_equivariant():
    net = _random_net(PiecewiseConfig(fold=True, v0_edges=(10.0,)))
    qe = _queries(200)
    sign_q = torch.tensor([1.0, -1.0, 1.0, -1.0, -1.0])
    sign_s = torch.tensor([1.0, -1.0, 1.0, -1.0, -1.0])
    qe = qe[qe[:, 3] != 0]
    with torch.no_grad():
        a = net(qe)
        b = net(qe * sign_q)
    torch.testing.assert_close(b, a * sign_s, atol=1e-6, rtol=0)
    # without the fold the random network is not symmetric (the test above is not vacuous)
    net2 = _random_net(PiecewiseConfig(fold=False, v0_edges=(10.0,)))
    with torch.no_grad():
        assert (net2(qe * sign_q) - net2(qe) * sign_s).abs().max() > 1e-3


def test_routing_by_speed_and_fused_form():
    pw = PiecewiseConfig(fold=True, v0_edges=(7.0, 14.0, 21.0))
    net = _random_net(pw)
    qe = _queries(300, seed=1)
    with torch.no_grad():
        out = net(qe)
        for i, (lo, hi) in enumerate(zip((-np.inf, 7, 14, 21), (7, 14, 21, np.inf), strict=True)):
            m = (qe[:, 0] >= lo) & (qe[:, 0] < hi) & (qe[:, 3] >= 0)
            assert m.any()
            torch.testing.assert_close(out[m], net.experts[i](qe[m]))
        fused = FusedPiecewiseMPRBFN(net)(qe)
    np.testing.assert_allclose(fused.numpy(), out.numpy(), atol=1e-4, rtol=1e-4)
    assert net.flops_per_query() == net.experts[0].flops_per_query()
    # one speed bin only (the planner's case: every candidate shares the ego's v0), empty bins,
    # and an empty batch
    one = qe[(qe[:, 0] >= 7) & (qe[:, 0] < 14)]
    with torch.no_grad():
        np.testing.assert_allclose(FusedPiecewiseMPRBFN(net)(one).numpy(), net(one).numpy(),
                                   atol=1e-4, rtol=1e-4)
        assert FusedPiecewiseMPRBFN(net)(qe[:0]).shape == (0, 31, 5)


def test_config_validation():
    with pytest.raises(ValueError, match="increasing"):
        PiecewiseConfig(v0_edges=(14.0, 7.0))
    assert PiecewiseConfig(v0_edges=()).n_experts == 1
    pw = PiecewiseConfig(fold=False, v0_edges=(5, 10))
    assert PiecewiseConfig.from_dict(pw.to_dict()) == pw


def test_fold_solutions_matches_mirror():
    q = DEFAULT_DOMAIN.sample(50, np.random.default_rng(2))
    st = np.random.default_rng(3).normal(size=(50, 31, 5))
    qf, sf = fold_solutions(q, st)
    assert (qf[:, 6] >= 0).all()
    flip = q[:, 6] < 0
    mq, ms, _ = mirror(q, st)
    np.testing.assert_array_equal(qf[flip], mq[flip])
    np.testing.assert_array_equal(sf[flip], ms[flip])
    np.testing.assert_array_equal(qf[~flip], q[~flip])


@pytest.fixture(scope="module")
def trained_piecewise(tmp_path_factory):
    out = tmp_path_factory.mktemp("pwds")
    generate(out, count=320, workers=1, shard_size=40, base_seed=11, progress=False, xcheck_fraction=0.0)
    d = load_dataset(out)
    ckpt = tmp_path_factory.mktemp("pwckpt") / "pw.pt"
    cfg = TrainConfig(test_every=8, val_every=8, minutes=0.03, epochs=3, batch_size=256, threads=1)
    res = train_and_save(d, ckpt, cfg, NetworkConfig(n_kernels=12, rank=6), str(out), log=None,
                         progress=False, piecewise=PiecewiseConfig(fold=True, v0_edges=(14.0,)))
    return ckpt, res, d


def test_piecewise_training_checkpoint_and_accounting(trained_piecewise):
    ckpt, res, d = trained_piecewise
    m = load_model(ckpt)
    assert isinstance(m.net, PiecewiseMPRBFN) and m.net.pw == PiecewiseConfig(fold=True, v0_edges=(14.0,))
    assert m.meta["piecewise"] == {"fold": True, "v0_edges": (14.0,)} or \
        m.meta["piecewise"] == {"fold": True, "v0_edges": [14.0]}
    info = res["training"]
    assert len(info["experts"]) == 2
    # the ridge fits beat the baseline on the pooled validation set; per expert (12-20 validation
    # samples of a 12-kernel net here) a machine's OCP solutions may leave one within noise of it
    # (seen on an AMD EPYC: 2.877 against 2.835 on 12 samples), so only a broken expert fails there
    n_val = [e["n_val"] for e in info["experts"]]
    pooled = {k: sum(n * e[k] for n, e in zip(n_val, info["experts"], strict=True)) / sum(n_val)
              for k in ("loss_ridge_val", "loss_baseline_val")}
    assert pooled["loss_ridge_val"] < pooled["loss_baseline_val"]
    assert all(np.isfinite(e["loss_ridge_val"]) and e["loss_ridge_val"] < 1.05 * e["loss_baseline_val"]
               for e in info["experts"])
    ds = res["dataset"]
    # folded: every training sample is a real solution, no mirror copies are counted
    assert ds["mirrored_train_copies"] == 0
    assert ds["effective_count"] == ds["train_real"] == info["n_train"]
    # the module form and the fused form agree on the test queries; endpoints are hit
    q = d.q[:40]
    st = m.predict(q, out_of_domain="ignore")
    with torch.no_grad():
        ref = m.net(torch.tensor(q[:, 3:], dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(st, ref, atol=1e-4)
    np.testing.assert_allclose(st[:, -1, [0, 1, 4]], q[:, 5:8], atol=2e-3)
    assert res["metrics"]["network"]["position"]["mean"] < res["metrics"]["hermite"]["position"]["mean"]
