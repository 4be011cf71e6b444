"""riskplan.runtime: temporary folders that outlive no process."""

from __future__ import annotations


def _worker_tmpdir(_):
    from riskplan.runtime import private_tmpdir

    return private_tmpdir("riskplan-test-")


def test_private_tmpdir_is_removed_by_run_cleanups_and_in_pool_workers():
    """The console entry and the test session leave by os._exit (no atexit): run_cleanups removes
    the folder; a pool worker (which leaves by os._exit too) removes its own by its finalizers."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from pathlib import Path

    from riskplan.runtime import private_tmpdir, run_cleanups

    d = Path(private_tmpdir("riskplan-test-"))
    (d / "x.o").write_bytes(b"0")
    assert d.is_dir()
    run_cleanups()
    assert not d.exists()
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as ex:
        w = Path(ex.submit(_worker_tmpdir, 0).result())
        assert w.is_dir()
    assert not w.exists()
