"""Data set resume against damaged folders: truncated, empty, misplaced shards, stray temporaries, locks."""

import shutil

import numpy as np
import pytest

from riskplan.cli import main
from riskplan.primitives.dataset import DatasetError, generate, load_dataset, shard_path
from riskplan.runtime import DirLock

ARGS = dict(count=6, workers=1, shard_size=2, base_seed=5, progress=False, xcheck_fraction=0.0)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    generate(out, **ARGS)
    return out


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k].copy() for k in ("q", "status", "states", "index")}


def _damage(out):
    """Truncate shard 0, empty shard 1, overwrite shard 2 with a copy of shard 0, leave a .tmp."""
    data = shard_path(out, 0).read_bytes()
    shutil.copy(shard_path(out, 0), shard_path(out, 2))
    shard_path(out, 0).write_bytes(data[: len(data) // 2])
    shard_path(out, 1).write_bytes(b"")
    (out / ".shard_000003.4242.tmp.npz").write_bytes(b"partial")


def test_resume_verifies_every_shard_and_recomputes_the_bad_ones(clean, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(clean, out)
    _damage(out)
    with pytest.raises(DatasetError, match="shard_000000.npz is not a valid shard"):
        load_dataset(out)
    notes = []
    res = generate(out, **ARGS, log=notes.append)
    assert res["shards_run"] == 3
    text = "\n".join(notes)
    assert "shard_000000.npz is not a valid shard (unreadable" in text
    assert "shard_000001.npz is not a valid shard (unreadable" in text
    assert "shard_000002.npz is not a valid shard (stores shard index 0" in text
    assert "removed .shard_000003.4242.tmp.npz" in text
    assert not list(out.glob("*.tmp*"))
    for i in range(3):
        a, b = _arrays(shard_path(out, i)), _arrays(shard_path(clean, i))
        assert int(a["index"]) == i
        np.testing.assert_array_equal(a["q"], b["q"])
        np.testing.assert_array_equal(a["status"], b["status"])
        np.testing.assert_allclose(a["states"], b["states"], atol=1e-9, equal_nan=True)
    d, ref = load_dataset(out), load_dataset(clean)
    assert len(d) == len(ref) and d.stats["solves"] == 6  # the copy is not counted twice
    assert generate(out, **ARGS)["shards_run"] == 0


@pytest.mark.parametrize("command", [["dataset", "info"], ["train", "--minutes", "0", "--out", "x.pt", "--data"]])
def test_info_and_train_on_a_corrupt_shard_are_one_line_exit_2(clean, tmp_path, capsys, command):
    out = tmp_path / "ds"
    shutil.copytree(clean, out)
    _damage(out)
    code = main([*command, str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "is not a valid shard" in err, err


def test_a_shard_under_another_index_is_refused_not_counted_twice(clean, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(clean, out)
    shutil.copy(shard_path(out, 1), shard_path(out, 7))  # outside the count: load_dataset still sees it
    with pytest.raises(DatasetError, match="shard_000007.npz .*stores shard index 1"):
        load_dataset(out)


def test_a_second_generate_on_the_same_folder_is_refused(clean, tmp_path, capsys):
    out = tmp_path / "ds"
    shutil.copytree(clean, out)
    with DirLock(out, ".generate.lock"):
        code = main(["dataset", "generate", "--out", str(out), "--count", "6", "--shard-size", "2", "--seed", "5",
                     "--workers", "1", "--xcheck", "0", "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "in use by another running process" in err, err
    # the lock of a run that died is taken over (flock is released by the kernel)
    (out / ".generate.lock").write_text("999999\n")
    assert generate(out, **ARGS)["shards_run"] == 0


def test_generate_into_an_unwritable_folder_is_one_line_exit_2(capsys):
    code = main(["dataset", "generate", "--out", "/proc/riskplan-test/ds", "--count", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "/proc/riskplan-test/ds" in err, err
