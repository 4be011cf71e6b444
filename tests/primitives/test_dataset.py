"""Sharded data set: round trip, resume, determinism, atomic writes."""

import json

import numpy as np
import pytest

from riskplan.primitives.dataset import generate, load_dataset, shard_files, shard_path
from riskplan.primitives.ocp import STATUS_OK


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    res = generate(out, count=60, workers=1, shard_size=20, base_seed=3, progress=False,
                   xcheck_fraction=0.2)
    return out, res


def test_shard_round_trip(small):
    out, res = small
    assert res["shards_total"] == 3 and res["shards_run"] == 3 and res["solves"] == 60
    files = shard_files(out)
    assert len(files) == 3
    with np.load(files[0]) as z:
        assert z["q"].shape == (20, 8) and z["states"].shape == (20, 31, 5)
        assert z["controls"].shape == (20, 30, 2) and z["status"].shape == (20,)
        assert set(z.files) >= {"q", "states", "controls", "status", "solver", "seed", "iterations"}
    d = load_dataset(out)
    assert len(d) == res["kept"] == d.stats["kept"]
    assert np.isfinite(d.states).all()
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["base_seed"] == 3 and meta["shard_size"] == 20
    # cross-check fatrop vs IPOPT recorded in the shards
    assert d.stats["xcheck_n"] > 0 and d.stats["xcheck_max"] < 1e-4


def test_failed_solves_are_dropped(small):
    out, _ = small
    d = load_dataset(out)
    total = 0
    for f in shard_files(out):
        with np.load(f) as z:
            total += int((z["status"] == STATUS_OK).sum())
    assert total == len(d)


def test_resume_skips_done_and_recomputes_missing(small, tmp_path):
    out, _ = small
    with np.load(shard_path(out, 1)) as z:
        before = {k: z[k].copy() for k in ("q", "states", "status")}
    shard_path(out, 1).unlink()
    (out / ".shard_000001.999.tmp.npz").write_bytes(b"partial")  # a killed run's leftover
    res = generate(out, count=60, workers=1, shard_size=20, base_seed=3, progress=False,
                   xcheck_fraction=0.2)
    assert res["shards_run"] == 1
    with np.load(shard_path(out, 1)) as z:
        np.testing.assert_allclose(z["q"], before["q"], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(z["status"], before["status"])
        np.testing.assert_allclose(z["states"], before["states"], atol=1e-9, equal_nan=True)
    res = generate(out, count=60, workers=1, shard_size=20, base_seed=3, progress=False,
                   xcheck_fraction=0.2)
    assert res["shards_run"] == 0


def test_settings_mismatch_is_refused(small):
    out, _ = small
    with pytest.raises(ValueError):
        generate(out, count=60, workers=1, shard_size=20, base_seed=4, progress=False)


def test_cli_generate_and_errors(tmp_path, capsys):
    from riskplan.cli import main

    assert main(["dataset", "generate", "--out", str(tmp_path / "d"), "--count", "10",
                 "--workers", "1", "--shard-size", "5", "--no-progress"]) == 0
    assert len(shard_files(tmp_path / "d")) == 2
    assert main(["dataset", "generate", "--out", str(tmp_path / "d"), "--count", "0"]) == 2
    assert main(["dataset", "info", str(tmp_path / "nothing")]) == 2
    assert main(["dataset", "info", str(tmp_path / "d")]) == 0


@pytest.mark.slow
def test_process_pool_and_ray_give_the_same_shards(tmp_path):
    a = tmp_path / "pool"
    b = tmp_path / "ray"
    generate(a, count=40, workers=2, shard_size=20, progress=False)
    generate(b, count=40, workers=2, shard_size=20, progress=False, ray_address="local")
    for fa, fb in zip(shard_files(a), shard_files(b), strict=True):
        with np.load(fa) as za, np.load(fb) as zb:
            np.testing.assert_allclose(za["q"], zb["q"], rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(za["status"], zb["status"])
